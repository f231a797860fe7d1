"""Gantry capture end to end: a synthetic capture with known truth (tilt, distortion) is ingested
and compared with the ideal light field; bad input gives one line and no output."""

from __future__ import annotations

import os

import numpy as np
import pytest

import lfsynth
from lfsynth.capture.calibrate import Calibration
from lfsynth.capture.gantry import ingest
from lfsynth.cli.main import main
from lfsynth.core.images import write_image
from lfsynth.core.validate import validate
from lfsynth.simulation.gantry import simulate_gantry
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene
from lfsynth.synthesis.scene.transforms import rotation_xyz


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """A 3x3 capture at 960x1280 (board corners need the pixels for an accurate calibration),
    tilted, distorted, with 0.05 mm stage jitter recorded as measured positions."""
    folder = tmp_path_factory.mktemp("capture")
    scene = build_scene("lambertian_small")
    truth = simulate_gantry(
        scene,
        str(folder),
        grid=(3, 3),
        resolution=(960, 1280),
        spp=16,
        boards=20,
        dist=(-0.06, 0.015, 0.0, 0.0, 0.0),
        jitter_mm=0.05,
    )
    out = str(folder / "capture.h5")
    path, provenance = ingest(str(folder / "rig.toml"), out)
    return scene, truth, path, provenance


def test_synthetic_capture_recovers_the_ideal_light_field(capture, tmp_path):
    scene, truth, path, provenance = capture
    assert validate(path) == []
    with lfsynth.open(path) as lf:
        camera = lf.camera
        # the recovered rig: focal length, baseline, orientation
        assert camera.focal_length_px == pytest.approx(truth["K"][0][0], rel=5e-3)
        assert camera.baseline_m[0] == pytest.approx(
            truth["ideal_camera"]["baseline_m"][0], rel=5e-3
        )  # mean of jittered steps
        tilt_error = np.degrees(
            np.arccos(
                np.clip(
                    (
                        np.trace(
                            np.asarray(provenance["stage_from_camera"])
                            @ rotation_xyz(truth["tilt_deg"]).T
                        )
                        - 1
                    )
                    / 2,
                    -1,
                    1,
                )
            )
        )
        assert tilt_error < 0.3
        # residual vertical disparity between horizontal neighbours
        assert abs(provenance["qa"]["vertical_disparity_horizontal_pairs"]["median_px"]) < 0.05
        # the same scene rendered with the ideal rig (recovered intrinsics, true pose)
        ideal_camera = camera.replace(
            world_from_center=np.asarray(truth["ideal_camera"]["world_from_center"])
        )
        ideal_path = str(tmp_path / "ideal.h5")
        render_lightfield(scene, ideal_path, RenderSettings(spp=16, linear="none"), ideal_camera)
        with lfsynth.open(ideal_path) as ideal:
            Y, X = camera.resolution
            m = int(0.1 * X)
            for v, h in camera.views():
                a = lf.view(v, h)[m : Y - m, m : X - m].astype(float)
                b = ideal.view(v, h)[m : Y - m, m : X - m].astype(float)
                assert 10 * np.log10(255.0**2 / np.mean((a - b) ** 2)) >= 30.0, (v, h)
            # GT disparity of the scene through the recovered rig equals the true rig's conversion
            depth = ideal.gt("depth")
            true_camera = ideal_camera.replace(
                focal_length_mm=truth["K"][0][0] * ideal_camera.sensor_size_mm / max(X, Y)
            )
            recovered, exact = (
                camera.disparity_from_depth(depth),
                true_camera.disparity_from_depth(depth),
            )
            assert np.nanmax(np.abs(recovered - exact)) < 0.01 * np.nanmax(np.abs(exact)) + 1e-3


def test_calibration_file_is_reused(capture, tmp_path, capsys):
    _, truth, path, provenance = capture
    folder = os.path.dirname(path)
    calib = str(tmp_path / "calib.json")
    assert (
        main(
            [
                "capture",
                "calibrate",
                os.path.join(folder, "calibration"),
                "--board",
                truth["board"],
                "-o",
                calib,
            ]
        )
        == 0
    )
    loaded = Calibration.load(calib)
    assert loaded.K[0][0] == pytest.approx(truth["K"][0][0], rel=5e-3) and loaded.images >= 10


