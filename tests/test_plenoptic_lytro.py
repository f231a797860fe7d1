"""Plenoptic 1.0 (Lytro-style) raws: the LFP container, raw packing, lenslet calibration and
decoding, against simulated raws with known truth; square lenslet arrays with dark frames and
white-image sets as cameras keep them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lfsynth.analysis.structure_tensor import structure_tensor
from lfsynth.capture import lfp
from lfsynth.capture.lattice import LensLattice, calibrate_white, micro_image_centres
from lfsynth.capture.lytro import colour_correction, decode, demosaic, ingest_lytro, read_raw
from lfsynth.cli.main import main
from lfsynth.core.errors import InputError
from lfsynth.core.images import write_image
from lfsynth.core.lightfield import LightField
from lfsynth.core.validate import validate
from lfsynth.simulation.lytro import (
    CCM,
    SQRT3_2,
    lenslet_grid_for,
    metadata,
    simulate_lytro,
    synthesize,
)
from lfsynth.synthesis.scene.scripts import build_scene


@pytest.fixture(scope="module")
def lytro(tmp_path_factory):
    root = tmp_path_factory.mktemp("lytro")
    truth = simulate_lytro(
        build_scene("lambertian_large"), str(root), size=(480, 480), spp=64, seed=3
    )  # render noise below the decoding error
    return root, truth


def _psnr(a, b):
    return 10 * math.log10(1.0 / np.mean((np.clip(a, 0, 1) - np.clip(b, 0, 1)) ** 2))


def test_packing_round_trips_and_matches_the_published_layout():
    assert lfp.unpack_raw(bytes([0x12, 0x34, 0x56]), 2, 1, 12).tolist() == [[0x123, 0x456]]
    rng = np.random.default_rng(0)
    for bits in (12, 10):
        values = rng.integers(0, 2**bits, (6, 8)).astype(np.uint16)
        assert np.array_equal(lfp.unpack_raw(lfp.pack_raw(values, bits), 8, 6, bits), values)
    # 10 bit: four high bytes, then the low bits of pixel k in bits 2k..2k+1
    assert lfp.unpack_raw(bytes([1, 2, 3, 4, 0b11100100]), 4, 1, 10).tolist() == [
        [4 + 0, 8 + 1, 12 + 2, 16 + 3]
    ]


def test_the_raw_is_found_through_the_table_of_contents(tmp_path):
    values = np.arange(16, dtype=np.uint16).reshape(4, 4) * 200
    raw = lfp.pack_raw(values, 12)
    meta = {
        "image": {
            "width": 4,
            "height": 4,
            "rawDetails": {
                "pixelPacking": {"bitsPerPixel": 12},
                "pixelFormat": {"black": {"r": 0}, "white": {"r": 4095}},
            },
        }
    }
    meta_bytes = json.dumps(meta).encode()
    decoy = b"\xff" * (len(raw) + 100)  # a bigger content section (a thumbnail, say) comes first
    refs = {
        "meta": lfp.reference_of(meta_bytes),
        "raw": lfp.reference_of(raw),
        "decoy": lfp.reference_of(decoy),
    }
    toc = json.dumps(
        {
            "picture": {
                "frameArray": [{"frame": {"metadataRef": refs["meta"], "imageRef": refs["raw"]}}]
            }
        }
    ).encode()
    blob = (
        lfp.FILE_MAGIC
        + b"\x00\x00\x00\x01\x00\x00\x00\x00"
        + lfp.section_bytes(b"\x89LFM\r\n\x1a\n", toc, lfp.reference_of(toc))
    )
    blob += (
        lfp.section_bytes(b"\x89LFC\r\n\x1a\n", decoy, refs["decoy"])
        + lfp.section_bytes(b"\x89LFM\r\n\x1a\n", meta_bytes, refs["meta"])
        + lfp.section_bytes(b"\x89LFC\r\n\x1a\n", raw, refs["raw"])
    )
    path = tmp_path / "shuffled.lfp"
    path.write_bytes(blob)
    decoded = read_raw(str(path), bayer="none")
    assert np.allclose(decoded.image * 4095, values)


def test_white_image_calibration_recovers_the_lenslet_grid(lytro):
    root, truth = lytro
    true = LensLattice.from_dict(truth["grid"])
    white = read_raw(str(root / "white.lfp"))
    grid, report = calibrate_white(demosaic(white.image, white.bayer).mean(axis=2))
    assert abs(grid.pitch_px - true.pitch_px) < 0.01
    assert abs(math.degrees(grid.rotation_rad - true.rotation_rad)) < 0.02
    assert (grid.rows, grid.cols, grid.row_shift) == (true.rows, true.cols, true.row_shift)
    assert np.max(np.abs(grid.centres() - true.centres())) < 0.15  # every lenslet centre, px
    assert report["centres_used"] >= 0.95 * true.rows * true.cols


def test_decoding_reproduces_the_source_views_and_their_disparity(lytro, tmp_path):
    root, truth = lytro
    out, provenance = ingest_lytro(
        str(root / "raw.lfp"), str(root / "white.lfp"), str(tmp_path / "decoded.h5")
    )
    assert validate(out) == []
    assert (
        provenance["camera_from"] == "lens metadata"
    )  # real files carry no truth: the camera comes from focal length, f-number, pixel pitch
    with LightField(str(root / "source.h5")) as source, LightField(out) as decoded:
        assert decoded.shape == source.shape
        assert decoded.camera.focal_length_px == pytest.approx(
            source.camera.focal_length_px, rel=1e-3
        )  # through the fitted pitch
        assert decoded.camera.baseline_m == pytest.approx(source.camera.baseline_m, rel=1e-3)
        n = decoded.shape[0]
        c = (n - 1) / 2
        pitch = truth["grid"]["pitch_px"]
        inner = (slice(3, -3), slice(3, -3))
        for v in range(n):
            for h in range(n):
                if math.hypot(v - c, h - c) <= 0.3 * pitch:  # samples well inside the micro-image
                    psnr = _psnr(
                        source.view_linear(v, h)[inner].astype(float),
                        decoded.view_linear(v, h)[inner].astype(float),
                    )
                    assert psnr >= 30.0, ((v, h), psnr)
        weight = decoded.file["capture/weight"][()]
        assert (
            weight.shape == decoded.shape[:4]
            and weight[int(c), int(c)].mean() > 0.8 > 0.4 > weight[0, 0].mean()
        )
        assert (
            weight.min() >= 0
            and weight.max() <= 1.0
            and decoded.file["views_linear"][()].min() >= 0
        )
        gt = source.gt("disparity")
        errors = {}
        for name, lf in (("source", source), ("decoded", decoded)):
            estimate = structure_tensor(lf.views()[2:7, 2:7], lf.camera.replace(grid=(5, 5)))
            errors[name] = float(np.nanmedian(np.abs(estimate.disparity - gt)[4:-4, 4:-4]))
        assert errors["decoded"] < 0.15 and errors["decoded"] < errors["source"] + 0.05, errors
        centre = chroma(source.view_linear(int(c), int(c))[inner])
        corrected = np.abs(chroma(decoded.view_linear(int(c), int(c))[inner]) - centre).mean()
    # the metadata's colour matrix is what brings the sensor's colours to sRGB
    assert provenance["calibration"]["colour"]["matrix_from"] == "metadata"
    plain, _ = ingest_lytro(
        str(root / "raw.lfp"),
        str(root / "white.lfp"),
        str(tmp_path / "sensor_colours.h5"),
        colour=False,
    )
    with LightField(plain) as decoded:
        assert (
            np.abs(chroma(decoded.view_linear(int(c), int(c))[inner]) - centre).mean()
            > 1.5 * corrected
        )


def test_colour_correction_reads_each_cameras_key_layout():
    """F01 files keep the matrix and gains under ``image/color`` (``ccmRgbToSrgbArray``,
    ``whiteBalanceGain``); Illum files as ``image/color/ccm`` and ``algorithms/awb/computed/gain``.
    Both give the same correction; a raw whose gains differ from its white image's is balanced."""
    grid = lenslet_grid_for(120, 120, 10.0, 0.0)
    f01, illum = metadata(grid, "f01"), metadata(grid, "illum")
    assert "whiteBalanceGain" not in json.dumps(illum) and "rawDetails" not in illum["image"]
    for meta in (f01, illum):
        matrix, balance, report = colour_correction(meta, meta, "raw")
        assert (
            np.allclose(matrix, CCM)
            and np.allclose(balance, 1.0)
            and report["matrix_from"] == "metadata"
        )
    warmer = json.loads(json.dumps(illum))
    warmer["algorithms"]["awb"]["computed"]["gain"]["r"] = 2.5
    assert colour_correction(warmer, illum, "raw")[1] == pytest.approx([2.0, 1.0, 1.0])
    warmer["algorithms"]["awb"]["computed"]["gain"]["b"] = -1
    with pytest.raises(InputError, match="white-balance gains"):
        colour_correction(warmer, illum, "raw")


