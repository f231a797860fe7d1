"""Fuzz cases of kind "hdf5 (HCI 2013)": HCI 2013 ``lf.h5`` files truncated, bit-flipped or
edited, read by ``import --format hci2013``.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
from helpers_fuzz import Case, bit_flips, edited_copy, truncations, write


def cases(root: Path, base: dict) -> list[Case]:
    """``import --format hci2013`` of truncated, bit-flipped and edited copies of the corpus's
    ``lf.h5``."""
    src = base["hci2013"]
    data = src.read_bytes()
    files = [
        (n, write(root / "h13" / f"t{i:02d}.h5", d), False)
        for i, (n, d) in enumerate(
            truncations(data)[:8] + bit_flips(data, range(8), span=4096, count=16)
        )
    ]
    for name, edit in _edits():
        path = root / "h13" / f"e{len(files):02d}.h5"
        files.append((name, edited_copy(src, path, edit), True))
    found = []
    for i, (name, path, must_fail) in enumerate(files):
        out = root / "h13out" / f"{i:02d}.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        found.append(
            Case(
                "hdf5 (HCI 2013)",
                f"{name} / import",
                ["import", str(path), "--format", "hci2013", "-o", str(out)],
                [str(path)],
                [str(out)],
                must_fail=must_fail,
            )
        )
    return found


def set_attr(key, value):
    return lambda f: f.attrs.__setitem__(key, value)


def _edits() -> list[tuple]:
    """``(name, edit(h5py.File))``: attributes and datasets of ``lf.h5`` broken one at a time."""
    return [
        ("dH negative", set_attr("dH", -0.01)),
        ("dH zero", set_attr("dH", 0.0)),
        ("dH a string", set_attr("dH", "wide")),
        ("focalLength nan", set_attr("focalLength", float("nan"))),
        ("vRes 100000", set_attr("vRes", 100000)),
        ("vRes 2.5", set_attr("vRes", 2.5)),
        ("xRes huge", set_attr("xRes", 10**9)),
        ("shift negative", set_attr("shift", -1.0)),
        ("yRes missing", lambda f: f.attrs.__delitem__("yRes")),
        ("LF a group", lambda f: (f.__delitem__("LF"), f.create_group("LF"))),
        (
            "LF float",
            lambda f: (
                f.__delitem__("LF"),
                f.create_dataset("LF", data=np.zeros((3, 3, 24, 32, 3), np.float32)),
            ),
        ),
        (
            "LF in /etc/passwd",
            lambda f: (
                f.__delitem__("LF"),
                f.create_dataset(
                    "LF",
                    shape=(3, 3, 24, 32, 3),
                    dtype=np.uint8,
                    external=[("/etc/passwd", 0, h5py.h5f.UNLIMITED)],
                ),
            ),
        ),
        (
            "GT_DEPTH a group",
            lambda f: (
                (f.__delitem__("GT_DEPTH"), f.create_group("GT_DEPTH"))
                if "GT_DEPTH" in f
                else f.create_group("GT_DEPTH")
            ),
        ),
        (
            "GT_DEPTH wrong shape",
            lambda f: (
                f.__delitem__("GT_DEPTH") if "GT_DEPTH" in f else None,
                f.__setitem__("GT_DEPTH", np.zeros((5, 5), np.float32)),
            ),
        ),
        (
            "GT_DEPTH strings",
            lambda f: (
                f.__delitem__("GT_DEPTH") if "GT_DEPTH" in f else None,
                f.__setitem__("GT_DEPTH", np.array([b"a", b"b"])),
            ),
        ),
        ("external link", lambda f: f.__setitem__("ext", h5py.ExternalLink("/etc/passwd", "/"))),
    ]
