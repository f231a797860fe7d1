"""Bad input is one line and exit 2 however it arrives: defaults that apply, totals bounded per
input, user code and missing GT reported as the input's problem, warnings of a failed command
held back, native libraries kept quiet, every distortion block of a calibration read."""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import zlib

import h5py
import numpy as np
import pytest

from lfsynth.cli.main import main
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.interop import export_lightfield


def _png(path, width: int, height: int, image: np.ndarray | None = None) -> None:
    """A grey PNG declaring ``width × height``: ``image`` (uint8 [Y, X]) or no pixel data at all."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    rows = b"" if image is None else b"".join(b"\0" + row.tobytes() for row in image)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )


def _one_line(capsys, argv) -> str:
    code = main([str(a) for a in argv])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 2 and len(err) == 1 and err[0].startswith("lfsynth: error: "), (code, err)
    return err[0]


def test_eslf_takes_its_documented_14_views_when_views_is_not_given(tmp_path, capsys):
    image = (np.indices((14 * 6, 14 * 8)).sum(axis=0) * 7 % 251).astype(np.uint8)
    _png(tmp_path / "e.png", image.shape[1], image.shape[0], image)
    assert (
        main(["import", str(tmp_path / "e.png"), "--format", "eslf", "-o", str(tmp_path / "e.h5")])
        == 0
    )
    with LightField(tmp_path / "e.h5") as lf:
        assert lf.camera.grid == (14, 14) and lf.camera.resolution == (6, 8)
        assert np.array_equal(
            lf.view(0, 0)[..., 0], image[::14, ::14]
        )  # view (0, 0): the first pixel of every 14×14 block
    capsys.readouterr()
    (tmp_path / "empty.png").write_bytes(b"")
    assert "not a readable image" in _one_line(
        capsys, ["import", tmp_path / "empty.png", "--format", "eslf", "-o", tmp_path / "x.h5"]
    )
    (tmp_path / "folder.png").mkdir()
    assert "is a folder" in _one_line(
        capsys, ["import", tmp_path / "folder.png", "--format", "eslf", "-o", tmp_path / "x.h5"]
    )


@pytest.mark.parametrize("fmt", ["folder", "stanford"])
def test_the_pixels_of_all_views_together_are_bounded_before_any_is_decoded(tmp_path, capsys, fmt):
    """Nine 16000² headers are each under --max-pixels but 2.3 GP together."""
    folder = tmp_path / "v"
    folder.mkdir()
    for r in range(3):
        for c in range(3):
            _png(
                folder
                / (
                    f"{r}_{c}.png"
                    if fmt == "folder"
                    else f"out_{r:02d}_{c:02d}_{-r:.6f}_{c:.6f}_.png"
                ),
                16000,
                16000,
            )
    line = _one_line(capsys, ["import", folder, "--format", fmt, "-o", tmp_path / "x.h5"])
    assert "9 views of 2304 MP together" in line and "--max-total-pixels" in line
    # the bound is a setting: raised, the same folder gets as far as the (absent) pixel data
    assert "--max-total-pixels" not in _one_line(
        capsys,
        [
            "--max-total-pixels",
            str(3 * 10**9),
            "import",
            folder,
            "--format",
            fmt,
            "-o",
            tmp_path / "x.h5",
        ],
    )


def test_an_hci_cfg_declaring_too_many_pixels_in_all_is_refused(tmp_path, plates_h5, capsys):
    with LightField(plates_h5) as lf:
        export_lightfield(lf, "hci2016", tmp_path / "hci")
    cfg = tmp_path / "hci" / "parameters.cfg"
    text = (
        cfg.read_text()
        .replace("image_resolution_x_px = 64", "image_resolution_x_px = 16000")
        .replace("image_resolution_y_px = 48", "image_resolution_y_px = 16000")
    )
    cfg.write_text(
        text.replace("num_cams_x = 5", "num_cams_x = 9").replace("num_cams_y = 5", "num_cams_y = 9")
    )
    assert "together" in _one_line(
        capsys, ["import", tmp_path / "hci", "--format", "hci2016", "-o", tmp_path / "x.h5"]
    )


def test_a_view_over_the_pixel_limit_is_bad_input_not_an_internal_error(tmp_path, capsys):
    (tmp_path / "v").mkdir()
    _png(tmp_path / "v" / "0_0.png", 30000, 30000)
    assert "--max-pixels" in _one_line(
        capsys, ["import", tmp_path / "v", "--format", "folder", "-o", tmp_path / "x.h5"]
    )


def test_evaluate_without_ground_truth_names_the_input(tmp_path, plates_h5, capsys):
    shutil.copy(plates_h5, tmp_path / "nogt.h5")
    with h5py.File(tmp_path / "nogt.h5", "a") as f:
        del f["gt"]
    assert "no ground-truth disparity" in _one_line(
        capsys, ["evaluate", tmp_path / "nogt.h5", "--method", "st", "-o", tmp_path / "r"]
    )
    with LightField(plates_h5) as lf:
        export_lightfield(lf, "hci2016", tmp_path / "hci")
    for path in (tmp_path / "hci").glob("gt_*.pfm"):
        path.unlink()
    line = _one_line(capsys, ["evaluate", tmp_path / "hci", "--method", "st", "-o", tmp_path / "r"])
    assert (
        f"{tmp_path / 'hci'}: has no ground-truth disparity" in line
    )  # the folder given, not a temporary import


def test_a_deeply_nested_baseline_is_refused_in_one_line(tmp_path, plates_h5, capsys):
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    assert "nested deeper" in _one_line(
        capsys,
        [
            "evaluate",
            plates_h5,
            "--method",
            "st",
            "--baseline",
            tmp_path / "deep.json",
            "-o",
            tmp_path / "r",
        ],
    )
    (tmp_path / "list.json").write_text("[1, 2]")
    assert "list.json" in _one_line(
        capsys,
        [
            "evaluate",
            plates_h5,
            "--method",
            "st",
            "--baseline",
            tmp_path / "list.json",
            "-o",
            tmp_path / "r",
        ],
    )


ESTIMATORS = """
import numpy as np
def raises(views, camera):
    raise RuntimeError("no convergence")
