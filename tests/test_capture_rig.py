"""Gantry capture inputs (work in progress for the capture issue): the rig manifest and board
calibration input checks."""

from __future__ import annotations

import numpy as np
import pytest

from lfsynth.capture.calibrate import calibrate, detect, parse_board
from lfsynth.capture.rig import grid_position, load_rig
from lfsynth.core.errors import InputError
from lfsynth.core.images import write_image


def _capture(tmp_path, rows=2, cols=3, extra="", images=True):
    for i in range(rows * cols):
        if images:
            write_image(tmp_path / f"img_{i:02d}.png", np.full((8, 10, 3), i, np.uint8))
    rig = tmp_path / "rig.toml"
    rig.write_text(
        f"[grid]\nrows = {rows}\ncols = {cols}\nstep_mm = [10, 12]\norder = "
        f'"serpentine"\n\n[images]\npattern = "img_{{index:02d}}.png"\n{extra}'
    )
    return rig


def test_traversal_orders():
    assert [grid_position(i, 2, 3, "row-major") for i in range(6)] == [
        (0, 0),
        (0, 1),
        (0, 2),
        (1, 0),
        (1, 1),
        (1, 2),
    ]
    assert [grid_position(i, 2, 3, "serpentine") for i in range(6)] == [
        (0, 0),
        (0, 1),
        (0, 2),
        (1, 2),
        (1, 1),
        (1, 0),
    ]
    assert [grid_position(i, 2, 3, "column-major") for i in range(6)] == [
        (0, 0),
        (1, 0),
        (0, 1),
        (1, 1),
        (0, 2),
        (1, 2),
    ]


def test_manifest_maps_images_to_grid_positions(tmp_path):
    rig = load_rig(
        _capture(tmp_path, extra="positions_mm = [[0,0],[10,0],[20,0],[20,12],[10,12],[0,12]]\n")
    )
    assert rig.step_m == (0.01, 0.012) and rig.files[(1, 2)].endswith("img_03.png")
    assert rig.positions_m[(1, 0)] == (0.0, 0.012)


@pytest.mark.parametrize(
    "case, problem",
    [
        ("malformed", "malformed TOML"),
        ("missing image", "image missing"),
        ("duplicate positions", "duplicate stage positions"),
        ("bad order", "unknown order"),
        ("wrong count", "positions_mm must be 6 pairs"),
    ],
)
def test_bad_manifests(tmp_path, case, problem):
    if case == "malformed":
        path = tmp_path / "rig.toml"
        path.write_text("[grid\nrows = 2")
    elif case == "missing image":
        path = _capture(tmp_path)
        (tmp_path / "img_04.png").unlink()
    elif case == "duplicate positions":
        path = _capture(
            tmp_path, extra="positions_mm = [[0,0],[10,0],[20,0],[20,12],[10,12],[10,12]]\n"
        )
    elif case == "bad order":
        path = _capture(tmp_path)
        path.write_text(path.read_text().replace("serpentine", "spiral"))
    else:
        path = _capture(tmp_path, extra="positions_mm = [[0,0]]\n")
    with pytest.raises(InputError, match=problem):
        load_rig(path)


def test_board_detection_and_calibration_errors(tmp_path):
    import cv2

    kind, board = parse_board("charuco:7x5:40:30:DICT_5X5_100")
    image = board.generateImage((700, 500), marginSize=20)
    found = detect(image, kind, board)
    assert found is not None and len(found[0]) == 24  # (7-1) x (5-1) inner corners
    assert detect(np.full((100, 100), 128, np.uint8), kind, board) is None
    with pytest.raises(InputError, match="board spec"):
        parse_board("charuco:7x5")
    folder = tmp_path / "calib"
    folder.mkdir()
    with pytest.raises(InputError, match="no calibration images"):
        calibrate(str(folder), "charuco:7x5:40:30:DICT_5X5_100")
    for i in range(3):
        cv2.imwrite(str(folder / f"blank_{i}.png"), np.full((60, 80), 200, np.uint8))
    with pytest.raises(InputError, match="board found in 0 of 3 images"):
        calibrate(str(folder), "charuco:7x5:40:30:DICT_5X5_100")


def test_stage_board_entries(tmp_path):
    write_image(tmp_path / "b.png", np.zeros((8, 10, 3), np.uint8))
    rig = load_rig(
        _capture(tmp_path, extra='\n[stage_board]\nviews = [[0, 0, "b.png"], [1, 2, "b.png"]]\n')
    )
    assert set(rig.stage_board) == {(0, 0), (1, 2)}
    with pytest.raises(InputError, match="outside the 2x3 grid"):
        load_rig(_capture(tmp_path, extra='\n[stage_board]\nviews = [[5, 0, "b.png"]]\n'))
    with pytest.raises(InputError, match="stage board image missing"):
        load_rig(_capture(tmp_path, extra='\n[stage_board]\nviews = [[0, 0, "gone.png"]]\n'))
