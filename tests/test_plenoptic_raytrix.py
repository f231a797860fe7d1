"""Plenoptic 2.0 (focused, Raytrix-style) raws: the calibration XML, the lens grid and
all-in-focus rendering with virtual depth, against simulated raws with known truth."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lfsynth.analysis import ESTIMATORS, load
from lfsynth.capture.raytrix import ingest_raytrix, ncc_shift, read_calibration, write_calibration
from lfsynth.cli.main import main
from lfsynth.core.color import srgb_from_linear
from lfsynth.core.errors import InputError
from lfsynth.core.images import write_image
from lfsynth.core.lightfield import LightField
from lfsynth.core.validate import validate
from lfsynth.simulation.raytrix import calibration_for, simulate_raytrix
from lfsynth.synthesis.scene.scripts import build_scene


@pytest.fixture(scope="module")
def raytrix(tmp_path_factory):
    root = tmp_path_factory.mktemp("raytrix")
    truth = simulate_raytrix(
        build_scene("lambertian_large"),
        str(root),
        size=(480, 640),
        diameter_px=16.0,
        spp=32,
        seed=2,
    )
    return root, truth


def test_calibration_xml_round_trips_and_types_interleave(tmp_path):
    calib = calibration_for(20.0, 0.25, np.random.default_rng(0))
    back = read_calibration(write_calibration(tmp_path / "calib.xml", calib))
    assert back == calib
    centres, lattice, types = back.lenses(400, 500)
    assert set(types.tolist()) == {0, 1, 2}
    # every lens's six neighbours (one diameter away) are of the other two types
    dist, idx = cKDTree(centres).query(centres, k=7)
    near = dist[:, 1:] < 1.05 * calib.diameter_px
    assert np.all(types[idx[:, 1:]][near] != np.repeat(types[:, None], 6, axis=1)[near])
    assert np.allclose(dist[:, 1:][near], calib.diameter_px)


@pytest.mark.parametrize(
    "drop, message",
    [
        ("diameter", "lacks <diameter>"),
        ("lens_base_y", "lacks <lens_base_y/x>"),
        ("lens_type", "lacks <lens_type>"),
    ],
)
def test_calibration_xml_missing_fields_are_one_line_errors(
    raytrix, tmp_path, capsys, drop, message
):
    root, _ = raytrix
    tree = ET.parse(root / "calib.xml")
    for node in tree.getroot().findall(drop):
        tree.getroot().remove(node)
    bad = tmp_path / "bad.xml"
    tree.write(bad)
    out = tmp_path / "out.h5"
    assert (
        main(["capture", "raytrix", str(root / "raw.png"), "--calib", str(bad), "-o", str(out)])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "bad.xml" in err[0], err
    assert not out.exists()


def test_calibration_with_a_non_hexagonal_basis_is_rejected(tmp_path):
    calib = replace(
        calibration_for(20.0, 0.0, np.random.default_rng(0)), base_y=(-0.5, math.sqrt(3) / 2)
    )  # 120° apart
    with pytest.raises(InputError, match="hexagonal pair"):
        read_calibration(write_calibration(tmp_path / "calib.xml", calib))


def test_ncc_shift_recovers_a_subpixel_shift():
    import cv2

    rng = np.random.default_rng(1)
    image = cv2.GaussianBlur(rng.random((80, 100)).astype(np.float32), (0, 0), 2.0)
    moved = cv2.warpAffine(
        image,
        np.float32([[1, 0, 0.6], [0, 1, -0.4]]),
        (100, 80),
        flags=cv2.INTER_CUBIC,
        borderMode=cv2.BORDER_REFLECT,
    )
    dx, dy = ncc_shift(image, moved)
    assert abs(dx - 0.6) < 0.1 and abs(dy + 0.4) < 0.1


def test_all_in_focus_rendering_matches_the_pinhole_view_and_virtual_depth(raytrix, tmp_path):
    """A Galilean raw (upright micro-images, as Raytrix cameras make them) with its white image:
    the lens grid found to 0.1 px, the centre view within 30 dB of the pinhole view, the per-lens
    virtual depth, and views whose parallax has the source's sign and half its size (one micro-image
    pixel per view spans half the source's view step)."""
    root, truth = raytrix
    out, provenance = ingest_raytrix(
        str(root / "raw.png"),
        str(root / "calib.xml"),
        str(tmp_path / "aif.h5"),
        views=5,
        white_path=str(root / "white.png"),
    )
    assert validate(out) == []
    assert provenance["micro_images"]["micro_images"].startswith("upright")
    with LightField(out) as lf, LightField(str(root / "source.h5")) as source:
        centre = lf.view_linear(2, 2).astype(np.float32)
        reference = source.view_linear(*source.camera.center_view).astype(np.float32)
        assert centre.shape == reference.shape
        inner = (slice(6, -6), slice(6, -6))
        a, b = (
            srgb_from_linear(np.clip(x, 0, 1))[inner].astype(np.float64)
            for x in (reference, centre)
        )
        assert 10 * math.log10(255.0**2 / np.mean((a - b) ** 2)) >= 30.0
        views, camera = load(lf)
        estimate = ESTIMATORS["st"](views, camera).disparity[10:-10, 10:-10].ravel()
        gt = source.gt("disparity")[10:-10, 10:-10].ravel()
        lenses = lf.file["capture/lenses"][()]
        depth_map = lf.file["capture/virtual_depth"][()]
        assert depth_map.shape == centre.shape[:2]
    ok = np.isfinite(estimate) & np.isfinite(gt)
    slope = np.polyfit(gt[ok], estimate[ok], 1)[0]
    assert np.corrcoef(gt[ok], estimate[ok])[0, 1] > 0.6 and 0.4 < slope < 0.6, slope
    distance, index = cKDTree(np.array(truth["lens_centres"])).query(lenses[:, :2])
    assert np.median(distance) < 0.1  # the fitted grid on the true lens centres
    true_depth = np.array(truth["lens_virtual_depth"])[index]
    estimated = truth["diameter_px"] / lenses[:, 3]
    ok = np.isfinite(true_depth)
    relative = np.abs(estimated[ok] - true_depth[ok]) / true_depth[ok]
    assert np.median(relative) < 0.1 and np.corrcoef(estimated[ok], true_depth[ok])[0, 1] > 0.7, (
        np.median(relative),
        np.corrcoef(estimated[ok], true_depth[ok])[0, 1],
    )


def test_raytrix_cli_simulates_and_rejects_a_mismatched_raw(tmp_path, capsys):
    assert (
        main(
            [
                "capture",
                "simulate",
                "raytrix",
                "lambertian_large",
                "-o",
                str(tmp_path / "sim"),
                "--size",
                "240x320",
                "--spp",
                "2",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "capture",
                "raytrix",
                str(tmp_path / "sim" / "raw.png"),
                "--calib",
                str(tmp_path / "sim" / "calib.xml"),
                "-o",
                str(tmp_path / "aif.h5"),
                "--views",
                "1",
            ]
        )
        == 0
    )
    assert "patch sizes" in capsys.readouterr().out
    small = tmp_path / "small.png"
    write_image(small, np.zeros((40, 50, 3), np.uint16))
    assert (
        main(
            [
                "capture",
                "raytrix",
                str(small),
                "--calib",
                str(tmp_path / "sim" / "calib.xml"),
                "-o",
                str(tmp_path / "bad.h5"),
            ]
        )
        == 2
    )
    assert "micro-images of the calibration lie on the 50x40 raw" in capsys.readouterr().err
