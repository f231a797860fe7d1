"""Nothing blows up, nothing is wrongly accepted (split from tests/test_hardening.py): memory
and time (declared sizes checked before anything is allocated), wrong acceptance and unclear
messages, and the one job skeleton.
"""

from __future__ import annotations

import resource
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers_hardening import REPO, edited, lfsynth_cli, make_small_h5, one_error, run

import lfsynth
from lfsynth import CameraGrid
from lfsynth.capture.raytrix import LensType, RaytrixCalibration, write_calibration
from lfsynth.cli.main import main
from lfsynth.core.images import write_image
from lfsynth.core.validate import validate
from lfsynth.core.writer import LightFieldWriter
from lfsynth.interop import export_lightfield


@pytest.fixture
def small_h5(tmp_path) -> Path:
    return make_small_h5(tmp_path / "in.h5")


# ----- memory and time ---------------------------------------------------------------------------
def limited(argv, limit_gb: float = 1.5) -> subprocess.CompletedProcess:
    """lfsynth in a child with ``RLIMIT_AS`` of ``limit_gb`` on top of what the imports need."""

    def cap():
        soft = int(
            (limit_gb + 1.5) * 2**30
        )  # ~1.4 GB of address space are the libraries themselves
        resource.setrlimit(resource.RLIMIT_AS, (soft, soft))

    return subprocess.run(
        [sys.executable, "-m", "lfsynth.cli.main", *map(str, argv)],
        capture_output=True,
        text=True,
        preexec_fn=cap,
        timeout=120,
    )


def test_declared_sizes_are_checked_before_anything_is_allocated(small_h5, tmp_path):
    grid = edited(
        small_h5,
        tmp_path / "grid.h5",
        lambda f: f["camera"].attrs.__setitem__("grid", np.array([100000, 100000])),
    )

    def never_written(f):
        f["camera"].attrs["resolution"] = np.array(
            [8192, 8192]
        )  # 0.6 GP in all: within --max-total-pixels
        del f["views"]
        f.create_dataset(
            "views", shape=(3, 3, 8192, 8192, 3), dtype=np.uint8, chunks=(1, 1, 2048, 2048, 3)
        )

    huge = edited(small_h5, tmp_path / "huge.h5", never_written)
    result = limited(["validate", grid])  # a problem of the file: listed, exit 1
    assert result.returncode == 1 and "limit" in result.stdout, result.stdout + result.stderr
    cases = [(["info", grid], grid, "limit")]
    cases += [
        ([c, huge, *rest], huge, "were ever written")
        for c, *rest in (
            ["export", "--format", "hci2016", tmp_path / "x"],
            ["preview", "-o", tmp_path / "p.png"],
            ["estimate", "-o", tmp_path / "d.pfm"],
        )
    ]
    for argv, path, word in cases:
        t0 = time.perf_counter()
        result = limited(argv)
        assert result.returncode == 2, result.stderr
        assert time.perf_counter() - t0 < 30
        lines = result.stderr.strip().splitlines()
        assert (
            len(lines) == 1
            and lines[0].startswith(f"lfsynth: error: {path}: ")
            and word in lines[0]
        ), result.stderr


def _png_declaring(width: int, height: int) -> bytes:
    def chunk(kind, data):
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\x00" * (1 << 20), 9))
        + chunk(b"IEND", b"")
    )


def test_a_small_png_declaring_a_huge_image_is_not_decoded(small_h5, tmp_path):
    hci = tmp_path / "hci"
    with lfsynth.open(small_h5) as lf:
        export_lightfield(lf, "hci2016", hci)
    bomb = _png_declaring(30000, 30000)
    assert len(bomb) < 10_000
    (hci / "input_Cam004.png").write_bytes(bomb)
    raw = tmp_path / "raw.png"
    raw.write_bytes(bomb)
    xml = tmp_path / "calib.xml"
    xml.write_text("<RayCalibData><diameter>16</diameter></RayCalibData>")
    for argv, path in (
        (["import", hci, "-o", tmp_path / "o.h5"], hci / "input_Cam004.png"),
        (["capture", "lytro", raw, "--white", raw, "-o", tmp_path / "l.h5"], raw),
    ):
        result = limited(argv, limit_gb=0.5)
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert (
            len(lines) == 1
            and lines[0].startswith(f"lfsynth: error: {path}: ")
            and "30000x30000 px" in lines[0]
        ), result.stderr