def text(views, camera):
    return "hello"
def nothing(views, camera):
    return None
def cube(views, camera):
    return np.zeros((2, 2, 2))
"""


@pytest.mark.parametrize(
    "name, says",
    [
        ("raises", "raised RuntimeError: no convergence"),
        ("text", "returned str"),
        ("nothing", "returned NoneType"),
        ("cube", "returned an array of 3 axes"),
    ],
)
def test_a_user_estimator_that_fails_is_reported_as_its_failure(
    tmp_path, plates_h5, capsys, monkeypatch, name, says
):
    (tmp_path / "my_estimators.py").write_text(ESTIMATORS)
    monkeypatch.syspath_prepend(str(tmp_path))
    line = _one_line(
        capsys,
        ["evaluate", plates_h5, "--estimator", f"my_estimators:{name}", "-o", tmp_path / "r"],
    )
    assert f"my_estimators:{name}: the estimator {says}" in line and not os.path.exists(
        tmp_path / "r"
    )


USER_ESTIMATOR = """
import json
import numpy as np
def sweep(views, camera, disparity_range=(-4.0, 4.0)):
    with open("seen.json", "w") as f:
        json.dump({"range": list(disparity_range), "views": list(views.shape)}, f)
    return np.full(views.shape[2:4], 0.5 * sum(disparity_range), np.float32)
