"""Gantry capture readers against untrusted input: rig manifests, calibration JSON and board
specs.

Every bad file must give one :class:`InputError` naming the file and the problem, before
anything is decoded or allocated for a declared size, never a traceback and never a hang.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from helpers_capture_hardening import PROPERTY, one_line_error
from hypothesis import given
from hypothesis import strategies as st

from lfsynth.capture import calibrate
from lfsynth.capture import rig as riglib
from lfsynth.capture.calibrate import Calibration, parse_board
from lfsynth.capture.rig import Rig, load_rig
from lfsynth.core.errors import InputError
from lfsynth.core.images import write_image


# ----- rig manifests ----------------------------------------------------------------------------
def _manifest(
    tmp_path,
    grid: str = "rows = 1\ncols = 2\nstep_mm = [10, 10]",
    images: str = 'pattern = "v{index}.png"',
    extra: str = "",
    write=True,
):
    if write:
        for i in range(2):
            write_image(tmp_path / f"v{i}.png", np.zeros((4, 4, 3), np.uint8))
    path = tmp_path / "rig.toml"
    path.write_text(f"[grid]\n{grid}\n\n[images]\n{images}\n{extra}")
    return path


@pytest.mark.parametrize(
    "grid, problem",
    [
        (
            'rows = "2"\ncols = 2\nstep_mm = [10, 10]',
            "[grid] rows is '2' (a positive integer expected)",
        ),
        ("rows = true\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is True"),
        ("rows = 1.5\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is 1.5"),
        ("rows = -1\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is -1"),
        ("rows = nan\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is nan"),
        ("cols = 2\nstep_mm = [10, 10]", "[grid] rows is None"),
        (
            "rows = 1\ncols = 2\nstep_mm = [-10, 10]",
            "step_mm is [-10, 10] (two finite positive numbers, mm, expected)",
        ),
        ("rows = 1\ncols = 2\nstep_mm = [nan, 10]", "step_mm is [nan, 10]"),
        ("rows = 1\ncols = 2\nstep_mm = [inf, 10]", "step_mm is [inf, 10]"),
        ('rows = 1\ncols = 2\nstep_mm = "10,10"', "step_mm is '10,10'"),
        ('rows = 1\ncols = 2\nstep_mm = ["10", 10]', "step_mm is ['10', 10]"),
        ("rows = 1\ncols = 2\nstep_mm = [10, 10, 10]", "step_mm is [10, 10, 10]"),
        ("rows = 1\ncols = 2\nstep_mm = [10, 10]\norder = 3", "unknown order 3"),
        (
            "rows = 100000\ncols = 100000\nstep_mm = [10, 10]",
            "10000000000 views, more than the limit of",
        ),
    ],
)
def test_bad_grids_name_the_manifest(tmp_path, grid, problem):
    path = _manifest(tmp_path, grid)
    start = time.perf_counter()
    with pytest.raises(InputError) as info:
        load_rig(path)
    assert info.value.path == str(path) and problem in info.value.problem, info.value.problem
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize(
    "images, extra, problem",
    [
        ('pattern = "v{index:>1000000000}.png"', "", "bad file pattern"),
        ('pattern = "v{index.__class__}.png"', "", "bad file pattern"),
        ('pattern = "v{index[0]}.png"', "", "bad file pattern"),
        ('pattern = "v{index!r}.png"', "", "bad file pattern"),
        ('pattern = "v{name}.png"', "", "bad file pattern"),
        ('pattern = "v{index.png"', "", "bad file pattern"),
        ("pattern = 5", "", "pattern is 5 (a file name template string expected)"),
        ('files = "v0.png"', "", "files must be a list of file names"),
        ('files = ["v0.png", 1]', "", "files must be a list of file names"),
        ('files = ["v0.png"]', "", "1 image files listed for a 1x2 grid"),
        ('files = ["v0.png", "v\\u0000.png"]', "", "is not a usable path"),
        (
            'pattern = "v{index}.png"\npositions_mm = [[0, 0], [1]]',
            "",
            "positions_mm must be 2 pairs",
        ),
        (
            'pattern = "v{index}.png"\npositions_mm = [[0, 0], ["a", 1]]',
            "",
            "positions_mm must be 2 pairs of numbers",
        ),
        ('pattern = "v{index}.png"\npositions_mm = [[0, 0], [nan, 1]]', "", "non-finite"),
        ('pattern = "v{index}.png"', '[rectify]\nfocus_m = "far"', "focus_m is 'far'"),
        ('pattern = "v{index}.png"', "[rectify]\nfocus_m = nan", "focus_m is nan"),
        (
            'pattern = "v{index}.png"',
            "[rectify]\nstage_from_camera = [[1, 0, 0], [0, 1], [0, 0, 1]]",
            "3x3 rotation",
        ),
        (
            'pattern = "v{index}.png"',
            '[rectify]\nstage_from_camera = [[1, 0, "x"], [0, 1, 0], [0, 0, 1]]',
            "3x3 rotation",
        ),
        ('pattern = "v{index}.png"', "[calibration]\nfile = 3", "[calibration] file is 3"),
        (
            'pattern = "v{index}.png"',
            '[stage_board]\nviews = [[0, 0.5, "v0.png"]]',
            "[stage_board] views must be",
        ),
        (
            'pattern = "v{index}.png"',
            '[stage_board]\nviews = "v0.png"',
            "[stage_board] views must be",
        ),
    ],
)
def test_bad_image_entries_name_the_manifest(tmp_path, images, extra, problem):
    path = _manifest(tmp_path, images=images, extra=extra)
    with pytest.raises(InputError) as info:
        load_rig(path)
    assert info.value.path == str(path) and problem in info.value.problem, info.value.problem


def test_non_tables_and_deep_toml_are_refused(tmp_path):
    path = _manifest(tmp_path)
    path.write_text('images = "pattern"\n[grid]\nrows = 1\ncols = 2\nstep_mm = [10, 10]\n')
    with pytest.raises(
        InputError, match=r"images = 'pattern' is not a table \(\[images\] expected\)"
    ):
        load_rig(path)
    path.write_text(
        "calibration = 3\n[grid]\nrows = 1\ncols = 2\nstep_mm = [10, 10]\n[images]\npattern = "
        '"v{index}.png"\n'
    )
    with pytest.raises(InputError, match=r"calibration = 3 is not a table"):
        load_rig(path)
    path.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(InputError, match="nested deeper than 64 levels"):
        load_rig(path)
    path.write_bytes(b"[grid]\nrows = 1 # \xff\n")
    with pytest.raises(InputError, match="malformed TOML"):
        load_rig(path)


def test_huge_manifests_and_patterns_are_refused(tmp_path, monkeypatch):
    path = _manifest(
        tmp_path,
        "rows = 64\ncols = 64\nstep_mm = [10, 10]",
        images=f'pattern = "{"v" * 100_000}{{index}}.png"',
    )
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"pattern of 100011 characters is too long"):
        load_rig(path)  # 4096 names of 100 kB each: 400 MB, were they built
    assert time.perf_counter() - start < 1.0
    monkeypatch.setattr(riglib, "MAX_MANIFEST_BYTES", 50)
    with pytest.raises(InputError, match="rig manifest of .* is larger than"):
        load_rig(path)


def test_missing_images_are_named(tmp_path):
    path = _manifest(tmp_path, images='files = ["v0.png", "gone.png"]')
    with pytest.raises(InputError, match="image missing") as info:
        load_rig(path)
    assert info.value.path == str(tmp_path / "gone.png")


def test_the_grid_is_bounded_before_file_names_are_built(tmp_path, monkeypatch):
    built = []
    monkeypatch.setattr(riglib, "grid_position", lambda *args: built.append(args) or (0, 0))
    path = _manifest(tmp_path, "rows = 5000\ncols = 5000\nstep_mm = [10, 10]", write=False)
    with pytest.raises(InputError, match="more than the limit"):
        load_rig(path)
    assert not built


TOML_VALUE = st.one_of(
    st.integers(-5, 5),
    st.floats(),
    st.booleans(),
    st.text(max_size=4),
    st.lists(st.floats(-50, 50) | st.integers(-3, 30), max_size=3),
)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(value) if isinstance(value, str) else str(value)


@PROPERTY
@given(
    TOML_VALUE,
    TOML_VALUE,
    TOML_VALUE,
    st.sampled_from(
        ['"v{index}.png"', '"v{row}{col}.png"', '"v{index:03d}.png"', '"{index:>9999}"', "4"]
    ),
)
def test_arbitrary_manifest_values_load_or_raise_input_error(
    tmp_path_factory, rows, cols, step, pattern
):
    folder = tmp_path_factory.mktemp("rig")
    write_image(folder / "v0.png", np.zeros((2, 2, 3), np.uint8))
    path = folder / "rig.toml"
    path.write_text(
        f"[grid]\nrows = {_toml(rows)}\ncols = {_toml(cols)}\nstep_mm = "
        f"{_toml(step)}\n\n[images]\npattern = {pattern}\n"
    )
    try:
        rig = load_rig(path)
    except InputError as exc:
        assert len(exc.problem.splitlines()) == 1
    else:
        assert isinstance(rig, Rig) and rig.rows * rig.cols == len(rig.files)


# ----- calibration JSON and board specs ---------------------------------------------------------
def _calibration_doc(**change) -> dict:
    doc = {
        "K": [[20.0, 0, 7.5], [0, 20.0, 5.5], [0, 0, 1]],
        "dist": [0.0] * 5,
        "image_size": [16, 12],
        "rms": 0.1,
        "std_intrinsics": [0.0] * 9,
        "images": 5,
        "board": "chessboard:9x6:25",
    }
    doc.update(change)
    return doc


def test_calibration_round_trips(tmp_path):
    calib = Calibration(**{**_calibration_doc(), "image_size": (16, 12)})
    assert Calibration.load(calib.save(str(tmp_path / "c.json"))) == calib


@pytest.mark.parametrize(
    "text, problem",
    [
        (
            json.dumps(_calibration_doc(K=[[1, 0, 0], [0, 1, 0]])),
            "K is not a 3x3 matrix of finite numbers",
        ),
        (
            json.dumps(_calibration_doc(K=[[float("nan"), 0, 0], [0, 1, 0], [0, 0, 1]])),
            "K is not a 3x3 matrix of finite numbers",
        ),
        (
            json.dumps(_calibration_doc(K=[["20", 0, 0], [0, 1, 0], [0, 0, 1]])),
            "K is not a 3x3 matrix of finite numbers",
        ),
        (
            json.dumps(_calibration_doc(K=[[-20, 0, 0], [0, 20, 0], [0, 0, 1]])),
            "focal lengths -20, 20 px (positive expected)",
        ),
        (json.dumps(_calibration_doc(K="eye")), "K is not a 3x3 matrix"),
        (
            json.dumps(_calibration_doc(dist=[0.0, float("inf"), 0, 0, 0])),
            "dist is not 4, 5, 8, 12, 14 finite numbers",
        ),
        (json.dumps(_calibration_doc(dist=[0.0, 0.0, 0.0])), "dist is not"),
        (
            json.dumps(_calibration_doc(image_size=[0, 12])),
            "image_size is not two positive integers",
        ),
        (
            json.dumps(_calibration_doc(image_size=[16.5, 12])),
            "image_size is not two positive integers",
        ),
        (
            json.dumps(_calibration_doc(image_size=["16", 12])),
            "image_size is not two positive integers",
        ),
        (
            json.dumps(_calibration_doc(image_size=[16, 12, 3])),
            "image_size is not two positive integers",
        ),
        (json.dumps(_calibration_doc(rms="low")), "rms is 'low'"),
        (json.dumps(_calibration_doc(images=-1)), "images is -1"),
        (json.dumps(_calibration_doc(board=None)), "board is not a board spec string"),
        (json.dumps(_calibration_doc(extra=1)), "unknown extra"),
        (json.dumps({k: v for k, v in _calibration_doc().items() if k != "K"}), "missing K"),
        ("[" * 100_000 + "]" * 100_000, "nested deeper than 64 levels"),
        ("[1, 2]", "JSON of type list, expected dict"),
        ("{not json", "is not valid JSON"),
        ("\udcff", "not UTF-8"),
    ],
)
def test_bad_calibration_files_name_the_file(tmp_path, text, problem):
    path = tmp_path / "c.json"
    path.write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(InputError) as info:
        Calibration.load(str(path))
    assert info.value.path == str(path) and problem in info.value.problem, info.value.problem


def test_calibration_files_beyond_the_size_bound_and_missing_ones(tmp_path, monkeypatch, capsys):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(_calibration_doc()))
    monkeypatch.setattr(calibrate, "MAX_CALIBRATION_BYTES", 50)
    with pytest.raises(InputError, match="is larger than the .* such a file may hold"):
        Calibration.load(str(path))
    with pytest.raises(InputError, match="calibration file not found"):
        Calibration.load(str(tmp_path / "none.json"))
    rig = _manifest(tmp_path)
    one_line_error(
        ["capture", "gantry", str(rig), "--calibration", str(path), "-o", str(tmp_path / "o.h5")],
        capsys,
        str(path),
        "such a file may hold",
    )


@pytest.mark.parametrize(
    "spec, problem",
    [
        (
            "charuco:7x5:40:50:DICT_5X5_100",
            "marker of 50 mm is not smaller than its square of 40 mm",
        ),
        ("charuco:7x5:40:30:CharucoBoard", "unknown ArUco dictionary 'CharucoBoard'"),
        ("charuco:7x5:40:30:DICT_NOPE", "unknown ArUco dictionary"),
        ("charuco:100x100:40:30:DICT_4X4_50", "needs 5000 markers, DICT_4X4_50 has 50"),
        ("charuco:7x5:nan:30:DICT_5X5_100", "board size 'nan' mm is not a finite positive length"),
        ("chessboard:9x6:-25", "board size '-25' mm"),
        ("chessboard:0x6:25", "board of 0x6 (columns x rows): each side must be 2 to 200"),
        ("chessboard:100000x6:25", "each side must be"),
        ("chessboard:-9x6:25", "board spec must be"),
        ("chessboard:9x6", "board spec must be"),
        ("chessboard:9x6:25:1", "board spec must be"),
        ("", "board spec must be"),
    ],
)
def test_bad_board_specs(spec, problem):
    with pytest.raises(InputError) as info:
        parse_board(spec)
    assert problem in info.value.problem, info.value.problem


def test_good_board_specs():
    assert parse_board("chessboard:9x6:25") == ("chessboard", ((9, 6), 0.025))
    kind, board = parse_board("charuco:7x5:40:30:DICT_5X5_100")
    assert kind == "charuco" and tuple(board.getChessboardSize()) == (7, 5)
