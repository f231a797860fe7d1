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
