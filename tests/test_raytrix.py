"""Focused plenoptic (Raytrix) raws as cameras write them: a real R42 raw with its RayCalibData
XML (the reference lfsynth did not write), and simulated raws whose XML follows the real files'
convention (y up, either basis sense, a small rotation), Galilean and Keplerian micro-images."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from helpers import SHARED

import lfsynth
from lfsynth.capture.raytrix import ingest_raytrix, read_calibration, read_raytrix_image
from lfsynth.capture.ring_fold import fit_lattice
from lfsynth.cli.main import main
from lfsynth.core.color import srgb_from_linear
from lfsynth.core.validate import validate
from lfsynth.synthesis.scene.scripts import build_scene

R42 = SHARED / "raytrix" / "R42"


@pytest.fixture(scope="module")
def r42():
    if not (R42 / "sc2_klein.png").is_file():
        pytest.skip("../shared/data/raytrix/R42 not present")
    return R42 / "sc2_klein.png", R42 / "sc2_klein.xml"


def test_the_real_xml_offset_points_up(r42):
    """The evidence for the convention: folding the real raw's edge energy onto the lens grid, the
    grid built with the XML offset's y up needs a small correction (a crop's), the one with y
    down needs almost half a lens: its centres lie on the micro-image borders."""
    raw, xml = r42
    calib = read_calibration(xml)
    assert calib.offset_xy == pytest.approx(
        (17.759811322506, -14.905208990217)
    )  # image frame: y down
    assert calib.base_y == pytest.approx((0.5, 0.866025388241))  # -60° in the file's y-up frame
    gray = read_raytrix_image(raw).mean(axis=2)
    H, W = gray.shape
    up = fit_lattice(gray, calib.origin(H, W), calib.basis())
    down = fit_lattice(gray, calib.origin(H, W) + [0.0, 2 * 14.905208990217], calib.basis())
    assert (
        np.hypot(*up.shift_px)
        < 0.15 * calib.diameter_px
        < 0.35 * calib.diameter_px
        < np.hypot(*down.shift_px)
    )
    assert up.origin_xy == pytest.approx(
        down.origin_xy
        + down.basis @ np.round(np.linalg.solve(down.basis, up.origin_xy - down.origin_xy)),
        abs=0.05,
    )  # one lattice either way
    assert up.residual_px < 1.0 and up.score > 0.5
    assert np.linalg.norm(up.basis[:, 0]) == pytest.approx(calib.diameter_px, rel=0.01)


def test_the_real_r42_raw_decodes_unedited(r42, tmp_path, capsys):
    raw, xml = r42
    out = tmp_path / "r42.h5"
    assert main(["capture", "raytrix", str(raw), "--calib", str(xml), "-o", str(out)]) == 0, (
        capsys.readouterr().err
    )
    printed = capsys.readouterr().out
    assert (
        "lens grid:" in printed
        and "fit residual" in printed
        and "micro-images: upright" in printed
        and "patch sizes:" in printed
    )
    assert validate(str(out)) == []
    with lfsynth.open(out) as lf:
        provenance = lf.meta("provenance")
        centre = lf.view_linear(1, 1).astype(np.float64)
        depth = lf.file["capture/virtual_depth"][()]
        lenses = lf.file["capture/lenses"][()]
        row = [lf.view_linear(1, h).astype(np.float64).mean(axis=-1) for h in range(3)]
    Y, X = centre.shape[:2]
    assert (
        X >= 320 and Y >= 190
    )  # the Kiel toolbox's finest all-in-focus render of this crop is 322x193
    grid = provenance["lens_grid"]
    assert (
        grid["residual_px"] < 1.0
        and grid["score"] > 0.5
        and grid["shift_from_calibration_px"] < 5.0
    )
    assert (
        provenance["micro_images"]["galilean_cost"]
        < 0.5 * provenance["micro_images"]["keplerian_cost"]
    )
    # patch sizes measured on textured lenses, none piled up at the ends of the search range
    from lfsynth.capture.raytrix import default_patch_range

    sizes = lenses[:, 3]
    lo, hi = default_patch_range(read_calibration(xml))
    assert lenses[:, 4].mean() > 0.8
    assert np.mean((sizes <= lo + 0.5) | (sizes >= hi - 0.5)) < 0.02, (
        lo,
        hi,
        np.percentile(sizes, [1, 99]),
    )
    # the virtual-depth map follows the scene: the blue band lies at another depth than the
    # orange surface
    r, b = centre[..., 0], centre[..., 2]
    blue, orange = b > 1.3 * r, r > 1.8 * b
    assert blue.mean() > 0.1 and orange.mean() > 0.1
    q_blue, q_orange = np.percentile(depth[blue], [25, 75]), np.percentile(depth[orange], [25, 75])
    assert q_blue[0] > q_orange[1] or q_orange[0] > q_blue[1], (q_blue, q_orange)
    # straight EPIs: the centre row's views move by the same amount from one to the next
    import cv2

    inner = (slice(20, -20), slice(20, -20))
    steps = [cv2.phaseCorrelate(row[h][inner], row[h + 1][inner])[0] for h in range(2)]
    assert (
        abs(steps[0][0] - steps[1][0]) < 0.1
        and abs(steps[0][0]) > 0.2
        and max(abs(steps[0][1]), abs(steps[1][1])) < 0.2
    ), steps


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    inner = (slice(6, -6), slice(6, -6))
    A = srgb_from_linear(np.clip(a, 0, 1))[inner].astype(np.float64)
    B = srgb_from_linear(np.clip(b, 0, 1))[inner].astype(np.float64)
    return 10 * math.log10(255.0**2 / np.mean((A - B) ** 2))


def _old_convention(xml, out) -> None:
    """The XML rewritten with y down (as lfsynth wrote it before): offset, bases and rotation."""
    tree = ET.parse(xml)
    for path in ("offset/y", "lens_base_x/y", "lens_base_y/y", "rotation"):
        node = tree.getroot().find(path)
        node.text = repr(-float(node.text))
    tree.write(out)


@pytest.fixture(scope="module")
def keplerian(tmp_path_factory):
    """Inverted micro-images, the other basis sense, a rotation of 0.4°."""
    from lfsynth.simulation.raytrix import simulate_raytrix

    root = tmp_path_factory.mktemp("keplerian")
    truth = simulate_raytrix(
        build_scene("lambertian_large"),
        str(root),
        size=(360, 480),
        diameter_px=16.0,
        rotation_deg=0.4,
        spp=16,
        seed=5,
        galilean=False,
        base_y_deg=-60.0,
    )
    return root, truth


def test_keplerian_raw_with_the_other_basis_sense_decodes(keplerian, tmp_path):
    root, truth = keplerian
    assert read_calibration(root / "calib.xml").base_y[1] < 0  # -60° on the image, +60° in the file
    out, provenance = ingest_raytrix(
        str(root / "raw.png"),
        str(root / "calib.xml"),
        str(tmp_path / "k.h5"),
        views=3,
        white_path=str(root / "white.png"),
    )
    assert provenance["micro_images"]["micro_images"].startswith("inverted")
    assert provenance["lens_types"]["from"] == "raw" and provenance["lens_types"]["evidence"][
        "classes_of_types"
    ] == [0, 1, 2]
    with lfsynth.open(out) as lf, lfsynth.open(root / "source.h5") as source:
        assert _psnr(lf.view_linear(1, 1), source.view_linear(*source.camera.center_view)) >= 30.0


def test_an_xml_written_with_y_down_is_caught_by_the_grid_fit(keplerian, tmp_path):
    """Never decoded silently wrong: the fit moves the grid by a large part of a lens, says so,
    and the views are right."""
    root, truth = keplerian
    _old_convention(root / "calib.xml", tmp_path / "old.xml")
    out, provenance = ingest_raytrix(
        str(root / "raw.png"),
        str(tmp_path / "old.xml"),
        str(tmp_path / "old.h5"),
        views=3,
        white_path=str(root / "white.png"),
    )
    assert "y down" in provenance["lens_grid"]["warning"]
    with lfsynth.open(out) as lf, lfsynth.open(root / "source.h5") as source:
        assert _psnr(lf.view_linear(1, 1), source.view_linear(*source.camera.center_view)) >= 30.0
    # without the fit the same file decodes to noise
    plain, _ = ingest_raytrix(
        str(root / "raw.png"),
        str(tmp_path / "old.xml"),
        str(tmp_path / "plain.h5"),
        views=1,
        white_path=str(root / "white.png"),
        fit_grid=False,
    )
    with lfsynth.open(plain) as lf, lfsynth.open(root / "source.h5") as source:
        assert _psnr(lf.view_linear(0, 0), source.view_linear(*source.camera.center_view)) < 25.0


def test_bayer_raws_demosaic_and_bad_options_are_one_line_errors(keplerian, tmp_path, capsys):
    from lfsynth.core.images import write_image

    root, _ = keplerian
    rgb = read_raytrix_image(root / "raw.png")
    mosaic = np.zeros(rgb.shape[:2], np.float32)
    mosaic[0::2, 0::2], mosaic[0::2, 1::2], mosaic[1::2, 0::2], mosaic[1::2, 1::2] = (
        rgb[0::2, 0::2, 0],
        rgb[0::2, 1::2, 1],
        rgb[1::2, 0::2, 1],
        rgb[1::2, 1::2, 2],
    )  # RGGB
    write_image(tmp_path / "bayer.png", np.round(mosaic * 65535).astype(np.uint16))
    demosaiced = read_raytrix_image(tmp_path / "bayer.png", "rggb")
    assert demosaiced.shape == rgb.shape and np.abs(demosaiced - rgb)[8:-8, 8:-8].mean() < 0.02
    write_image(tmp_path / "small_white.png", np.full((40, 50), 60000, np.uint16))
    for args, problem in (
        ([str(root / "raw.png"), "--bayer", "rggb"], "a Bayer mosaic has one channel"),
        ([str(root / "raw.png"), "--scale", "0.1"], "--scale"),
        (
            [str(root / "raw.png"), "--white", str(tmp_path / "small_white.png")],
            "the white image is 50x40",
        ),
    ):
        assert (
            main(
                [
                    "capture",
                    "raytrix",
                    *args,
                    "--calib",
                    str(root / "calib.xml"),
                    "-o",
                    str(tmp_path / "bad.h5"),
                ]
            )
            == 2
        )
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and problem in err[0], err
        assert not (tmp_path / "bad.h5").exists()


def test_a_distortion_other_than_the_identity_is_refused(tmp_path):
    from lfsynth.core.errors import InputError

    text = (R42 / "sc2_klein.xml").read_text() if (R42 / "sc2_klein.xml").is_file() else None
    if text is None:
        pytest.skip("../shared/data/raytrix/R42 not present")
    bad = tmp_path / "d.xml"
    bad.write_text(
        text.replace("<function>constant</function>", "<function>polynomial</function>").replace(
            '<parameter count="0">0</parameter>', '<parameter count="2">0.1 0.2</parameter>'
        )
    )
    with pytest.raises(InputError, match="'polynomial' with 2 parameter"):
        read_calibration(bad)
    border = tmp_path / "b.xml"
    border.write_text(
        text.replace(
            '<lens_border units="pix">1.000000000000</lens_border>',
            '<lens_border units="pix">20</lens_border>',
        )
    )
    with pytest.raises(InputError, match="lens_border"):
        read_calibration(border)
    assert json.dumps(
        read_calibration(R42 / "sc2_klein.xml").to_dict()
    )  # the reader's result is plain data
