"""What tests share besides fixtures: the real test data's paths and small helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]  # the project's checkout
SHARED = ROOT.parent / "shared" / "data"
BACKGAMMON = SHARED / "hci" / "backgammon"
CFG_ALL = SHARED / "hci" / "parameters_cfg_all"


def random_pose(rng: np.random.Generator) -> np.ndarray:
    """A random rigid transform."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    pose = np.eye(4)
    pose[:3, :3] = r
    pose[:3, 3] = rng.normal(size=3)
    return pose


def scene_with_materials_and_layer1(plates_h5, tmp_path, right: str = "glossy") -> Path:
    """A copy of plates.h5 with a material GT (the left half diffuse, the right half ``right``)
    and a second layer (the first pushed back by 0.5 px)."""
    import json
    import shutil

    import h5py

    classes = ["none", "diffuse", "glossy", "mirror", "glass", "emitter"]
    path = Path(tmp_path) / f"materials_{right}.h5"
    shutil.copy(plates_h5, path)
    with h5py.File(path, "r+") as f:
        disparity = f["gt/disparity"]
        material = f["gt"].create_dataset("material", shape=disparity.shape, dtype=np.uint8)
        for key, value in disparity.attrs.items():
            material.attrs[key] = value
        values = np.ones(disparity.shape, np.uint8)
        values[..., values.shape[-1] // 2 :] = classes.index(right)
        material[...] = values
        material.attrs["classes"] = json.dumps(classes)
        layer1 = f.require_group("gt/layers/1")
        for name in ("disparity", "valid"):
            f.copy(f[f"gt/{name}"], layer1, name)
        layer1["disparity"][...] = layer1["disparity"][...] - 0.5
    return path
