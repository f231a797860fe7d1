"""Fuzz cases of kinds "pfm", "cfg", "png/tiff" and "stanford names": PFM, parameters.cfg and
PNG/TIFF files inside HCI 2016 and Stanford folders, and Stanford file names.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from helpers_fuzz import Case, bad_pngs, truncations, write


def bad_pfms(valid: bytes, shape: tuple[int, int]) -> list[tuple[str, bytes]]:
    Y, X = shape
    body = np.zeros(Y * X, "<f4").tobytes()
    cases = truncations(valid)[:8]
    cases += [
        ("magic P5", b"P5\n%d %d\n255\n" % (X, Y) + bytes(X * Y)),
        ("3 channels", b"PF\n%d %d\n-1\n" % (X, Y) + body * 3),
        ("declares 100000 square", b"Pf\n100000 100000\n-1\n" + body),
        ("declares 2^31", b"Pf\n2147483647 2147483647\n-1\n" + body),
        ("negative size", b"Pf\n-%d %d\n-1\n" % (X, Y) + body),
        ("zero size", b"Pf\n0 0\n-1\n"),
        ("scale zero", b"Pf\n%d %d\n0\n" % (X, Y) + body),
        ("scale nan", b"Pf\n%d %d\nnan\n" % (X, Y) + body),
        ("size words", b"Pf\nwide tall\n-1\n" + body),
        ("no newline", b"Pf %d %d -1 " % (X, Y) + body),
        ("header 10 KB line", b"Pf\n" + b"1" * 10000 + b"\n-1\n" + body),
        ("extra bytes", valid + b"\x00" * 16),
        ("empty", b""),
        ("binary garbage", bytes(range(256)) * 20),
    ]
    return cases


CFG_EDITS = [
    ("missing baseline", "baseline_mm = 10.0\n", ""),
    ("missing intrinsics section", "[intrinsics]", "[intrinsicz]"),
    ("non-numeric focal", "focal_length_mm = 50.0", "focal_length_mm = fifty"),
    ("nan focal", "focal_length_mm = 50.0", "focal_length_mm = nan"),
    ("inf sensor", "sensor_size_mm = 36.0", "sensor_size_mm = inf"),
    ("negative baseline", "baseline_mm = 10.0", "baseline_mm = -10"),
    ("nan baseline", "baseline_mm = 10.0", "baseline_mm = nan"),
    ("zero focus", "focus_distance_m = 2.0", "focus_distance_m = 0"),
    ("num_cams 100000", "num_cams_x = 3", "num_cams_x = 100000"),
    ("num_cams 1e30", "num_cams_x = 3", "num_cams_x = 1e30"),
    ("num_cams 2.5", "num_cams_x = 3", "num_cams_x = 2.5"),
    ("num_cams 0", "num_cams_y = 3", "num_cams_y = 0"),
    ("resolution 100000", "image_resolution_x_px = 32", "image_resolution_x_px = 100000"),
    ("resolution -32", "image_resolution_x_px = 32", "image_resolution_x_px = -32"),
    ("duplicate key", "baseline_mm = 10.0\n", "baseline_mm = 10.0\nbaseline_mm = 20\n"),
    ("duplicate section", "[extrinsics]", "[intrinsics]\n[extrinsics]"),
    ("no section header", "[intrinsics]\n", ""),
    ("interpolation syntax", "focal_length_mm = 50.0", "focal_length_mm = %(x)s"),
    ("line continuation", "focal_length_mm = 50.0", "focal_length_mm = 50\n  60"),
]


def bad_cfgs(valid: str) -> list[tuple[str, bytes]]:
    missing = [name for name, a, _ in CFG_EDITS if a not in valid]
    assert not missing, f"cfg edits that would change nothing: {missing}"
    cases = [(name, valid.replace(a, b, 1).encode()) for name, a, b in CFG_EDITS]
    cases += [
        ("empty", b""),
        ("binary", bytes(range(256))),
        ("not UTF-8", valid.encode("utf-16")),
        ("2 MB", valid.encode() + b"# " + b"x" * (2 << 20) + b"\n"),
        ("truncated", valid.encode()[: len(valid) // 2]),
    ]
    return cases


def cases(root: Path, base: dict) -> list[Case]:
    """PFM, cfg and PNG inside HCI 2016 and Stanford folders, and Stanford file names (inputs
    numbered in the order of the cases: ``folders/NNN``, ``stanford/NNN``)."""
    png = (base["hci2016"] / "input_Cam004.png").read_bytes()
    found = _hci_file_cases(root, base["hci2016"], png)
    found += _stanford_image_cases(root, base["stanford"], png, len(found))
    found += _stanford_name_cases(root, base["stanford"], png, len(found))
    return found


def _import_case(kind: str, name: str, fmt: str, folder: Path, out: Path, must_fail: bool) -> Case:
    return Case(
        kind,
        f"{name} / import {fmt}",
        ["import", str(folder), "--format", fmt, "-o", str(out)],
        [str(folder)],
        [str(out)],
        must_fail=must_fail,
    )


def _hci_file_cases(root: Path, hci: Path, png: bytes) -> list[Case]:
    """One file of an HCI 2016 folder replaced by a bad PFM, cfg or PNG/TIFF."""
    found = []

    def variant(kind: str, name: str, filename: str, data: bytes, must_fail: bool = True):
        n = len(found)
        folder = root / "folders" / f"{n:03d}"
        shutil.copytree(hci, folder)
        write(folder / filename, data)
        out = root / "folders_out" / f"{n:03d}.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        found.append(_import_case(kind, name, "hci2016", folder, out, must_fail))

    # per-view GT: the importer reads every view's PFM
    pfm = (hci / "gt_disp_lowres_Cam004.pfm").read_bytes()
    for name, data in bad_pfms(pfm, (24, 32)):
        variant("pfm", name, "gt_disp_lowres_Cam004.pfm", data)
    cfg = (hci / "parameters.cfg").read_text()
    for name, data in bad_cfgs(cfg):
        variant("cfg", name, "parameters.cfg", data)
    for name, data in bad_pngs(png):
        variant("png/tiff", name, "input_Cam004.png", data, must_fail=not name.startswith(("xor",)))
    return found


def _stanford_image_cases(root: Path, st: Path, png: bytes, n: int) -> list[Case]:
    """The same bad images as Stanford views (every second one), numbered from ``n``."""
    names = sorted(p.name for p in st.iterdir() if p.suffix == ".png")
    found = []
    for name, data in bad_pngs(png)[::2]:
        folder = root / "stanford" / f"{n:03d}"
        shutil.copytree(st, folder)
        write(folder / names[4], data)
        out = root / "folders_out" / f"{n:03d}.h5"
        must_fail = not name.startswith("xor")
        found.append(_import_case("png/tiff", name, "stanford", folder, out, must_fail))
        n += 1
    return found


def _stanford_name_cases(root: Path, st: Path, png: bytes, n: int) -> list[Case]:
    """Stanford folders whose file names contradict the grid, numbered from ``n``."""
    found = []
    for name, extra in (
        ("stray 99999_99999", "out_99999_99999_0.0_0.0_.png"),
        ("stray 2x0 beyond grid", "out_05_00_0.0_0.0_.png"),
        ("second image for a grid position", "out_00_00_0.0_0.0_.png"),
    ):
        folder = root / "stanford" / f"{n:03d}"
        shutil.copytree(st, folder)
        write(folder / extra, png)
        out = root / "folders_out" / f"{n:03d}.h5"
        found.append(_import_case("stanford names", name, "stanford", folder, out, True))
        n += 1
    folder = root / "stanford" / f"{n:03d}"
    shutil.copytree(st, folder)
    # positions that contradict the grid: view (0, 0) moved far right
    for p in sorted(folder.iterdir()):
        if p.name.startswith("out_00_00_"):
            y = p.name.split("_")[3]
            p.rename(folder / f"out_00_00_{y}_777.000000_.png")
    out = root / "folders_out" / f"{n:03d}.h5"
    name = "positions contradict the grid"
    found.append(_import_case("stanford names", name, "stanford", folder, out, True))
    return found