def chroma(rgb: np.ndarray) -> np.ndarray:
    """float64 [2]: the image's mean red and blue against green (a mean, so noise averages out)."""
    rgb = np.asarray(rgb, np.float64).reshape(-1, 3).mean(axis=0)
    return np.array([rgb[0] - rgb[1], rgb[2] - rgb[1]])


def test_calibration_keeps_every_lenslet_of_a_rotated_grid():
    # a white field through a grid rotated by 2°: lower rows reach further left than the top ones
    grid = LensLattice(
        10.0, math.radians(2.0), (-40.0, -30.0), 80, 100, 0, 600, 800
    )  # covers the whole sensor
    white = np.ones((1, 1, grid.rows, int((grid.cols - 1.5) / SQRT3_2) + 1, 3))
    _, codes = synthesize(white, grid, "f01", seed=0, noise=False)
    image = (codes.astype(np.float32) - 168) / (4095 - 168)
    fitted, _ = calibrate_white(image)
    found = micro_image_centres(image)
    distance, _ = cKDTree(fitted.centres().reshape(-1, 2)).query(found)
    assert np.all(distance < 0.3 * grid.pitch_px), (
        f"{np.sum(distance >= 0.3 * grid.pitch_px)} of {len(found)} micro-images have no lenslet "
        "in the fitted grid"
    )


