"""Fuzz cases of kinds "scans" and "picks": broken scan files (PLY, STL, PCD, XYZ, OBJ) read by
``groundtruth pick``, and broken picks (CSV, JSON) read by ``groundtruth register``.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from helpers_fuzz import Case, write


def bad_scans() -> list[tuple[str, str, bytes]]:
    """``(name, suffix, bytes)``."""
    return _bad_plys() + _bad_other_scans()


def _bad_plys() -> list[tuple[str, str, bytes]]:
    """PLY files declaring more than they hold, malformed headers, bad values and faces."""
    head = (
        "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty "
        "float y\nproperty float z\nend_header\n"
    )
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, (500, 3)).astype("<f4")
    good = head.format(n=500).encode() + pts.tobytes()
    return [
        (
            "header claims 2e9 vertices",
            ".ply",
            head.format(n=2_000_000_000).encode() + pts.tobytes(),
        ),
        ("header claims 2^63 vertices", ".ply", head.format(n=2**63).encode() + pts.tobytes()),
        ("truncated binary", ".ply", good[: len(good) - 600]),
        ("header only", ".ply", head.format(n=500).encode()),
        ("negative count", ".ply", head.format(n=-5).encode() + pts.tobytes()),
        (
            "no end_header",
            ".ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n" + b"1\n" * 3,
        ),
        (
            "unknown format",
            ".ply",
            b"ply\nformat binary_middle_endian 1.0\nelement vertex 3\nproperty float "
            b"x\nend_header\n" + bytes(12),
        ),
        (
            "ascii garbage",
            ".ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float "
            b"y\nproperty float z\nend_header\na b c\nd e f\n",
        ),
        (
            "ascii short",
            ".ply",
            b"ply\nformat ascii 1.0\nelement vertex 300\nproperty float x\nproperty float "
            b"y\nproperty float z\nend_header\n1 2 3\n",
        ),
        (
            "nan coordinates",
            ".ply",
            head.format(n=500).encode() + np.full((500, 3), np.nan, "<f4").tobytes(),
        ),
        (
            "faces point outside",
            ".ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float "
            b"y\nproperty float z\nelement face 1\nproperty list uchar int "
            b"vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 99\n",
        ),
        (
            "faces 2e9",
            ".ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float "
            b"x\nproperty float y\nproperty float z\nelement face 2000000000\nproperty list "
            b"uchar int vertex_indices\nend_header\n" + bytes(36 + 13),
        ),
        (
            "header 1 MB",
            ".ply",
            b"ply\nformat ascii 1.0\ncomment " + b"x" * (1 << 20) + b"\nend_header\n",
        ),
        ("empty", ".ply", b""),
        ("not a scan", ".ply", b"hello\n"),
    ]


def _bad_other_scans() -> list[tuple[str, str, bytes]]:
    """STL, PCD, XYZ and OBJ files declaring more than they hold, or garbage."""
    return [
        ("binary STL count 1e9", ".stl", b"\x00" * 80 + struct.pack("<I", 10**9) + bytes(100)),
        ("binary STL truncated", ".stl", b"\x00" * 80 + struct.pack("<I", 10) + bytes(100)),
        ("ascii STL garbage", ".stl", b"solid x\nfacet normal a b c\nendsolid\n"),
        (
            "PCD points 1e12",
            ".pcd",
            b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH "
            b"1000000000000\nHEIGHT 1\nPOINTS 1000000000000\nDATA binary\n" + bytes(120),
        ),
        (
            "PCD truncated",
            ".pcd",
            b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH "
            b"500\nHEIGHT 1\nPOINTS 500\nDATA binary\n" + bytes(120),
        ),
        ("PCD garbage", ".pcd", b"VERSION\nFIELDS\nDATA ascii\n1 2\n"),
        ("XYZ garbage", ".xyz", b"one two three\nfour five six\n"),
        ("XYZ empty", ".xyz", b""),
        ("OBJ garbage", ".obj", b"v a b c\nf 1 2 3\n"),
        ("OBJ faces out of range", ".obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n"),
    ]


def bad_picks() -> list[tuple[str, str, bytes]]:
    header = "name,x_px,y_px,X_m,Y_m,Z_m\n"
    rows = "".join(f"p{i},{2 + i},{3 + i},{0.01 * i},{0.02 * i},2.0\n" for i in range(8))
    return [
        ("missing column", ".csv", ("name,x_px,y_px,X_m,Y_m\n" + rows).encode()),
        ("nan pixel", ".csv", (header + rows.replace("p3,5,", "p3,nan,")).encode()),
        ("inf point", ".csv", (header + rows.replace(",2.0\n", ",inf\n", 1)).encode()),
        ("words", ".csv", (header + "a,b,c,d,e,f\n" * 8).encode()),
        ("too few", ".csv", (header + rows.split("\n", 1)[0] + "\n").encode()),
        ("duplicates", ".csv", (header + "p,5,5,0,0,2\n" * 8).encode()),
        ("outside the image", ".csv", (header + rows.replace("p2,4,5", "p2,4000,5")).encode()),
        ("not UTF-8", ".csv", header.encode() + b"\xff\xfe\xfd,1,2,3,4,5\n"),
        ("binary", ".csv", bytes(range(256)) * 4),
        ("empty", ".csv", b""),
        ("JSON deep", ".json", b"[" * 100000 + b"]" * 100000),
        ("JSON a list", ".json", b"[1, 2, 3]"),
        ("JSON points not a list", ".json", b'{"points": 5}'),
        ("JSON pixel text", ".json", b'{"points": [{"pixel": ["a", "b"], "scan": [1, 2, 3]}]}'),
        ("JSON pixel 3 numbers", ".json", b'{"points": [{"pixel": [1, 2, 3], "scan": [1, 2, 3]}]}'),
        ("JSON nan", ".json", b'{"points": [{"pixel": [NaN, 2], "scan": [1, 2, 3]}]}'),
        ("JSON not JSON", ".json", b"{points"),
        ("wrong suffix", ".txt", (header + rows).encode()),
    ]


def cases(root: Path, base: dict) -> list[Case]:
    cases = []
    out_dir = root / "scan_out"
    out_dir.mkdir(parents=True, exist_ok=True)
    for i, (name, suffix, data) in enumerate(bad_scans()):
        path = write(root / "scans" / f"{i:02d}{suffix}", data)
        out = out_dir / f"picks_{i:02d}.csv"
        cases.append(
            Case(
                "scans",
                f"{name} / groundtruth pick",
                ["groundtruth", "pick", str(base["h5"]), "--scan", str(path), "-o", str(out)],
                [str(path), str(base["h5"])],
                [str(out), str(out_dir / f"picks_{i:02d}_overlay.png")],
                must_fail=True,
            )
        )
    for i, (name, suffix, data) in enumerate(bad_picks()):
        path = write(root / "picks" / f"{i:02d}{suffix}", data)
        out = out_dir / f"registered_{i:02d}.h5"
        cases.append(
            Case(
                "picks",
                f"{name} / groundtruth register",
                [
                    "groundtruth",
                    "register",
                    str(base["h5"]),
                    "--scan",
                    str(base["scan"]),
                    "--points",
                    str(path),
                    "-o",
                    str(out),
                ],
                [str(path), str(base["h5"]), str(base["scan"])],
                [str(out), str(out_dir / f"registered_{i:02d}_gt.png")],
                must_fail=True,
            )
        )
    return cases