def test_huge_declared_grids_are_refused_before_lists_are_built(small_h5, tmp_path, capsys):
    hci = tmp_path / "hci"
    with lfsynth.open(small_h5) as lf:
        export_lightfield(lf, "hci2016", hci)
        export_lightfield(lf, "stanford", tmp_path / "st")
    cfg = hci / "parameters.cfg"
    cfg.write_text(cfg.read_text().replace("num_cams_x = 3", "num_cams_x = 100000"))
    write_image(tmp_path / "st" / "out_99999_99999_0.0_0.0_.png", np.zeros((24, 32, 3), np.uint8))
    for argv, path in (
        (["import", hci, "-o", tmp_path / "a.h5"], cfg),
        (["import", tmp_path / "st", "-o", tmp_path / "b.h5"], tmp_path / "st"),
    ):
        t0 = time.perf_counter()
        code, lines, _ = run(argv, capsys)
        assert code == 2 and time.perf_counter() - t0 < 10
        one_error(lines, path, "limit")


def test_raytrix_views_beyond_the_micro_image_are_refused_at_once(tmp_path, capsys):
    write_calibration(
        tmp_path / "calib.xml",
        RaytrixCalibration(
            16.0, 0.0, (0.0, 0.0), (1.0, 0.0), (0.5, 3**0.5 / 2), (LensType((0, 0), 2.0, 8.0),)
        ),
    )
    write_image(tmp_path / "raw.png", np.full((160, 192), 128, np.uint8))
    for extra, option in (
        (["--views", "99"], "--views"),
        (["--view-step-px", "nan"], "--view-step-px"),
        (["--views", "4"], "--views"),
    ):
        t0 = time.perf_counter()
        code, lines, _ = run(
            [
                "capture",
                "raytrix",
                tmp_path / "raw.png",
                "--calib",
                tmp_path / "calib.xml",
                "-o",
                tmp_path / "o.h5",
                *extra,
            ],
            capsys,
        )
        assert code == 2 and time.perf_counter() - t0 < 10
        one_error(lines, option)


# ----- wrong acceptance and unclear messages -----------------------------------------------------
def test_validate_refuses_fractional_grids_and_a_missing_meta(small_h5, tmp_path):
    fractional = edited(
        small_h5,
        tmp_path / "frac.h5",
        lambda f: f["camera"].attrs.__setitem__("grid", np.array([3.5, 3.5])),
    )
    assert any("grid" in p for p in validate(fractional))
    no_meta = edited(small_h5, tmp_path / "nometa.h5", lambda f: f.__delitem__("meta"))
    assert any("/meta missing" in p for p in validate(no_meta))


def test_stanford_positions_must_agree_with_the_grid(small_h5, tmp_path, capsys):
    folder = tmp_path / "st"
    with lfsynth.open(small_h5) as lf:
        export_lightfield(lf, "stanford", folder)
    first = next(folder.glob("out_00_00_*"))
    first.rename(folder / f"out_00_00_{first.name.split('_')[3]}_555.000000_.png")
    code, lines, _ = run(["import", folder, "-o", tmp_path / "x.h5"], capsys)
    one_error(lines, folder, "positions", "grid")


def test_hci2013_negative_spacing_is_named(small_h5, tmp_path, capsys):
    path = tmp_path / "lf.h5"
    with lfsynth.open(small_h5) as lf:
        export_lightfield(lf, "hci2013", path)
    with h5py.File(path, "r+") as f:
        f.attrs["dH"] = -0.01
    code, lines, _ = run(["import", path, "-o", tmp_path / "x.h5"], capsys)
    one_error(lines, path, "dH", "spacing")


