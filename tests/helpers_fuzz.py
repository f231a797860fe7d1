"""What the fuzz case modules share (tests/fuzz_corpus.py, tests/fuzz_cases_*.py): the
:class:`Case` record, the corpus's small valid inputs, byte-level mutations, edited HDF5 copies,
PNG/TIFF headers that declare more than they hold, and the commands that read an lfsynth file.
"""

from __future__ import annotations

import math
import shutil
import struct
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np

from lfsynth import CameraGrid
from lfsynth.capture.lfp import pack_raw, write_lfp
from lfsynth.capture.raytrix import LensType, RaytrixCalibration, write_calibration
from lfsynth.core.images import write_image
from lfsynth.core.lightfield import LightField
from lfsynth.groundtruth.picks import write_picks
from lfsynth.groundtruth.scans import Scan, save_scan
from lfsynth.interop import export_lightfield
from lfsynth.simulation.testpattern import write_test_pattern


@dataclass
class Case:
    """One fuzz case: ``argv`` of ``lfsynth``; ``inputs`` that must stay unchanged; ``outputs``
    that must not exist unless the command succeeded; ``allowed`` exit codes."""

    kind: str
    name: str
    argv: list
    inputs: list = field(default_factory=list)
    outputs: list = field(default_factory=list)
    must_fail: bool = False
    allowed: tuple = (0, 2)
    #: ``OUT.partial`` may stay after a failure (a light field that a later run resumes); the
    #: error line must then name it.
    keeps_partial: bool = False
    #: ``(signal name, seconds)``: the runner sends this signal to itself that long after the
    #: case started (e.g. ``("SIGTERM", 1.0)``).
    signal: tuple | None = None
    #: ``RLIMIT_FSIZE`` in bytes while the case runs: a write past it fails with EFBIG, as on a
    #: full disk.
    file_size_limit: int | None = None

    def to_json(self) -> dict:
        return asdict(self)


# ----- base inputs -------------------------------------------------------------------------------
def base_inputs(root: Path) -> dict[str, Path]:
    """Small valid inputs of every kind, written once into ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    camera = CameraGrid(
        grid=(3, 3),
        resolution=(24, 32),
        baseline_m=(0.01, 0.01),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=2.0,
    )
    base = {"h5": root / "plates.h5"}
    write_test_pattern(str(base["h5"]), camera)
    with LightField(base["h5"]) as lf:
        for fmt, name in (("hci2016", "hci"), ("stanford", "stanford"), ("hci2013", "lf2013.h5")):
            export_lightfield(lf, fmt, root / name)
            base[fmt] = root / name
    base.update(_lytro_inputs(root))
    base.update(_raytrix_inputs(root))
    base.update(_scan_inputs(root, camera))
    return base


def _lytro_inputs(root: Path) -> dict[str, Path]:
    """A tiny 12-bit LFP raw and white image of a hexagonal lenslet grid (pitch 10 px)."""
    H, W, pitch = 120, 120, 10.0
    ys, xs = np.mgrid[0:H, 0:W].astype(float)
    white = np.zeros((H, W))
    for i in range(int(H / (pitch * math.sqrt(3) / 2)) + 1):
        for j in range(int(W / pitch) + 1):
            cy, cx = 6 + i * pitch * math.sqrt(3) / 2, 6 + j * pitch + (pitch / 2 if i % 2 else 0)
            white += np.exp(-((ys - cy) ** 2 + (xs - cx) ** 2) / (2 * 2.5**2))
    white = 168 + np.clip(white, 0, 1) * 3500
    raw = 168 + (white - 168) * (0.5 + 0.4 * np.sin(xs / 7) * np.cos(ys / 5))
    meta = {
        "image": {
            "width": W,
            "height": H,
            "rawDetails": {
                "pixelPacking": {"bitsPerPixel": 12},
                "pixelFormat": {"black": 168, "white": 4095},
                "mosaic": {"upperLeftPixel": "b"},
            },
        }
    }
    write_lfp(root / "raw.lfp", pack_raw(np.round(raw).astype(np.uint16), 12), meta)
    write_lfp(root / "white.lfp", pack_raw(np.round(white).astype(np.uint16), 12), meta)
    return {"lfp_raw": root / "raw.lfp", "lfp_white": root / "white.lfp"}


def _raytrix_inputs(root: Path) -> dict[str, Path]:
    """A small focused-plenoptic raw (PNG) and its calibration XML (16 px micro-lenses)."""
    calib = RaytrixCalibration(
        16.0,
        0.0,
        (0.0, 0.0),
        (1.0, 0.0),
        (0.5, math.sqrt(3) / 2),
        (LensType((0, 0), 2.0, 4.0), LensType((1, 0), 3.0, 6.0), LensType((2, 0), 5.0, 8.0)),
    )
    write_calibration(root / "calib.xml", calib)
    ys, xs = np.mgrid[0:160, 0:192]
    image = (127 + 100 * np.sin(xs / 5.0) * np.cos(ys / 7.0)).astype(np.uint8)
    write_image(root / "raytrix.png", image)
    return {"xml": root / "calib.xml", "raytrix_raw": root / "raytrix.png"}


def _scan_inputs(root: Path, camera) -> dict[str, Path]:
    """A point-cloud scan (binary PLY), an ASCII PLY, and filled picks of the plates' board."""
    rng = np.random.default_rng(0)
    points = np.column_stack(
        [rng.uniform(-0.3, 0.3, 3000), rng.uniform(-0.2, 0.2, 3000), np.full(3000, 2.0)]
    )
    save_scan(Scan(points), root / "scan.ply")
    with open(root / "scan_ascii.ply", "w") as fh:
        fh.write(
            "ply\nformat ascii 1.0\nelement vertex 200\nproperty float x\nproperty float "
            "y\nproperty float z\nend_header\n"
        )
        for p in points[:200]:
            fh.write(f"{p[0]:.5f} {p[1]:.5f} {p[2]:.5f}\n")
    pix = np.column_stack(
        [rng.uniform(2, camera.width - 2, 8), rng.uniform(2, camera.height - 2, 8)]
    )
    pts = np.column_stack(
        [rng.uniform(-0.2, 0.2, 8), rng.uniform(-0.1, 0.1, 8), rng.uniform(1.9, 2.1, 8)]
    )
    write_picks(str(root / "picks.csv"), pix, pts, [f"p{i}" for i in range(8)])
    return {
        "scan": root / "scan.ply",
        "scan_ascii": root / "scan_ascii.ply",
        "picks": root / "picks.csv",
    }