def test_illum_raws_decode(tmp_path):
    truth = simulate_lytro(
        build_scene("lambertian_large"),
        str(tmp_path),
        sensor="illum",
        size=(300, 360),
        spp=4,
        seed=5,
    )
    raw = read_raw(str(tmp_path / "raw.lfr"))
    assert raw.bayer == "grbg" and raw.image.shape == (300, 360)
    lf, weights, grid, _ = decode(raw, read_raw(str(tmp_path / "white.lfr")))
    assert lf.shape[:2] == (9, 9) and abs(grid.pitch_px - truth["grid"]["pitch_px"]) < 0.02


def _truncated(root, tmp):
    data = (root / "raw.lfp").read_bytes()
    path = tmp / "truncated.lfp"
    path.write_bytes(data[: len(data) // 2])
    return path, "truncated"


def _wrong_magic(root, tmp):
    path = tmp / "magic.lfp"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + (root / "raw.lfp").read_bytes()[8:])
    return path, "not an LFP file"


def _unknown_format(root, tmp):
    doc = lfp.read_lfp(str(root / "raw.lfp"))
    data, meta = doc.raw_frame()
    meta["image"]["rawDetails"]["pixelPacking"]["bitsPerPixel"] = 14
    path = tmp / "fourteen.lfp"
    lfp.write_lfp(path, data, meta)
    return path, "unknown pixel packing"


@pytest.mark.parametrize(
    "make", [_truncated, _wrong_magic, _unknown_format], ids=["truncated", "magic", "pixel-format"]
)
def test_bad_raws_are_one_line_errors(lytro, tmp_path, capsys, make):
    root, _ = lytro
    path, message = make(root, tmp_path)
    out = tmp_path / "out.h5"
    assert (
        main(["capture", "lytro", str(path), "--white", str(root / "white.lfp"), "-o", str(out)])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and str(path) in err[0], err
    assert not out.exists() and not (tmp_path / "out.h5.partial").exists()


def test_white_image_of_another_size_is_rejected(lytro, tmp_path, capsys):
    root, _ = lytro
    small = tmp_path / "white.png"
    write_image(small, np.full((100, 120), 3000, np.uint16))
    assert (
        main(
            [
                "capture",
                "lytro",
                str(root / "raw.lfp"),
                "--white",
                str(small),
                "-o",
                str(tmp_path / "o.h5"),
            ]
        )
        == 2
    )
    assert "white image is 100x120 px (height x width)" in capsys.readouterr().err
    with pytest.raises(InputError, match="no sections|truncated"):
        empty = tmp_path / "empty.lfp"
        empty.write_bytes(lfp.FILE_MAGIC + b"\x00\x00\x00\x01\x00\x00\x00\x00")
        lfp.read_lfp(str(empty))


def test_cli_simulates_and_decodes_png_raws(tmp_path, capsys):
    assert (
        main(
            [
                "capture",
                "simulate",
                "lytro",
                "lambertian_large",
                "-o",
                str(tmp_path / "sim"),
                "--size",
                "240x240",
                "--spp",
                "2",
            ]
        )
        == 0
    )
    # the same raw as plain 16-bit PNGs (other lenslet cameras): levels and pattern as options
    for name in ("raw", "white"):
        codes = lfp.unpack_raw(
            lfp.read_lfp(str(tmp_path / "sim" / f"{name}.lfp")).raw_frame()[0], 240, 240, 12
        )
        write_image(tmp_path / f"{name}.png", codes)
    out = tmp_path / "png.h5"
    assert (
        main(
            [
                "capture",
                "lytro",
                str(tmp_path / "raw.png"),
                "--white",
                str(tmp_path / "white.png"),
                "--black",
                "168",
                "--white-level",
                "4095",
                "--bayer",
                "bggr",
                "-o",
                str(out),
                "--views",
                "7",
            ]
        )
        == 0
    )
    assert "lenslet grid: hexagonal, pitch" in capsys.readouterr().out
    with LightField(str(out)) as lf:
        assert lf.shape[:2] == (7, 7) and lf.meta("provenance")["format"] == "lytro"


def test_square_lenslet_array_with_white_and_dark_frames(tmp_path, capsys):
    """A lab camera: a square micro-lens array, 16-bit PNG raws, a dark frame whose offsets and
    hot pixels raw and white image carry. The grid is found square, to 0.1 px in pitch and
    offset, and the views decode to 30 dB."""
    truth = simulate_lytro(
        build_scene("lambertian_large"),
        str(tmp_path / "sim"),
        sensor="lab",
        size=(400, 500),
        pitch_px=10.0,
        rotation_deg=0.3,
        spp=32,
        seed=4,
        tiling="square",
        dark=True,
    )
    root = tmp_path / "sim"
    out = tmp_path / "square.h5"
    args = [
        "capture",
        "lytro",
        str(root / "raw.png"),
        "--white",
        str(root / "white.png"),
        "--dark",
        str(root / "dark.png"),
        "--bayer",
        "rggb",
        "-o",
        str(out),
    ]
    assert main(args) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "lenslet grid: square" in printed and "hot pixels filled" in printed
    true = LensLattice.from_dict(truth["grid"])
    with LightField(str(out)) as decoded, LightField(str(root / "source.h5")) as source:
        grid = LensLattice.from_dict(decoded.meta("provenance")["lenslet_grid"])
        assert grid.tiling == "square" and (grid.rows, grid.cols) == (true.rows, true.cols)
        assert (
            abs(grid.pitch_px - true.pitch_px) < 0.1
            and np.max(np.abs(np.subtract(grid.offset_xy, true.offset_xy))) < 0.1
        )
        assert decoded.shape == source.shape
        inner = (slice(2, -2), slice(2, -2))
        c = (decoded.shape[0] - 1) / 2
        corrected = {}
        for v, h in ((int(c), int(c)), (int(c) - 2, int(c) + 1), (int(c) + 1, int(c) - 2)):
            corrected[v, h] = _psnr(
                source.view_linear(v, h)[inner].astype(float),
                decoded.view_linear(v, h)[inner].astype(float),
            )
            assert corrected[v, h] >= 30.0, (v, h, corrected[v, h])
        assert (
            abs(
                decoded.meta("provenance")["calibration"]["dark"]["hot_pixels"] / (400 * 500)
                - 0.002
            )
            < 0.001
        )
    # without the dark frame its offsets and hot pixels stay in the views
    plain = tmp_path / "plain.h5"
    assert main(args[:5] + ["--bayer", "rggb", "-o", str(plain)]) == 0
    with LightField(str(plain)) as decoded, LightField(str(root / "source.h5")) as source:
        for (v, h), value in corrected.items():
            assert (
                _psnr(
                    source.view_linear(v, h)[inner].astype(float),
                    decoded.view_linear(v, h)[inner].astype(float),
                )
                < value - 0.5
            ), (v, h)


def test_white_image_sets_as_cameras_keep_them(tmp_path, capsys):
    """A folder of packed .RAW + .TXT white images at several zoom and focus steps: the one of
    the raw's steps is chosen (the others have the micro-images moved, as a zoom moves them) and
    decodes better than a neighbour's; a .RAW of another size than its .TXT declares is refused."""
    root = tmp_path / "sim"
    truth = simulate_lytro(
        build_scene("lambertian_large"), str(root), size=(300, 300), spp=64, seed=6, white_set=3
    )  # render noise below the decoding error
    assert len(truth["white_set"]) == 3
    out = tmp_path / "set.h5"
    assert (
        main(
            [
                "capture",
                "lytro",
                str(root / "raw.lfp"),
                "--white",
                str(root / "whites"),
                "-o",
                str(out),
            ]
        )
        == 0
    ), capsys.readouterr().err
    assert "white image: MOD_0001.RAW" in capsys.readouterr().out
    other = tmp_path / "other.h5"
    assert (
        main(
            [
                "capture",
                "lytro",
                str(root / "raw.lfp"),
                "--white",
                str(root / "whites" / "MOD_0000.RAW"),
                "-o",
                str(other),
            ]
        )
        == 0
    )
    with (
        LightField(str(out)) as chosen,
        LightField(str(other)) as wrong,
        LightField(str(root / "source.h5")) as source,
    ):
        assert (
            chosen.meta("provenance")["white_choice"]["chosen_steps"]
            == chosen.meta("provenance")["white_choice"]["raw_steps"]
        )
        inner = (slice(3, -3), slice(3, -3))
        good, bad = (
            _psnr(
                source.view_linear(4, 4)[inner].astype(float),
                lf.view_linear(4, 4)[inner].astype(float),
            )
            for lf in (chosen, wrong)
        )
        assert good >= 30.0 and bad < good - 1.0, (good, bad)
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "W.RAW").write_bytes((root / "whites" / "MOD_0001.RAW").read_bytes()[:-3])
    (cut / "W.TXT").write_text((root / "whites" / "MOD_0001.TXT").read_text())
    assert (
        main(
            [
                "capture",
                "lytro",
                str(root / "raw.lfp"),
                "--white",
                str(cut / "W.RAW"),
                "-o",
                str(tmp_path / "x.h5"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "W.RAW" in err[0] and "declares 300x300 pixels of 12 bits" in err[0], (
        err
    )