def _tiny_capture(tmp_path, sizes=None, extra=""):
    sizes = sizes or [(12, 16)] * 4
    for i, (y, x) in enumerate(sizes):
        write_image(
            tmp_path / f"v{i}.png",
            np.random.default_rng(i).integers(0, 255, (y, x, 3), dtype=np.uint8),
        )
    calib = Calibration(
        [[20.0, 0, 7.5], [0, 20.0, 5.5], [0, 0, 1]],
        [0.0] * 5,
        (16, 12),
        0.1,
        [0.0] * 9,
        5,
        "chessboard:9x6:25",
    )
    calib.save(str(tmp_path / "calib.json"))
    rig = tmp_path / "rig.toml"
    rig.write_text(
        '[grid]\nrows = 2\ncols = 2\nstep_mm = [10, 10]\n\n[images]\npattern = "v{index}.png"\n'
        + extra
    )
    return rig


def test_bad_capture_input(tmp_path, capsys):
    out = tmp_path / "out.h5"
    cases = []
    (tmp_path / "missing").mkdir()
    rig = _tiny_capture(tmp_path / "missing")
    (tmp_path / "missing" / "v3.png").unlink()
    cases.append(
        (
            [
                "capture",
                "gantry",
                str(rig),
                "--calibration",
                str(tmp_path / "missing" / "calib.json"),
            ],
            "v3.png",
            "image missing",
        )
    )
    (tmp_path / "dup").mkdir()
    rig = _tiny_capture(tmp_path / "dup", extra="positions_mm = [[0,0],[10,0],[0,10],[0,10]]\n")
    cases.append((["capture", "gantry", str(rig)], "rig.toml", "duplicate stage positions"))
    (tmp_path / "mixed").mkdir()
    rig = _tiny_capture(tmp_path / "mixed", sizes=[(12, 16), (12, 16), (12, 16), (14, 16)])
    cases.append(
        (
            [
                "capture",
                "gantry",
                str(rig),
                "--calibration",
                str(tmp_path / "mixed" / "calib.json"),
            ],
            "v3.png",
            "mixed image sizes",
        )
    )
    (tmp_path / "calfail").mkdir()
    (tmp_path / "calfail" / "boards").mkdir()
    for i in range(3):
        write_image(
            tmp_path / "calfail" / "boards" / f"b{i}.png", np.full((12, 16, 3), 200, np.uint8)
        )
    rig = _tiny_capture(
        tmp_path / "calfail",
        extra='\n[calibration]\nfolder = "boards"\nboard = "chessboard:9x6:25"\n',
    )
    cases.append((["capture", "gantry", str(rig)], "boards", "board found in 0 of 3"))
    (tmp_path / "noboard").mkdir()
    write_image(tmp_path / "noboard" / "sb.png", np.full((12, 16, 3), 128, np.uint8))
    rig = _tiny_capture(
        tmp_path / "noboard",
        extra='\n[calibration]\nfile = "calib.json"\nboard = "chessboard:9x6:25"\n\n'
        '[stage_board]\nviews = [[0, 0, "sb.png"], [0, 1, "sb.png"], [1, 0, "sb.png"]]\n',
    )
    cases.append((["capture", "gantry", str(rig)], "sb.png", "board not found"))
    (tmp_path / "malformed").mkdir()
    bad = tmp_path / "malformed" / "rig.toml"
    bad.write_text("[grid\nrows=2")
    cases.append((["capture", "gantry", str(bad)], "rig.toml", "malformed TOML"))
    cases.append(
        (
            ["capture", "calibrate", str(tmp_path / "nowhere"), "--board", "chessboard:9x6:25"],
            "nowhere",
            "not found",
        )
    )
    for argv, named, problem in cases:
        code = main([*argv, "-o", str(out)])
        lines = [
            line for line in capsys.readouterr().err.splitlines() if line.startswith("lfsynth:")
        ]
        assert code == 2, (argv, lines)
        assert len(lines) == 1 and named in lines[0] and problem in lines[0], lines
        assert not out.exists() and not os.path.exists(str(out) + ".partial")