def _png_with_a_libpng_warning(path: Path) -> None:
    write_image(path, np.zeros((24, 32, 3), np.uint8))
    data = path.read_bytes()
    text = b"Comment\x00hello"
    bad_crc = struct.pack(">I", len(text)) + b"tEXt" + text + struct.pack(">I", 1234)
    path.write_bytes(data[:33] + bad_crc + data[33:])


def test_native_libraries_stay_quiet_unless_verbose(small_h5, tmp_path):
    hci = tmp_path / "hci"
    with lfsynth.open(small_h5) as lf:
        export_lightfield(lf, "hci2016", hci)
    _png_with_a_libpng_warning(hci / "input_Cam004.png")
    quiet = lfsynth_cli("import", hci, "-o", tmp_path / "a.h5")
    assert quiet.returncode == 0 and "libpng" not in quiet.stderr, quiet.stderr
    loud = lfsynth_cli("--verbose", "import", hci, "-o", tmp_path / "b.h5")
    assert loud.returncode == 0 and "libpng warning" in loud.stderr


def test_bad_values_get_one_short_line(capsys, tmp_path):
    for argv, option in (
        (["render", "default", "-o", tmp_path / "x.h5", "--grid", "-3x3"], "--grid"),
        (["estimate", "x.h5", "-o", tmp_path / "x.pfm", "--range", "-4"], "--range"),
        (["render", "default", "-o", tmp_path / "x.h5", "--spp", "many"], ""),
    ):
        code, lines, _ = run(argv, capsys)
        assert code == 2 and len(lines) == 1, lines
        assert "usage:" not in lines[0] and option in lines[0]


def test_sizes_are_written_height_first(tmp_path, capsys):
    code, _, out = run(
        [
            "render",
            "lambertian_small",
            "-o",
            tmp_path / "x.h5",
            "--grid",
            "1x1",
            "--resolution",
            "32x16",
            "--spp",
            "1",
        ],
        capsys,
    )
    assert code == 0
    assert "32x16 px (height x width)" in out
    with lfsynth.open(tmp_path / "x.h5") as lf:
        assert lf.camera.resolution == (32, 16)


# ----- one job skeleton --------------------------------------------------------------------------
def test_jobs_record_provenance_and_timings_in_one_place(small_h5, tmp_path):
    hci = tmp_path / "hci"
    with lfsynth.open(small_h5) as lf:
        export_lightfield(lf, "hci2016", hci)
    assert main(["import", str(hci), "-o", str(tmp_path / "a.h5")]) == 0
    with lfsynth.open(tmp_path / "a.h5") as lf:
        job = lf.meta("provenance")["job"]
    assert job["command"] == "import hci2016" and job["inputs"] == [str(hci.resolve())]
    assert job["started"] <= job["finished"] and "lfsynth" in job


def test_extra_datasets_go_through_declared_writer_methods(small_h5, tmp_path):
    camera = CameraGrid(grid=(1, 1), resolution=(4, 4))
    with LightFieldWriter(tmp_path / "x.h5", camera) as writer:
        writer.write_view(0, 0, np.zeros((4, 4, 3), np.uint8))
        with pytest.raises(ValueError, match="unknown extra dataset"):
            writer.write_extra("capture/anything", np.zeros(3))
        writer.write_extra("capture/virtual_depth", np.ones((4, 4)))
    with h5py.File(tmp_path / "x.h5") as f:
        assert f["capture/virtual_depth"].dtype == np.float32
    for path in [
        *REPO.glob("capture/*.py"),
        *REPO.glob("groundtruth/*.py"),
        *REPO.glob("lfsynth/render/*.py"),
        *REPO.glob("lfsynth/interop/*.py"),
    ]:
        text = path.read_text()
        assert (
            "writer.file" not in text
            and "except BaseException:\n        writer.close()" not in text
        ), path
