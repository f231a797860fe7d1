"""Gantry captures from a real camera's files: DNG raws and 16-bit linear TIFFs, OpenCV's
rational and thin-prism distortion models, and the stage orientation from parallax alone.

The raws are decoded by LibRaw (rawpy), a decoder lfsynth did not write; each capture is
compared with the same scene rendered by the ideal rig, in linear light.
"""

from __future__ import annotations

import numpy as np
import pytest

import lfsynth
from lfsynth.capture.calibrate import Calibration, calibrate
from lfsynth.capture.gantry import ingest
from lfsynth.capture.photos import read_photo
from lfsynth.cli.main import main
from lfsynth.core.color import srgb_from_linear
from lfsynth.core.errors import InputError
from lfsynth.simulation.gantry import DNG_BLACK, DNG_WHITE, simulate_gantry, write_dng
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene
from lfsynth.synthesis.scene.transforms import rotation_xyz


def test_dng_decodes_through_libraw_to_the_linear_image():
    """A DNG of a known linear image (RGGB mosaic, 12-bit levels, sRGB primaries, neutral white
    balance): LibRaw's demosaiced 16-bit output equals it to within the 12-bit quantisation
    where the image is smooth."""
    import tempfile

    Y, X = 64, 96
    ys, xs = np.mgrid[0:Y, 0:X] / np.array([Y, X])[:, None, None]
    linear = np.stack([0.1 + 0.8 * xs, np.full_like(xs, 0.5), 0.9 - 0.8 * ys], axis=-1)
    with tempfile.TemporaryDirectory() as folder:
        path = write_dng(f"{folder}/t.dng", linear)
        photo = read_photo(path)
    assert (
        photo.encoding == "linear"
        and photo.image.dtype == np.uint16
        and photo.image.shape == (Y, X, 3)
    )
    inner = (slice(4, -4), slice(4, -4))
    assert np.abs(photo.linear()[inner] - linear[inner]).max() < 2.0 / (DNG_WHITE - DNG_BLACK)


def test_bad_raws_are_one_line(tmp_path, capsys):
    (tmp_path / "garbage.nef").write_bytes(b"not a raw at all" * 100)
    with pytest.raises(InputError, match="garbage.nef: not a readable camera raw"):
        read_photo(str(tmp_path / "garbage.nef"))
    write_dng(str(tmp_path / "t.dng"), np.full((32, 32, 3), 0.5))
    with pytest.raises(InputError, match="encoding cannot be srgb"):
        read_photo(str(tmp_path / "t.dng"), "srgb")


def _psnr_linear(lf, ideal, camera) -> float:
    """Worst view's PSNR (peak 1) of the rectified linear views against the ideal rig's, inner
    80%."""
    Y, X = camera.resolution
    m = int(0.1 * X)
    worst = np.inf
    for v, h in camera.views():
        a = lf.view_linear(v, h)[m : Y - m, m : X - m].astype(np.float64)
        b = ideal.view_linear(v, h)[m : Y - m, m : X - m].astype(np.float64)
        worst = min(worst, 10 * np.log10(1.0 / np.mean((a - b) ** 2)))
    return worst


def _ideal_rig(camera, truth: dict, provenance: dict):
    """The rig the ingest should produce: the ideal one turned by the residual error of the
    estimated stage orientation (checked on its own), so that the views differ only by what
    ingest itself does (raw decoding, undistortion, resampling)."""
    ideal_from_estimate = np.eye(4)
    ideal_from_estimate[:3, :3] = (
        rotation_xyz(truth["tilt_deg"]) @ np.asarray(provenance["stage_from_camera"]).T
    )
    return camera.replace(
        world_from_center=np.asarray(truth["ideal_camera"]["world_from_center"])
        @ ideal_from_estimate
    )


def _orientation_error_deg(truth: dict, provenance: dict) -> float:
    rotation, true = np.asarray(provenance["stage_from_camera"]), rotation_xyz(truth["tilt_deg"])
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation @ true.T) - 1) / 2, -1, 1))))


@pytest.fixture(scope="module")
def scene():
    return build_scene("lambertian_small")


