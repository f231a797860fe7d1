"""Export a generated dataset to another format, optionally split into train/val/test."""

from __future__ import annotations

import json
import os

import numpy as np

from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.core.outputs import atomic_output
from lfsynth.core.paths import inside, plain_name
from lfsynth.interop import export_lightfield
from lfsynth.synthesis.dataset.generate import MANIFEST, load_manifest


def parse_split(text: str | None) -> tuple[list[str], list[float]]:
    """``"train:val:test"`` ratios like ``"8:1:1"`` → (names, fractions); None → everything in one
    part."""
    if not text:
        return [""], [1.0]
    try:
        parts = [float(p) for p in text.split(":")]
    except ValueError:
        raise InputError("--split", f"expected ratios like 8:1:1, got {text!r}") from None
    if not 1 <= len(parts) <= 3 or any(p < 0 for p in parts) or sum(parts) <= 0:
        raise InputError(
            "--split", f"expected one to three non-negative ratios train:val:test, got {text!r}"
        )
    names = ["train", "val", "test"][: len(parts)]
    total = sum(parts)
    return names, [p / total for p in parts]


def assign_splits(names: list[str], split: str | None, seed: int) -> dict[str, str]:
    """Scene name → split name: a seeded shuffle cut by the ratios (the same for the same
    inputs)."""
    parts, fractions = parse_split(split)
    order = sorted(names)
    np.random.default_rng(seed).shuffle(order)
    bounds = np.round(np.cumsum(fractions) * len(order)).astype(int)
    out, start = {}, 0
    for part, end in zip(parts, bounds):
        for name in order[start:end]:
            out[name] = part
        start = end
    return out


def export_dataset(
    src: str, fmt: str, out: str, split: str | None = None, overwrite: bool = False, on_scene=None
) -> dict[str, str]:
    """Export every finished scene of the dataset in ``src`` to ``out/<split>/<scene>`` in ``fmt``.

    Writes ``out/splits.json`` ({scene: split}); returns that mapping. The folder is built
    beside ``out`` and renamed when complete (see :mod:`lfsynth.core.outputs`).
    """
    manifest = load_manifest(os.path.join(src, MANIFEST))
    if not manifest:
        raise InputError(src, f"no {MANIFEST}: not a generated dataset")
    manifest_path = os.path.join(src, MANIFEST)
    for name, record in manifest["scenes"].items():
        plain_name(name, manifest_path, "scene name")  # each becomes <split>/<scene> in the export
        if not isinstance(record, dict):
            raise InputError(manifest_path, f"scene {name!r}: its record is not a JSON object")
    done = sorted(n for n, r in manifest["scenes"].items() if r.get("status") == "done")
    if not done:
        raise InputError(src, "the dataset has no finished scenes")
    settings = manifest.get("settings", {})
    seed = settings.get("seed", 0) if isinstance(settings, dict) else None
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise InputError(manifest_path, f"settings.seed {seed!r} is not an integer")
    splits = assign_splits(done, split, seed)
    suffix = ".h5" if fmt == "hci2013" else ""
    with atomic_output(out, overwrite=overwrite, kind=f"dataset export {fmt}", inputs=[src]) as tmp:
        for name in done:
            target = os.path.join(tmp, splits[name], name + suffix)
            os.makedirs(os.path.dirname(target), exist_ok=True)
            file = manifest["scenes"][name].get("file", f"{name}.h5")
            if not isinstance(file, str):
                raise InputError(manifest_path, f"scene {name!r}: file {file!r} is not a path")
            with LightField(inside(src, file, manifest_path, f"scene {name!r} file")) as lf:
                export_lightfield(lf, fmt, target)
            if on_scene is not None:
                on_scene(name)
        with open(os.path.join(tmp, "splits.json"), "w", encoding="utf-8") as f:
            json.dump(
                {"format": fmt, "split": split or "", "scenes": splits}, f, indent=1, sort_keys=True
            )
    return splits