"""


@pytest.mark.parametrize("spec", ["./myest.py:sweep", "myest.py:sweep", "myest:sweep"])
def test_a_user_estimator_is_found_by_file_or_module_name_in_the_current_folder(
    tmp_path, plates_h5, monkeypatch, spec
):
    """``--estimator`` takes ``file.py:function`` and ``module:function`` from the folder the
    command runs in (not on the import path before), and the function receives ``--range`` as
    ``disparity_range=(min, max)`` (docs/estimators.md)."""
    (tmp_path / "myest.py").write_text(USER_ESTIMATOR)
    monkeypatch.chdir(tmp_path)
    argv = ["evaluate", plates_h5, "--estimator", spec, "--range=-1:2", "-o", tmp_path / "r"]
    assert main([str(a) for a in argv]) == 0
    seen = json.loads((tmp_path / "seen.json").read_text())
    assert seen["range"] == [-1.0, 2.0] and len(seen["views"]) == 5
    metrics = json.loads(next((tmp_path / "r").rglob("metrics.json")).read_text())
    assert metrics["scenes"], metrics.keys()


@pytest.mark.parametrize(
    "source, spec, says",
    [
        ("import no_such_package_xyz\n", "broken.py:f", "ModuleNotFoundError"),
        ("raise ValueError('bad config')\n", "broken:f", "ValueError: bad config"),
        ("x = 1\n", "broken.py:f", "has no 'f'"),
        ("f = 3\n", "broken.py:f", "is not a function"),
        (None, "missing.py:f", "no such file"),
        (None, "myest", "expected module:function"),
    ],
)
def test_a_user_estimator_that_cannot_be_imported_is_one_line(
    tmp_path, plates_h5, capsys, monkeypatch, source, spec, says
):
    if source is not None:
        (tmp_path / "broken.py").write_text(source)
    monkeypatch.chdir(tmp_path)
    line = _one_line(capsys, ["evaluate", plates_h5, "--estimator", spec, "-o", tmp_path / "r"])
    assert spec in line and says in line, line
    assert not os.path.exists(tmp_path / "r")


def test_a_folder_of_scenes_with_a_link_or_no_scene_is_one_line(tmp_path, plates_h5, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "manifest.json").write_text("{}")
    line = _one_line(capsys, ["evaluate", empty, "--method", "st", "-o", tmp_path / "r"])
    assert "empty" in line and "holds no scene" in line
    linked = tmp_path / "linked"
    linked.mkdir()
    os.symlink(plates_h5, linked / "plates.h5")
    line = _one_line(capsys, ["evaluate", linked, "--method", "st", "-o", tmp_path / "r"])
    assert "plates.h5" in line and "link" in line and not os.path.exists(tmp_path / "r")


def test_a_failed_command_prints_its_error_alone(tmp_path, plates_h5, capsys):
    """The folder import warns that it assumes intrinsics; when it then fails, only the error is
    shown (the warning belongs to a result, and there is none)."""
    with LightField(plates_h5) as lf:
        export_lightfield(lf, "stanford", tmp_path / "st")
    folder = tmp_path / "views"
    folder.mkdir()
    for i, path in enumerate(sorted((tmp_path / "st").glob("out_*.png"))):
        shutil.copy(path, folder / f"{i // 5}_{i % 5}.png")
    data = (folder / "4_4.png").read_bytes()
    (folder / "4_4.png").write_bytes(
        data[: len(data) // 2]
    )  # the header is intact, the pixels are cut
    _one_line(capsys, ["import", folder, "--format", "folder", "-o", tmp_path / "x.h5"])
    (folder / "4_4.png").write_bytes(data)
    assert main(["import", str(folder), "--format", "folder", "-o", str(tmp_path / "x.h5")]) == 0
    assert "assuming" in capsys.readouterr().err  # shown when the import succeeds


def test_libraw_prints_nothing_of_its_own_for_a_truncated_raw(tmp_path, capfd):
    from lfsynth.capture.photos import read_photo
    from lfsynth.simulation.gantry import write_dng

    path = write_dng(str(tmp_path / "t.dng"), np.full((32, 48, 3), 0.3))
    data = open(path, "rb").read()
    with open(path, "wb") as f:
        f.write(data[: len(data) - 1500])
    capfd.readouterr()
    with pytest.raises(InputError):
        read_photo(path).image  # noqa: B018 - decoding is the point
    assert capfd.readouterr().err == ""


def test_every_distortion_block_of_a_raytrix_calibration_is_checked(tmp_path):
    from lfsynth.capture.raytrix_calibration import (
        LensType,
        RaytrixCalibration,
        read_calibration,
        write_calibration,
    )

    calib = RaytrixCalibration(
        16.0,
        0.0,
        (0.0, 0.0),
        (1.0, 0.0),
        (0.5, math.sqrt(3) / 2),
        (LensType((0, 0), 2.0, 4.0), LensType((1, 0), 3.0, 6.0), LensType((2, 0), 5.0, 8.0)),
    )
    path = write_calibration(tmp_path / "calib.xml", calib)
    assert read_calibration(path).diameter_px == 16.0
    text = open(path, encoding="utf-8").read()
    second = (
        '<distortion type="radial"><function>Brown</function>'
        '<parameter count="2">0.1 0.01</parameter></distortion>'
    )
    with open(tmp_path / "two.xml", "w", encoding="utf-8") as f:
        f.write(text.replace("</distortion>", "</distortion>" + second, 1))
    with pytest.raises(InputError, match="block 2 function 'Brown' with 2 parameter"):
        read_calibration(tmp_path / "two.xml")


def test_a_light_field_declaring_too_many_pixels_in_all_is_refused_at_open(
    tmp_path, plates_h5, capsys
):
    """64×64 views of 8192² are each within the bounds, 275 GP together: refused before the
    views are looked at (the camera declares them)."""
    with h5py.File(plates_h5, "a") as f:
        f["camera"].attrs["grid"] = np.array([64, 64])
        f["camera"].attrs["resolution"] = np.array([8192, 8192])
    for argv in (
        ["info", plates_h5],
        ["export", plates_h5, "--format", "hci2016", tmp_path / "hci"],
        ["estimate", plates_h5, "-o", tmp_path / "d.pfm"],
    ):
        assert "4096 views of 274878 MP together" in _one_line(capsys, argv)