def test_raw_capture_ingests_linear_views_with_orientation_from_parallax(scene, tmp_path):
    """A 3x3 capture of DNG raws (views and calibration boards), no stage-board images: the
    ingest calibrates from the raws, takes the stage orientation from the views' parallax
    (the roll is well determined by it), and writes /views_linear (float32, linear) with
    /views its sRGB encoding; the linear views match the ideal rig's render."""
    truth = simulate_gantry(
        scene,
        str(tmp_path),
        grid=(3, 3),
        resolution=(480, 640),
        spp=16,
        boards=14,
        dist=(-0.05, 0.01, 0.0, 0.0, 0.0),
        tilt_deg=(0.3, -0.4, 1.5),
        photo_format="dng",
        stage_board=False,
    )
    assert (tmp_path / "view_000.dng").exists() and not (tmp_path / "stage_board").exists()
    path, provenance = ingest(str(tmp_path / "rig.toml"), str(tmp_path / "capture.h5"))
    assert (
        provenance["orientation_from"] == "parallax"
        and provenance["encoding"] == "linear"
        and provenance["bit_depth"] == 16
    )
    # rows: the stage axes in camera coordinates; the stage x axis's angle in the image is the roll
    rotation, true = np.asarray(provenance["stage_from_camera"]), rotation_xyz(truth["tilt_deg"])
    roll_error = np.degrees(
        abs(np.arctan2(rotation[0, 1], rotation[0, 0]) - np.arctan2(true[0, 1], true[0, 0]))
    )
    total_error = _orientation_error_deg(truth, provenance)
    assert roll_error < 0.1 and total_error < 0.5, (roll_error, total_error)
    assert abs(provenance["qa"]["vertical_disparity_horizontal_pairs"]["median_px"]) < 0.1
    with lfsynth.open(path) as lf:
        camera = lf.camera
        assert lf.file["views_linear"].dtype == np.float32
        v, h = camera.center_view
        assert np.array_equal(lf.view(v, h), srgb_from_linear(lf.view_linear(v, h)))
        ideal_path = str(tmp_path / "ideal.h5")
        render_lightfield(
            scene,
            ideal_path,
            RenderSettings(spp=16, linear="float32"),
            _ideal_rig(camera, truth, provenance),
        )
        with lfsynth.open(ideal_path) as ideal:
            assert _psnr_linear(lf, ideal, camera) >= 30.0


def _ray_map_error_px(calibration: Calibration, K_true: np.ndarray, dist_true) -> np.ndarray:
    """px: how far the calibration's pixel-to-ray map lies from the true lens's over the inner
    80% of the image, after the best homography between the two (a calibration's rays are
    defined up to a rotation and a focal scale, which the board poses absorb)."""
    import cv2

    W, H = calibration.image_size
    ys, xs = np.mgrid[0.1 * H : 0.9 * H : 16, 0.1 * W : 0.9 * W : 16]
    pixels = np.stack([xs.ravel(), ys.ravel()], -1).reshape(-1, 1, 2)
    true = cv2.undistortPoints(pixels, K_true, np.asarray(dist_true, float)).reshape(-1, 2)
    estimated = cv2.undistortPoints(
        pixels, np.asarray(calibration.K), np.asarray(calibration.dist)
    ).reshape(-1, 2)
    homography, _ = cv2.findHomography(estimated, true, 0)
    mapped = cv2.perspectiveTransform(estimated.reshape(-1, 1, 2), homography).reshape(-1, 2)
    return np.linalg.norm(mapped - true, axis=1) * K_true[0, 0]


def test_rational_and_thin_prism_models_fit_a_lens_radial_cannot(scene, tmp_path):
    """A lens with rational (k4, k5) and thin-prism (s1..s4) terms, photographed as 16-bit
    linear TIFFs (30 board images): calibrated with the radial model its pixel-to-ray map is
    off by 0.18 px (median; measured), with the rational and thin-prism models by about 0.01
    px. The manifest's [calibration] distortion selects the model for the ingest, whose
    rectified views then have no residual epipolar offset."""
    dist = (-0.35, 0.12, 0.0, 0.0, 0.0, -0.3, 0.08, 0.0, 0.008, -0.004, 0.006, -0.003)
    truth = simulate_gantry(
        scene,
        str(tmp_path),
        grid=(3, 3),
        resolution=(480, 640),
        spp=16,
        boards=30,
        dist=dist,
        photo_format="tiff16",
        distortion_model="thin-prism",
        stage_board=False,
    )
    K = np.asarray(truth["K"])
    error = {
        model: np.median(
            _ray_map_error_px(
                calibrate(str(tmp_path / "calibration"), truth["board"], distortion=model), K, dist
            )
        )
        for model in ("radial", "rational", "thin-prism")
    }
    assert (
        error["radial"] > 0.1
        and error["rational"] < 0.05
        and error["thin-prism"] < 0.05
        and error["radial"] > 5 * max(error["rational"], error["thin-prism"])
    ), error
    path, provenance = ingest(str(tmp_path / "rig.toml"), str(tmp_path / "capture.h5"))
    assert len(provenance["calibration"]["dist"]) == 12 and provenance["encoding"] == "linear"
    for pairs in ("vertical_disparity_horizontal_pairs", "horizontal_disparity_vertical_pairs"):
        assert abs(provenance["qa"][pairs]["median_px"]) < 0.1, provenance["qa"]
    # the CLI fits the model asked for
    out = tmp_path / "calib.json"
    assert (
        main(
            [
                "capture",
                "calibrate",
                str(tmp_path / "calibration"),
                "--board",
                truth["board"],
                "--distortion",
                "rational",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    loaded = Calibration.load(str(out))
    assert len(loaded.dist) == 8 and len(loaded.std_intrinsics) == 12