# ----- byte-level mutations ----------------------------------------------------------------------
def truncations(data: bytes) -> list[tuple[str, bytes]]:
    n = len(data)
    cuts = sorted(
        {
            0,
            1,
            8,
            16,
            100,
            512,
            1024,
            2048,
            4096,
            n // 10,
            n // 4,
            n // 2,
            3 * n // 4,
            9 * n // 10,
            n - 100,
            n - 1,
        }
    )
    return [(f"truncated at {c}", data[:c]) for c in cuts if 0 <= c < n]


def bit_flips(
    data: bytes, seeds: range, span: int | None = None, count: int = 24, mode: str = "xor"
) -> list[tuple[str, bytes]]:
    out = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        d = bytearray(data)
        limit = min(span or len(d), len(d))
        for pos in rng.choice(limit, min(count, limit), replace=False):
            d[pos] = (
                d[pos] ^ (1 << int(rng.integers(8))) if mode == "xor" else int(rng.integers(256))
            )
        out.append((f"{mode} {count} bytes in the first {limit} (seed {seed})", bytes(d)))
    return out


# ----- files -----
def write(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def edited_copy(base: Path, target: Path, edit) -> Path:
    """A copy of the HDF5 file ``base`` at ``target``, changed by ``edit(h5py.File)``."""
    shutil.copy(base, target)
    with h5py.File(target, "r+") as f:
        edit(f)
    return target


# ----- PNG ---------------------------------------------------------------------------------------
def png_chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data))
        + kind
        + data
        + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def png_declaring(
    width: int, height: int, depth: int = 8, colour: int = 2, idat: bytes | None = None
) -> bytes:
    """A PNG whose header declares ``width × height`` but holds a tiny (or no) image."""
    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    body = zlib.compress(b"\x00" * 64) if idat is None else idat
    return (
        b"\x89PNG\r\n\x1a\n"
        + png_chunk(b"IHDR", ihdr)
        + png_chunk(b"IDAT", body)
        + png_chunk(b"IEND", b"")
    )


def bad_pngs(valid: bytes) -> list[tuple[str, bytes]]:
    cases = [(n, d) for n, d in truncations(valid)[:10]]
    cases += bit_flips(valid, range(6), span=len(valid), count=8)
    cases += [
        ("IHDR 30000 square", png_declaring(30000, 30000)),
        ("IHDR 100000 square", png_declaring(100000, 100000)),
        ("IHDR 2^31 wide", png_declaring(2**31 - 1, 1)),
        ("IHDR zero size", png_declaring(0, 0)),
        ("IHDR bad colour type", png_declaring(32, 24, colour=5)),
        ("IHDR bad bit depth", png_declaring(32, 24, depth=7)),
        ("bad CRC", valid[:29] + bytes([valid[29] ^ 0xFF]) + valid[30:]),
        ("signature only", b"\x89PNG\r\n\x1a\n"),
        ("not an image", b"hello, not a PNG\n" * 10),
        ("empty", b""),
        ("zlib bomb IDAT", png_declaring(20000, 20000, idat=zlib.compress(b"\x00" * (20 << 20)))),
        ("TIFF declaring 30000 square", tiff_declaring(30000, 30000)),
        ("TIFF truncated header", b"II*\x00\x08\x00\x00\x00\x05"),
        ("JPEG truncated", b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01"),
    ]
    return cases


def tiff_declaring(width: int, height: int) -> bytes:
    """A baseline TIFF header (one IFD) declaring a ``width × height`` grey image, no data."""
    entries = [
        (256, 4, 1, width),
        (257, 4, 1, height),
        (258, 3, 1, 8),
        (259, 3, 1, 1),
        (262, 3, 1, 1),
        (273, 4, 1, 8),
        (277, 3, 1, 1),
        (278, 4, 1, height),
        (279, 4, 1, width * height),
    ]
    ifd = (
        struct.pack("<H", len(entries))
        + b"".join(struct.pack("<HHII", *e) for e in entries)
        + struct.pack("<I", 0)
    )
    return b"II*\x00" + struct.pack("<I", 8) + ifd


def h5_commands(
    path: Path, out: Path, commands=("info", "validate", "export", "preview", "estimate")
) -> list[tuple[str, list, list]]:
    """``(command, argv, outputs)`` of every command that reads an lfsynth file."""
    table = {
        "info": (["info", str(path)], []),
        "validate": (["validate", str(path)], []),
        "export": (["export", str(path), "--format", "hci2016", str(out / "hci")], [out / "hci"]),
        "preview": (["preview", str(path), "-o", str(out / "sheet.png")], [out / "sheet.png"]),
        "estimate": (
            ["estimate", str(path), "--method", "st", "-o", str(out / "d.pfm")],
            [out / "d.pfm"],
        ),
    }
    return [(c, *table[c]) for c in commands]
