"""Folders of views as archives publish them (R_C.png as HCI 2013 releases, NNNN_RR_CC.png as
decoded Lytro sets, Stanford crops that start at row 5) and Lytro ESLF images: the grid order is
checked by the sign of the structure tensor's disparity against the analytic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

import lfsynth
from lfsynth import CameraGrid
from lfsynth.analysis import ESTIMATORS, load
from lfsynth.cli.main import main
from lfsynth.core.images import write_image
from lfsynth.interop import import_lightfield
from lfsynth.simulation.testpattern import write_test_pattern


@pytest.fixture(scope="module")
def pattern(tmp_path_factory):
    """A 9x9 analytic light field of textured plates (disparities of both signs), its views and
    GT."""
    path = tmp_path_factory.mktemp("pattern") / "plates.h5"
    camera = CameraGrid(
        grid=(9, 9),
        resolution=(64, 80),
        baseline_m=(0.01, 0.01),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=2.0,
    )
    write_test_pattern(str(path), camera)
    with lfsynth.open(path) as lf:
        return lf.views(), lf.gt("disparity")


def _structure_tensor_agrees(path, gt) -> float:
    """Correlation of the structure tensor's centre-view disparity with the GT."""
    with lfsynth.open(path) as lf:
        views, camera = load(lf)
        estimate = ESTIMATORS["st"](views, camera).disparity
    inner = (slice(8, -8), slice(8, -8))
    e, g = estimate[inner].ravel(), gt[inner].ravel()
    ok = np.isfinite(e) & np.isfinite(g)
    return float(np.corrcoef(e[ok], g[ok])[0, 1])


@pytest.mark.parametrize("name", ["{r}_{c}.png", "{i:04d}_{r:02d}_{c:02d}.png"])
def test_one_based_folders_import_in_grid_order(pattern, tmp_path, name):
    views, gt = pattern
    folder = tmp_path / "views"
    folder.mkdir()
    for v in range(9):
        for h in range(9):
            write_image(folder / name.format(r=v + 1, c=h + 1, i=v * 9 + h + 1), views[v, h])
    out = tmp_path / "in.h5"
    with pytest.warns(UserWarning, match="no intrinsics"):
        import_lightfield(folder, out, first=1)  # the layout is detected
    with lfsynth.open(out) as lf:
        assert lf.shape[:2] == (9, 9) and np.array_equal(lf.views(), views)
        assert lf.meta("provenance")["first_row"] == 1 and not lf.meta("provenance")["subset"]
    assert _structure_tensor_agrees(out, gt) > 0.9
    # the same folder with the grid turned over (rows and columns reversed) is caught by the sign
    swapped = tmp_path / "swapped"
    swapped.mkdir()
    for v in range(9):
        for h in range(9):
            write_image(swapped / name.format(r=9 - v, c=9 - h, i=v * 9 + h + 1), views[v, h])
    with pytest.warns(UserWarning):
        import_lightfield(swapped, tmp_path / "swapped.h5", "folder")
    assert _structure_tensor_agrees(tmp_path / "swapped.h5", gt) < -0.5


def test_a_stanford_crop_starting_at_row_5_imports(tmp_path):
    camera = CameraGrid(
        grid=(12, 12),
        resolution=(24, 32),
        baseline_m=(0.01, 0.01),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=2.0,
    )
    write_test_pattern(str(tmp_path / "big.h5"), camera)
    with lfsynth.open(tmp_path / "big.h5") as lf:
        views = lf.views()
    crop = tmp_path / "crop"
    crop.mkdir()
    for v in range(5, 12):
        for h in range(5, 12):
            write_image(
                crop / f"out_{v:02d}_{h:02d}_{-10.0 * v:.6f}_{10.0 * h:.6f}_.png", views[v, h]
            )
    assert main(["import", str(crop), "-o", str(tmp_path / "crop.h5")]) == 0
    with lfsynth.open(tmp_path / "crop.h5") as lf:
        assert lf.shape[:2] == (7, 7) and np.array_equal(lf.views(), views[5:, 5:])
        assert lf.camera.baseline_m == pytest.approx((0.01, 0.01))
        assert lf.meta("provenance")["first_row"] == 5


def test_eslf_images_deinterleave(pattern, tmp_path):
    views, gt = pattern
    n = 9
    V, H, Y, X, C = views.shape
    eslf = np.zeros((Y * n, X * n, C), np.uint8)
    for v in range(n):
        for h in range(n):
            eslf[v::n, h::n] = views[v, h]
    write_image(tmp_path / "scene.eslf.png", eslf)
    assert (
        main(
            [
                "import",
                str(tmp_path / "scene.eslf.png"),
                "--format",
                "eslf",
                "--views",
                "9",
                "--central",
                "7",
                "-o",
                str(tmp_path / "e.h5"),
            ]
        )
        == 0
    )
    with lfsynth.open(tmp_path / "e.h5") as lf:
        assert lf.shape[:2] == (7, 7) and np.array_equal(lf.views(), views[1:8, 1:8])


def test_bad_folders_are_one_line_errors(pattern, tmp_path, capsys):
    views, _ = pattern

    def folder(name, files):
        path = tmp_path / name
        path.mkdir()
        for file, image in files.items():
            write_image(path / file, image)
        return path

    small = views[0, 0][:32]
    cases = [
        (
            folder(
                "mixed",
                {
                    "0_0.png": views[0, 0],
                    "0_1.png": small,
                    "1_0.png": views[1, 0],
                    "1_1.png": views[1, 1],
                },
            ),
            "0_1.png",
            "is 32x80",
        ),
        (
            folder("gap", {"0_0.png": views[0, 0], "0_1.png": views[0, 1], "1_0.png": views[1, 0]}),
            "gap",
            "1 of 4 views of the 2x2 grid",
        ),
        (
            folder("twice", {"0_0.png": views[0, 0], "00_00.png": views[0, 1]}),
            "00_00.png",
            "second image for row 0, column 0",
        ),
        (folder("none", {"a.png": views[0, 0]}), "none", "no view images named in a known layout"),
    ]
    for src, named, problem in cases:
        out = tmp_path / f"{src.name}.h5"
        assert main(["import", str(src), "--format", "folder", "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and named in err[0] and problem in err[0], err
        assert not out.exists()
    for args, problem in (
        (["--format", "folder", "--pattern", "{row}.png"], "names {row} and {col}"),
        (["--format", "folder", "--first", "1"], "lies below --first 1"),
        (
            ["--format", "hci2016", "--pattern", "{row}_{col}.png"],
            "--pattern: applies to --format folder",
        ),
    ):
        assert main(["import", str(cases[0][0]), *args, "-o", str(tmp_path / "x.h5")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and problem in err[0], err
