"""The fuzzing corpus: generators of bad input for every kind lfsynth reads, and the commands
that read each kind (run by tests/test_fuzz.py through tests/fuzz_runner.py).

A :class:`Case` is one command line on one generated input. Every case must end with exit 0
(the input happened to be usable) or exit 2 with one line naming a file or an option; never a
traceback, an internal error, a hang, a blow-up of memory, a changed input or a left-behind
output. ``must_fail`` cases (inputs that are wrong by construction) may not exit 0.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np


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
    from lfsynth import CameraGrid
    from lfsynth.core.lightfield import LightField
    from lfsynth.interop import export_lightfield
    from lfsynth.simulation.testpattern import write_test_pattern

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
    from lfsynth.capture.lfp import pack_raw, write_lfp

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
    from lfsynth.capture.raytrix import LensType, RaytrixCalibration, write_calibration
    from lfsynth.core.images import write_image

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
    from lfsynth.groundtruth.picks import write_picks
    from lfsynth.groundtruth.scans import Scan, save_scan

    rng = np.random.default_rng(0)
    points = np.column_stack(
        [rng.uniform(-0.3, 0.3, 3000), rng.uniform(-0.2, 0.2, 3000), np.full(3000, 2.0)]
    )
    save_scan(Scan(points), root / "scan.ply")
    with open(root / "scan_ascii.ply", "w") as fh:
        fh.write(
            "ply\nformat ascii 1.0\nelement vertex 200\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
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


# ----- lfsynth HDF5 ------------------------------------------------------------------------------
def edited_copy(base: Path, target: Path, edit) -> Path:
    """A copy of the HDF5 file ``base`` at ``target``, changed by ``edit(h5py.File)``."""
    shutil.copy(base, target)
    with h5py.File(target, "r+") as f:
        edit(f)
    return target


def malformed_h5(base: Path, root: Path) -> list[tuple[str, Path, bool]]:
    """``(name, path, must_fail)``: readable HDF5 files that break the format in one way."""
    root.mkdir(parents=True, exist_ok=True)
    passwd = "/etc/passwd"
    secret = root / "secret.bin"
    secret.write_bytes(bytes(range(256)) * 1000)
    other = root / "other.h5"
    with h5py.File(other, "w") as f:
        f["data"] = np.zeros((3, 3, 24, 32, 3), np.uint8)

    def attr(path, name, value):
        def edit(f):
            f[path].attrs[name] = value

        return edit

    def delete(path):
        def edit(f):
            del f[path]

        return edit

    def replace_views(make):
        def edit(f):
            del f["views"]
            make(f)

        return edit

    def external_views(f):
        shape = f["views"].shape
        del f["views"]
        f.create_dataset(
            "views", shape=shape, dtype=np.uint8, external=[(passwd, 0, h5py.h5f.UNLIMITED)]
        )

    def external_secret(f):
        shape = f["views"].shape
        del f["views"]
        f.create_dataset(
            "views", shape=shape, dtype=np.uint8, external=[(str(secret), 0, h5py.h5f.UNLIMITED)]
        )

    def virtual_views(f):
        shape = f["views"].shape
        del f["views"]
        layout = h5py.VirtualLayout(shape=shape, dtype=np.uint8)
        layout[:] = h5py.VirtualSource(str(other), "data", shape=shape)
        f.create_virtual_dataset("views", layout)

    def soft_loop(f):
        f["gt/loop_a"] = h5py.SoftLink("/gt/loop_b")
        f["gt/loop_b"] = h5py.SoftLink("/gt/loop_a")

    def views_never_written(f):
        attrs = dict(f["camera"].attrs)
        del f["views"]
        f.create_dataset("views", shape=(3, 3, 24, 32, 3), dtype=np.uint8, chunks=(1, 1, 24, 32, 3))
        f["camera"].attrs.update(attrs)

    def huge_declared(f):  # a consistent camera of 16384² views (within no limit), never written
        f["camera"].attrs["resolution"] = np.array([16384, 16384])
        del f["views"]
        f.create_dataset(
            "views", shape=(3, 3, 16384, 16384, 3), dtype=np.uint8, chunks=(1, 1, 1024, 1024, 3)
        )

    def huge_grid(f):
        f["camera"].attrs["grid"] = np.array([100000, 100000])

    def many_attrs(f):
        for i in range(1500):
            f["meta"].attrs[f"a{i}"] = i

    def deep_groups(f):
        g = f
        for i in range(200):
            g = g.create_group(f"g{i}")

    def many_objects(f):
        g = f.create_group("junk")
        for i in range(12000):
            g.create_group(str(i))

    def deep_json(f):
        del f["meta/scene"]
        f["meta/scene"] = "[" * 100000 + "]" * 100000

    def gt_as_dataset(f):
        del f["gt"]
        f["gt"] = np.zeros(3)

    def layer_dataset(f):
        f["gt"].create_group("layers")
        f["gt/layers/1"] = np.zeros(3)

    def view_complete_huge(f):
        del f["view_complete"]
        f.create_dataset("view_complete", shape=(100000, 100000), dtype=bool, chunks=(1000, 1000))

    def gt_shape(f):
        del f["gt/depth"]
        f["gt/depth"] = np.zeros((7, 7), np.float32)

    edits = [
        ("lfsynth_format a string", attr("/", "lfsynth_format", "one"), True),
        ("lfsynth_format a float", attr("/", "lfsynth_format", 1.5), True),
        ("lfsynth_format an array", attr("/", "lfsynth_format", np.array([1, 1])), True),
        ("lfsynth_format 2", attr("/", "lfsynth_format", 2), True),
        ("complete false", attr("/", "complete", False), True),
        ("complete missing", delete_attr("/", "complete"), True),
        ("grid a string", attr("camera", "grid", "3x3"), True),
        ("grid strings", attr("camera", "grid", np.array([b"3", b"3"])), True),
        ("grid 3.5", attr("camera", "grid", np.array([3.5, 3.5])), True),
        ("grid negative", attr("camera", "grid", np.array([-3, 3])), True),
        ("grid three values", attr("camera", "grid", np.array([3, 3, 3])), True),
        ("grid 100000x100000", huge_grid, True),
        ("resolution 0", attr("camera", "resolution", np.array([0, 32])), True),
        ("resolution huge", attr("camera", "resolution", np.array([10**9, 10**9])), True),
        ("baseline a string", attr("camera", "baseline_m", "wide"), True),
        ("baseline nan", attr("camera", "baseline_m", np.array([np.nan, 0.01])), True),
        ("focal 0", attr("camera", "focal_length_mm", 0.0), True),
        ("focus negative", attr("camera", "focus_distance_m", -2.0), True),
        ("pose not rigid", attr("camera", "world_from_center", np.ones((4, 4))), True),
        ("pose wrong shape", attr("camera", "world_from_center", np.eye(3)), True),
        ("camera missing", delete("camera"), True),
        ("camera a dataset", replace_group_with_dataset("camera"), True),
        ("views missing", delete("views"), True),
        ("views a group", replace_views(lambda f: f.create_group("views")), True),
        (
            "views wrong dtype",
            replace_views(
                lambda f: f.create_dataset("views", data=np.zeros((3, 3, 24, 32, 3), np.float32))
            ),
            True,
        ),
        (
            "views wrong shape",
            replace_views(
                lambda f: f.create_dataset("views", data=np.zeros((3, 2, 24, 32, 3), np.uint8))
            ),
            True,
        ),
        (
            "views 5 channels",
            replace_views(
                lambda f: f.create_dataset("views", data=np.zeros((3, 3, 24, 32, 5), np.uint8))
            ),
            True,
        ),
        ("views never written", views_never_written, True),
        ("views declared 16384 square, never written", huge_declared, True),
        ("views in /etc/passwd (external storage)", external_views, True),
        ("views in a file beside (external storage)", external_secret, True),
        ("views virtual from another file", virtual_views, True),
        ("external link", lambda f: f.__setitem__("gt/ext", h5py.ExternalLink(passwd, "/x")), True),
        (
            "external link to an HDF5 file",
            lambda f: f.__setitem__("meta/ext", h5py.ExternalLink(str(other), "/data")),
            True,
        ),
        ("soft-link loop", soft_loop, True),
        (
            "dangling soft link",
            lambda f: f.__setitem__("gt/dangling", h5py.SoftLink("/nowhere")),
            True,
        ),
        ("reference_view outside", attr("gt", "reference_view", np.array([7, 7])), True),
        ("reference_view a string", attr("gt", "reference_view", "centre"), True),
        ("labels names bad JSON", attr("gt/labels", "names", "{not json"), True),
        ("labels names a list", attr("gt/labels", "names", "[1, 2]"), True),
        ("labels names keys", attr("gt/labels", "names", '{"one": "a"}'), True),
        ("labels names deep", attr("gt/labels", "names", "[" * 5000 + "]" * 5000), True),
        ("coverage bad", attr("gt/depth", "coverage", "some"), True),
        ("gt a dataset", gt_as_dataset, True),
        ("gt depth wrong shape", gt_shape, True),
        ("layer named abc", lambda f: f["gt"].create_group("layers/abc"), True),
        ("layer 1 a dataset", layer_dataset, True),
        ("meta missing", delete("meta"), False),
        ("meta a dataset", replace_group_with_dataset("meta"), True),
        (
            "meta scene not JSON",
            lambda f: (f["meta"].__delitem__("scene"), f["meta"].__setitem__("scene", "{bad")),
            True,
        ),
        (
            "meta scene a number",
            lambda f: (f["meta"].__delitem__("scene"), f["meta"].__setitem__("scene", 42)),
            True,
        ),
        ("meta scene deep JSON", deep_json, True),
        (
            "meta provenance a group",
            lambda f: (f["meta"].__delitem__("provenance"), f["meta"].create_group("provenance")),
            True,
        ),
        ("view_complete declared 1e10", view_complete_huge, True),
        ("1500 attributes", many_attrs, False),
        ("200 nested groups", deep_groups, False),
        ("12000 objects", many_objects, True),
        ("versions not JSON", attr("/", "versions", "{"), False),
        ("source bytes", attr("/", "source", np.frombuffer(b"\xff\xfe", np.uint8)), False),
    ]
    out = []
    for i, (name, edit, must_fail) in enumerate(edits):
        out.append((name, edited_copy(base, root / f"malformed_{i:02d}.h5", edit), must_fail))
    return out


def delete_attr(path, name):
    def edit(f):
        del f[path].attrs[name]

    return edit


def replace_group_with_dataset(name):
    def edit(f):
        del f[name]
        f[name] = np.zeros(3)

    return edit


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
        ("TIFF declaring 30000 square", _tiff_declaring(30000, 30000)),
        ("TIFF truncated header", b"II*\x00\x08\x00\x00\x00\x05"),
        ("JPEG truncated", b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01"),
    ]
    return cases


def _tiff_declaring(width: int, height: int) -> bytes:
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


# ----- PFM and cfg -------------------------------------------------------------------------------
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


# ----- LFP ---------------------------------------------------------------------------------------
def bad_lfps(raw_path: Path) -> list[tuple[str, bytes]]:
    from lfsynth.capture.lfp import FILE_MAGIC, reference_of, section_bytes

    data = raw_path.read_bytes()
    cases = truncations(data)[:10] + bit_flips(data, range(6), span=2048, count=12)

    def container(toc: bytes, meta: dict | bytes, raw: bytes = b"\x00" * 1000) -> bytes:
        meta_bytes = meta if isinstance(meta, bytes) else json.dumps(meta).encode()
        refs = {"meta": reference_of(meta_bytes), "raw": reference_of(raw)}
        toc = toc.replace(b"META", refs["meta"].encode()).replace(b"RAW", refs["raw"].encode())
        blob = FILE_MAGIC + b"\x00\x00\x00\x01" + b"\x00\x00\x00\x00"
        blob += section_bytes(b"\x89LFM\r\n\x1a\n", toc, reference_of(toc))
        blob += section_bytes(b"\x89LFM\r\n\x1a\n", meta_bytes, refs["meta"])
        blob += section_bytes(b"\x89LFC\r\n\x1a\n", raw, refs["raw"])
        return blob

    toc = b'{"picture": {"frameArray": [{"frame": {"metadataRef": "META", "imageRef": "RAW"}}]}}'

    def meta(**image):
        base = {
            "width": 40,
            "height": 25,
            "rawDetails": {
                "pixelPacking": {"bitsPerPixel": 12},
                "pixelFormat": {"black": 0, "white": 4095},
            },
        }
        base.update(image)
        return {"image": base}

    cases += [
        ("width abc", container(toc, meta(width="abc"))),
        ("width -240", container(toc, meta(width=-240))),
        ("width 0", container(toc, meta(width=0))),
        ("width 2.5", container(toc, meta(width=2.5))),
        ("width true", container(toc, meta(width=True))),
        ("width 1e9 height 1e9", container(toc, meta(width=10**9, height=10**9))),
        ("width a list", container(toc, meta(width=[40]))),
        ("bits 14", container(toc, meta(rawDetails={"pixelPacking": {"bitsPerPixel": 14}}))),
        ("bits abc", container(toc, meta(rawDetails={"pixelPacking": {"bitsPerPixel": "abc"}}))),
        (
            "black level text",
            container(
                toc,
                meta(
                    rawDetails={
                        "pixelPacking": {"bitsPerPixel": 12},
                        "pixelFormat": {"black": "low", "white": 4095},
                    }
                ),
            ),
        ),
        (
            "white level nan",
            container(
                toc,
                meta(
                    rawDetails={
                        "pixelPacking": {"bitsPerPixel": 12},
                        "pixelFormat": {"black": 0, "white": float("nan")},
                    }
                ),
            ),
        ),
        ("raw too short", container(toc, meta(width=4000, height=4000))),
        ("TOC 100000 deep", container(b"[" * 100000 + b"]" * 100000, meta())),
        ("metadata 100000 deep", container(toc, b"[" * 100000 + b"]" * 100000)),
        ("TOC not JSON", container(b"{not json", meta())),
        ("TOC a list", container(b"[1, 2, 3]", meta())),
        ("TOC without imageRef", container(b'{"picture": {}}', meta())),
        (
            "TOC names missing section",
            container(
                b'{"picture": {"frameArray": [{"frame": {"metadataRef": "sha1-0", "imageRef": "RAW"}}]}}',
                meta(),
            ),
        ),
        ("metadata not UTF-8", container(toc, b"\xff\xfe\x00")),
        (
            "section length 4 GB",
            FILE_MAGIC
            + b"\x00\x00\x00\x01\x00\x00\x00\x00"
            + b"\x89LFM\r\n\x1a\n"
            + b"\x00" * 4
            + b"\xff\xff\xff\xff"
            + b"sha1-x".ljust(80, b"\x00")
            + b"{}",
        ),
        ("header length huge", FILE_MAGIC + b"\x00\x00\x00\x01\xff\xff\xff\xff"),
        (
            "unknown section magic",
            FILE_MAGIC + b"\x00\x00\x00\x01\x00\x00\x00\x00" + b"\x89XYZ\r\n\x1a\n" + b"\x00" * 100,
        ),
        ("wrong magic", b"\x89LFX\r\n\x1a\n" + data[8:]),
        ("empty", b""),
    ]
    return cases


# ----- Raytrix XML -------------------------------------------------------------------------------
def bad_xmls(valid: str) -> list[tuple[str, bytes]]:
    def sub(old, new):
        return valid.replace(old, new, 1).encode()

    import re

    diameter = re.search(r"<diameter[^>]*>[^<]*</diameter>", valid).group(0)
    cases = [
        ("diameter nan", sub(diameter, "<diameter>nan</diameter>")),
        ("diameter inf", sub(diameter, "<diameter>inf</diameter>")),
        ("diameter -16", sub(diameter, "<diameter>-16</diameter>")),
        ("diameter 1e308", sub(diameter, "<diameter>1e308</diameter>")),
        ("diameter text", sub(diameter, "<diameter>sixteen</diameter>")),
        ("diameter missing", sub(diameter, "")),
        (
            "rotation nan",
            re.sub(
                r"<rotation[^>]*>[^<]*</rotation>", "<rotation>nan</rotation>", valid, count=1
            ).encode(),
        ),
        ("no lens types", re.sub(r"<lens_type.*?</lens_type>", "", valid, flags=re.S).encode()),
        (
            "depth range inverted",
            re.sub(r"<min[^>]*>[^<]*</min>", "<min>9</min>", valid, count=1).encode(),
        ),
        (
            "depth range nan",
            re.sub(r"<max[^>]*>[^<]*</max>", "<max>nan</max>", valid, count=1).encode(),
        ),
        (
            "parallel bases",
            re.sub(
                r"(<lens_base_y[^>]*>\s*<x>)[^<]*(</x>\s*<y>)[^<]*(</y>)",
                r"\g<1>1.0\g<2>0.0\g<3>",
                valid,
                count=1,
            ).encode(),
        ),
        (
            "billion laughs",
            b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
            b'<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;"><!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">'
            b'<!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;"><!ENTITY g "&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;">]><RayCalibData><diameter>&g;</diameter></RayCalibData>',
        ),
        (
            "external entity",
            b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><RayCalibData><diameter>&x;</diameter></RayCalibData>',
        ),
        ("10000 deep", b"<RayCalibData>" + b"<a>" * 10000 + b"</a>" * 10000 + b"</RayCalibData>"),
        ("not XML", b"diameter = 16\n"),
        ("truncated", valid.encode()[: len(valid) // 2]),
        ("empty", b""),
        ("binary", bytes(range(256)) * 4),
        (
            "20 MB",
            valid.encode().replace(
                b"</RayCalibData>", b"<pad>" + b"x" * (20 << 20) + b"</pad></RayCalibData>"
            ),
        ),
    ]
    return cases


# ----- scans and picks ---------------------------------------------------------------------------
def bad_scans() -> list[tuple[str, str, bytes]]:
    """``(name, suffix, bytes)``."""
    head = "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, (500, 3)).astype("<f4")
    good = head.format(n=500).encode() + pts.tobytes()
    cases = [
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
            b"ply\nformat binary_middle_endian 1.0\nelement vertex 3\nproperty float x\nend_header\n"
            + bytes(12),
        ),
        (
            "ascii garbage",
            ".ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\na b c\nd e f\n",
        ),
        (
            "ascii short",
            ".ply",
            b"ply\nformat ascii 1.0\nelement vertex 300\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
        ),
        (
            "nan coordinates",
            ".ply",
            head.format(n=500).encode() + np.full((500, 3), np.nan, "<f4").tobytes(),
        ),
        (
            "faces point outside",
            ".ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 99\n",
        ),
        (
            "faces 2e9",
            ".ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2000000000\nproperty list uchar int vertex_indices\nend_header\n"
            + bytes(36 + 13),
        ),
        (
            "header 1 MB",
            ".ply",
            b"ply\nformat ascii 1.0\ncomment " + b"x" * (1 << 20) + b"\nend_header\n",
        ),
        ("empty", ".ply", b""),
        ("not a scan", ".ply", b"hello\n"),
        ("binary STL count 1e9", ".stl", b"\x00" * 80 + struct.pack("<I", 10**9) + bytes(100)),
        ("binary STL truncated", ".stl", b"\x00" * 80 + struct.pack("<I", 10) + bytes(100)),
        ("ascii STL garbage", ".stl", b"solid x\nfacet normal a b c\nendsolid\n"),
        (
            "PCD points 1e12",
            ".pcd",
            b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1000000000000\nHEIGHT 1\nPOINTS 1000000000000\nDATA binary\n"
            + bytes(120),
        ),
        (
            "PCD truncated",
            ".pcd",
            b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 500\nHEIGHT 1\nPOINTS 500\nDATA binary\n"
            + bytes(120),
        ),
        ("PCD garbage", ".pcd", b"VERSION\nFIELDS\nDATA ascii\n1 2\n"),
        ("XYZ garbage", ".xyz", b"one two three\nfour five six\n"),
        ("XYZ empty", ".xyz", b""),
        ("OBJ garbage", ".obj", b"v a b c\nf 1 2 3\n"),
        ("OBJ faces out of range", ".obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n"),
    ]
    return cases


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


# ----- the corpus --------------------------------------------------------------------------------
def write(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def build(root: Path) -> list[Case]:
    """Write every generated input under ``root`` and return the cases that read them."""
    base = base_inputs(root / "base")
    cases: list[Case] = []
    cases += _h5_cases(root, base)
    cases += _hci2013_cases(root, base)
    cases += _folder_cases(root, base)
    cases += _plenoptic_cases(root, base)
    cases += _scan_cases(root, base)
    cases += _cli_cases(root, base)
    import fuzz_cases_disk
    import fuzz_cases_hdf5
    import fuzz_cases_names
    import fuzz_cases_outputs
    import fuzz_cases_scans

    for module in (
        fuzz_cases_names,
        fuzz_cases_outputs,
        fuzz_cases_disk,
        fuzz_cases_scans,
        fuzz_cases_hdf5,
    ):
        cases += module.cases(root / module.__name__, base)
    return cases


def _h5_commands(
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


def _h5_cases(root: Path, base: dict) -> list[Case]:
    data = base["h5"].read_bytes()
    cases = []
    mutated = [(n, d, False) for n, d in truncations(data)]
    mutated += [(n, d, False) for n, d in bit_flips(data, range(24), span=4096, count=24)]
    mutated += [
        (n, d, False)
        for n, d in bit_flips(data, range(100, 106), span=4096, count=24, mode="random")
    ]
    mutated += [(n, d, False) for n, d in bit_flips(data, range(200, 206), count=64)]
    files = [(n, write(root / "h5" / f"m{i:03d}.h5", d), f) for i, (n, d, f) in enumerate(mutated)]
    files += malformed_h5(base["h5"], root / "h5m")
    for i, (name, path, must_fail) in enumerate(files):
        commands = (
            ("info", "validate", "export", "preview")
            if i % 3 == 0
            else ("info", "validate", "export")
        )
        if name.startswith(("views", "grid", "external", "soft", "reference")):
            commands = ("info", "validate", "export", "preview", "estimate")
        out = root / "h5out" / f"{i:03d}"
        out.mkdir(parents=True, exist_ok=True)
        for command, argv, outputs in _h5_commands(path, out, commands):
            fail = must_fail and not (command == "info" and name in ("meta missing",))
            cases.append(
                Case(
                    "hdf5",
                    f"{name} / {command}",
                    argv,
                    [str(path)],
                    [str(o) for o in outputs],
                    must_fail=fail,
                    allowed=(0, 1, 2) if command == "validate" else (0, 2),
                )
            )
    return cases


def _hci2013_cases(root: Path, base: dict) -> list[Case]:
    src = base["hci2013"]
    data = src.read_bytes()
    files = [
        (n, write(root / "h13" / f"t{i:02d}.h5", d), False)
        for i, (n, d) in enumerate(
            truncations(data)[:8] + bit_flips(data, range(8), span=4096, count=16)
        )
    ]

    def edited(name, edit, must_fail=True):
        path = root / "h13" / f"e{len(files):02d}.h5"
        files.append((name, edited_copy(src, path, edit), must_fail))

    def set_attr(key, value):
        return lambda f: f.attrs.__setitem__(key, value)

    edited("dH negative", set_attr("dH", -0.01))
    edited("dH zero", set_attr("dH", 0.0))
    edited("dH a string", set_attr("dH", "wide"))
    edited("focalLength nan", set_attr("focalLength", float("nan")))
    edited("vRes 100000", set_attr("vRes", 100000))
    edited("vRes 2.5", set_attr("vRes", 2.5))
    edited("xRes huge", set_attr("xRes", 10**9))
    edited("shift negative", set_attr("shift", -1.0))
    edited("yRes missing", lambda f: f.attrs.__delitem__("yRes"))
    edited("LF a group", lambda f: (f.__delitem__("LF"), f.create_group("LF")))
    edited(
        "LF float",
        lambda f: (
            f.__delitem__("LF"),
            f.create_dataset("LF", data=np.zeros((3, 3, 24, 32, 3), np.float32)),
        ),
    )
    edited(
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
    )
    edited(
        "GT_DEPTH a group",
        lambda f: (
            (f.__delitem__("GT_DEPTH"), f.create_group("GT_DEPTH"))
            if "GT_DEPTH" in f
            else f.create_group("GT_DEPTH")
        ),
    )
    edited(
        "GT_DEPTH wrong shape",
        lambda f: (
            f.__delitem__("GT_DEPTH") if "GT_DEPTH" in f else None,
            f.__setitem__("GT_DEPTH", np.zeros((5, 5), np.float32)),
        ),
    )
    edited(
        "GT_DEPTH strings",
        lambda f: (
            f.__delitem__("GT_DEPTH") if "GT_DEPTH" in f else None,
            f.__setitem__("GT_DEPTH", np.array([b"a", b"b"])),
        ),
    )
    edited("external link", lambda f: f.__setitem__("ext", h5py.ExternalLink("/etc/passwd", "/")))
    cases = []
    for i, (name, path, must_fail) in enumerate(files):
        out = root / "h13out" / f"{i:02d}.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        cases.append(
            Case(
                "hdf5 (HCI 2013)",
                f"{name} / import",
                ["import", str(path), "--format", "hci2013", "-o", str(out)],
                [str(path)],
                [str(out)],
                must_fail=must_fail,
            )
        )
    return cases


def _folder_cases(root: Path, base: dict) -> list[Case]:
    """PFM, cfg and PNG inside HCI 2016 and Stanford folders, and Stanford file names."""
    cases = []
    hci = base["hci2016"]
    n = 0

    def variant(kind: str, name: str, filename: str, data: bytes, must_fail: bool = True):
        nonlocal n
        folder = root / "folders" / f"{n:03d}"
        shutil.copytree(hci, folder)
        write(folder / filename, data)
        out = root / "folders_out" / f"{n:03d}.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        cases.append(
            Case(
                kind,
                f"{name} / import hci2016",
                ["import", str(folder), "--format", "hci2016", "-o", str(out)],
                [str(folder)],
                [str(out)],
                must_fail=must_fail,
            )
        )
        n += 1

    pfm = (
        hci / "gt_disp_lowres_Cam004.pfm"
    ).read_bytes()  # per-view GT: the importer reads every view's PFM
    for name, data in bad_pfms(pfm, (24, 32)):
        variant("pfm", name, "gt_disp_lowres_Cam004.pfm", data)
    cfg = (hci / "parameters.cfg").read_text()
    for name, data in bad_cfgs(cfg):
        variant("cfg", name, "parameters.cfg", data)
    png = (hci / "input_Cam004.png").read_bytes()
    for name, data in bad_pngs(png):
        variant("png/tiff", name, "input_Cam004.png", data, must_fail=not name.startswith(("xor",)))
    # the same images as Stanford views
    st = base["stanford"]
    names = sorted(p.name for p in st.iterdir() if p.suffix == ".png")
    for name, data in bad_pngs(png)[::2]:
        folder = root / "stanford" / f"{n:03d}"
        shutil.copytree(st, folder)
        write(folder / names[4], data)
        out = root / "folders_out" / f"{n:03d}.h5"
        cases.append(
            Case(
                "png/tiff",
                f"{name} / import stanford",
                ["import", str(folder), "--format", "stanford", "-o", str(out)],
                [str(folder)],
                [str(out)],
                must_fail=not name.startswith("xor"),
            )
        )
        n += 1
    for name, extra in (
        ("stray 99999_99999", "out_99999_99999_0.0_0.0_.png"),
        ("stray 2x0 beyond grid", "out_05_00_0.0_0.0_.png"),
        ("second image for a grid position", "out_00_00_0.0_0.0_.png"),
    ):
        folder = root / "stanford" / f"{n:03d}"
        shutil.copytree(st, folder)
        write(folder / extra, png)
        out = root / "folders_out" / f"{n:03d}.h5"
        cases.append(
            Case(
                "stanford names",
                f"{name} / import stanford",
                ["import", str(folder), "--format", "stanford", "-o", str(out)],
                [str(folder)],
                [str(out)],
                must_fail=True,
            )
        )
        n += 1
    folder = root / "stanford" / f"{n:03d}"
    shutil.copytree(st, folder)
    for p in sorted(
        folder.iterdir()
    ):  # positions that contradict the grid: view (0, 0) moved far right
        if p.name.startswith("out_00_00_"):
            y = p.name.split("_")[3]
            p.rename(folder / f"out_00_00_{y}_777.000000_.png")
    out = root / "folders_out" / f"{n:03d}.h5"
    cases.append(
        Case(
            "stanford names",
            "positions contradict the grid / import stanford",
            ["import", str(folder), "--format", "stanford", "-o", str(out)],
            [str(folder)],
            [str(out)],
            must_fail=True,
        )
    )
    return cases


def _plenoptic_cases(root: Path, base: dict) -> list[Case]:
    cases = []
    out_dir = root / "plen_out"
    out_dir.mkdir(parents=True, exist_ok=True)
    for i, (name, data) in enumerate(bad_lfps(base["lfp_raw"])):
        path = write(root / "lfp" / f"{i:02d}.lfp", data)
        out = out_dir / f"lytro_{i:02d}.h5"
        cases.append(
            Case(
                "lfp",
                f"{name} / capture lytro",
                ["capture", "lytro", str(path), "--white", str(base["lfp_white"]), "-o", str(out)],
                [str(path), str(base["lfp_white"])],
                [str(out)],
                must_fail=not name.startswith("xor"),
            )
        )
    for i, (name, data) in enumerate(bad_lfps(base["lfp_white"])[-12:]):
        path = write(root / "lfp" / f"w{i:02d}.lfp", data)
        out = out_dir / f"lytro_w{i:02d}.h5"
        cases.append(
            Case(
                "lfp",
                f"white {name} / capture lytro",
                ["capture", "lytro", str(base["lfp_raw"]), "--white", str(path), "-o", str(out)],
                [str(path), str(base["lfp_raw"])],
                [str(out)],
                must_fail=True,
            )
        )
    valid = base["xml"].read_text()
    for i, (name, data) in enumerate(bad_xmls(valid)):
        path = write(root / "xml" / f"{i:02d}.xml", data)
        out = out_dir / f"raytrix_{i:02d}.h5"
        cases.append(
            Case(
                "xml",
                f"{name} / capture raytrix",
                [
                    "capture",
                    "raytrix",
                    str(base["raytrix_raw"]),
                    "--calib",
                    str(path),
                    "-o",
                    str(out),
                ],
                [str(path), str(base["raytrix_raw"])],
                [str(out)],
                must_fail=True,
            )
        )
    png = base["raytrix_raw"].read_bytes()
    for i, (name, data) in enumerate(bad_pngs(png)[10:]):
        path = write(root / "rawpng" / f"{i:02d}.png", data)
        out = out_dir / f"raytrix_png_{i:02d}.h5"
        cases.append(
            Case(
                "png/tiff",
                f"{name} / capture raytrix",
                ["capture", "raytrix", str(path), "--calib", str(base["xml"]), "-o", str(out)],
                [str(path), str(base["xml"])],
                [str(out)],
                must_fail=not name.startswith("xor"),
            )
        )
        out = out_dir / f"lytro_png_{i:02d}.h5"
        cases.append(
            Case(
                "png/tiff",
                f"{name} / capture lytro",
                ["capture", "lytro", str(path), "--white", str(path), "-o", str(out)],
                [str(path)],
                [str(out)],
                must_fail=True,
            )
        )
    return cases


def _scan_cases(root: Path, base: dict) -> list[Case]:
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


def _cli_cases(root: Path, base: dict) -> list[Case]:
    out = root / "cli_out"
    out.mkdir(parents=True, exist_ok=True)
    (out / "existing_dir").mkdir(exist_ok=True)
    h5, x = str(base["h5"]), str(out / "x.h5")
    render = ["render", "lambertian_small", "-o", x]
    values = [
        (render + ["--grid", "-3x3"]),
        (render + ["--grid", "0x3"]),
        (render + ["--grid", "3x"]),
        (render + ["--grid", "abc"]),
        (render + ["--grid", "100000x100000"]),
        (render + ["--grid", "3.5x3"]),
        (render + ["--resolution", "100000x100000"]),
        (render + ["--resolution", "-64x64"]),
        (render + ["--resolution", "64"]),
        (render + ["--spp", "0"]),
        (render + ["--spp", "-1"]),
        (render + ["--spp", "abc"]),
        (render + ["--seed", "-1"]),
        (render + ["--seed", str(2**40)]),
        (render + ["--baseline-mm", "nan"]),
        (render + ["--baseline-mm", "-1"]),
        (render + ["--baseline-mm", "inf"]),
        (render + ["--focus-m", "0"]),
        (render + ["--focus-m", "nan"]),
        (render + ["--focus-m", "-2"]),
        (render + ["--set", "nonsense"]),
        (render + ["--set", "no_such_param=1"]),
        (render + ["--mode", "batch", "--backend", "blender"]),
        (render + ["--workers", "0"]),
        [
            "render",
            "lambertian_small",
            "-o",
            "/proc/x.h5",
            "--grid",
            "3x3",
            "--resolution",
            "16x16",
        ],
        ["render", "lambertian_small", "-o", str(out / "existing_dir"), "--overwrite"],
        ["render", "lambertian_small", "-o", str(out / "missing" / "x.h5")],
        ["render", "no_such_scene", "-o", x],
        ["render", h5, "-o", x],
        [
            "capture",
            "raytrix",
            str(base["raytrix_raw"]),
            "--calib",
            str(base["xml"]),
            "-o",
            x,
            "--views",
            "99",
        ],
        [
            "capture",
            "raytrix",
            str(base["raytrix_raw"]),
            "--calib",
            str(base["xml"]),
            "-o",
            x,
            "--views",
            "2",
        ],
        [
            "capture",
            "raytrix",
            str(base["raytrix_raw"]),
            "--calib",
            str(base["xml"]),
            "-o",
            x,
            "--views",
            "-1",
        ],
        [
            "capture",
            "raytrix",
            str(base["raytrix_raw"]),
            "--calib",
            str(base["xml"]),
            "-o",
            x,
            "--view-step-px",
            "nan",
        ],
        [
            "capture",
            "raytrix",
            str(base["raytrix_raw"]),
            "--calib",
            str(base["xml"]),
            "-o",
            x,
            "--view-step-px",
            "0",
        ],
        [
            "capture",
            "raytrix",
            str(base["raytrix_raw"]),
            "--calib",
            str(base["xml"]),
            "-o",
            x,
            "--view-step-px",
            "-inf",
        ],
        [
            "capture",
            "lytro",
            str(base["lfp_raw"]),
            "--white",
            str(base["lfp_white"]),
            "-o",
            x,
            "--views",
            "4",
        ],
        [
            "capture",
            "lytro",
            str(base["lfp_raw"]),
            "--white",
            str(base["lfp_white"]),
            "-o",
            x,
            "--views",
            "99",
        ],
        [
            "capture",
            "lytro",
            str(base["lfp_raw"]),
            "--white",
            str(base["lfp_white"]),
            "-o",
            x,
            "--black",
            "nan",
        ],
        [
            "capture",
            "lytro",
            str(base["lfp_raw"]),
            "--white",
            str(base["lfp_white"]),
            "-o",
            x,
            "--white-level",
            "-5",
        ],
        [
            "capture",
            "simulate",
            "lytro",
            "lambertian_small",
            "-o",
            str(out / "s1"),
            "--size",
            "0x0",
        ],
        [
            "capture",
            "simulate",
            "lytro",
            "lambertian_small",
            "-o",
            str(out / "s2"),
            "--pitch-px",
            "nan",
        ],
        [
            "capture",
            "simulate",
            "lytro",
            "lambertian_small",
            "-o",
            str(out / "s3"),
            "--rotation-deg",
            "inf",
        ],
        [
            "capture",
            "simulate",
            "raytrix",
            "lambertian_small",
            "-o",
            str(out / "s4"),
            "--diameter-px",
            "0",
        ],
        [
            "capture",
            "simulate",
            "gantry",
            "lambertian_small",
            "-o",
            str(out / "s5"),
            "--jitter-mm",
            "-1",
        ],
        ["capture", "simulate", "gantry", "lambertian_small", "-o", str(out / "s6"), "--spp", "0"],
        ["groundtruth", "simulate", "scanned_objects", "-o", str(out / "s7"), "--spacing-mm", "0"],
        ["groundtruth", "simulate", "scanned_objects", "-o", str(out / "s8"), "--picks", "-3"],
        [
            "groundtruth",
            "register",
            h5,
            "--scan",
            str(base["scan"]),
            "--points",
            str(base["picks"]),
            "-o",
            x,
            "--max-incidence-deg",
            "nan",
        ],
        [
            "groundtruth",
            "register",
            h5,
            "--scan",
            str(base["scan"]),
            "--points",
            str(base["picks"]),
            "-o",
            x,
            "--band-px",
            "-1",
        ],
        [
            "groundtruth",
            "register",
            h5,
            "--scan",
            str(base["scan"]),
            "--points",
            str(base["picks"]),
            "-o",
            x,
            "--intrinsics-std",
            "a,b",
        ],
        [
            "groundtruth",
            "register",
            h5,
            "--scan",
            str(base["scan"]),
            "--points",
            str(base["picks"]),
            "-o",
            x,
            "--poisson-depth",
            "99",
        ],
        [
            "groundtruth",
            "pick",
            h5,
            "--scan",
            str(base["scan"]),
            "-o",
            str(out / "p.csv"),
            "--count",
            "0",
        ],
        ["estimate", h5, "-o", str(out / "e.txt")],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--range", "nan:1"],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--range", "1:0"],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--range", "-4"],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--method", "double", "--all-views"],
        ["evaluate", h5, "--method", "st", "-o", str(out / "r1"), "--tolerance", "nan"],
        ["evaluate", h5, "--method", "st", "-o", str(out / "r2"), "--tolerance", "-1"],
        ["evaluate", h5, "-o", str(out / "r3")],
        ["evaluate", h5, "--predictions", str(out / "nothing"), "-o", str(out / "r4")],
        ["evaluate", h5, "--method", "st", "--baseline", str(base["picks"]), "-o", str(out / "r5")],
        ["preview", h5, "-o", str(out / "s.png"), "--row", "-1"],
        ["preview", h5, "-o", str(out / "s.png"), "--col", "100000"],
        ["dataset", "generate", "-o", str(out / "ds"), "--count", "0"],
        [
            "dataset",
            "generate",
            "-o",
            str(out / "ds"),
            "--count",
            "1",
            "--disparity-range",
            "nan:1",
        ],
        ["dataset", "generate", "-o", str(out / "ds"), "--count", "1", "--mirror-fraction", "2"],
        ["dataset", "generate", "-o", str(out / "ds"), "--count", "1", "--glass-fraction", "nan"],
        ["dataset", "generate", "-o", str(out / "ds"), "--count", "1", "--grid", "0x0"],
        ["dataset", "export", str(out / "nope"), "--format", "hci2016", str(out / "dx")],
        ["dataset", "export", h5, "--format", "hci2016", str(out / "dx"), "--split", "a:b"],
        ["import", str(out / "nope"), "-o", x],
        ["import", h5, "-o", x],
        ["import", str(base["stanford"]), "--format", "stanford", "-o", x, "--focal-mm", "nan"],
        ["import", str(base["stanford"]), "--format", "stanford", "-o", x, "--sensor-mm", "-1"],
        ["info", str(out)],
        ["info", "/dev/null"],
        ["validate", str(out / "nope.h5")],
        ["export", h5, "--format", "hci2013", h5, "--overwrite"],
        ["preview", h5, "-o", h5, "--overwrite"],
        ["estimate", h5, "-o", h5, "--overwrite"],
        ["export", h5, "--format", "hci2016", str(base["h5"].parent), "--overwrite"],
        ["--max-pixels", "abc", "info", h5],
        ["--max-pixels", "0", "info", h5],
        ["--max-views", "-1", "info", h5],
        ["--read-timeout", "nan", "info", h5],
        ["--max-pixels", "100", "info", h5],
        ["--max-views", "4", "info", h5],
        ["render"],
        ["nosuchcommand"],
    ]
    inputs = [
        h5,
        str(base["hci2016"]),
        str(base["stanford"]),
        str(base["picks"]),
        str(base["scan"]),
        str(base["xml"]),
        str(base["raytrix_raw"]),
        str(base["lfp_raw"]),
    ]
    cases = []
    for argv in values:
        outputs = sorted(
            {a for a in argv if a.startswith(str(out) + os.sep) and "existing_dir" not in a} | {x}
        )
        cases.append(Case("cli values", " ".join(argv), argv, inputs, outputs, must_fail=True))
    return cases
