"""The HCI benchmark's protocol (lfsynth.analysis.benchmark) against hand-worked values of its
written definitions (docs/estimators.md), and high-resolution GT and masks through HCI folders."""

from __future__ import annotations

import math
import re

import h5py
import numpy as np
import pytest

from lfsynth import CameraGrid
from lfsynth.analysis import benchmark
from lfsynth.core import regions
from lfsynth.core.errors import InputError
from lfsynth.core.regions import RegionData

S = 10  # the benchmark's high-resolution factor


#: 9×9 views of 40×40 px: an inner 10×10 px inside the 15 px border.
CAMERA = CameraGrid(
    grid=(9, 9),
    resolution=(40, 40),
    baseline_m=(0.01, 0.01),
    focal_length_mm=50.0,
    sensor_size_mm=36.0,
    focus_distance_m=2.0,
)


@pytest.fixture
def camera() -> CameraGrid:
    return CAMERA


def region(stratified="", **masks) -> RegionData:
    """RegionData of a 40×40 scene: flat GT 0 at high resolution unless given."""
    highres = {"gt_disp": masks.pop("gt_disp", np.zeros((40 * S, 40 * S), np.float32))}
    lowres = {}
    for name, mask in masks.items():
        (highres if mask.shape[0] == 40 * S else lowres)[f"mask_{name}"] = mask.astype(np.uint8)
    return RegionData(
        shape=(40, 40), scale=S, lowres=lowres, highres=highres, stratified=stratified
    )


def score(est, regions_data=None, gt=None, **kw) -> dict:
    gt = np.zeros((40, 40), np.float32) if gt is None else gt
    return benchmark.scores(
        np.asarray(est, np.float32),
        gt,
        np.ones((40, 40), bool),
        kw.pop("camera", CAMERA),
        regions_data,
        **kw,
    )


def test_metric_ids_follow_the_toolkit():
    assert benchmark.metric_id("badpix", 0.07) == "badpix_0070"
    assert benchmark.metric_id("missed_dots_50", 0.4) == "missed_dots_50_0400"
    assert benchmark.metric_id("fine_fattening", 0.15) == "fine_fattening_0150"


def test_border_and_general_metrics_by_hand():
    """Errors of 1 px in column 15 (inside the border) and column 14 (outside): 10 of the 100
    inner pixels are bad; MSE·100 = 100·10/100 = 10."""
    est = np.zeros((40, 40))
    est[:, 14] = est[:, 15] = 1.0
    out = score(est)
    assert out["badpix_0070"] == pytest.approx(10.0)
    assert out["mse_100"] == pytest.approx(10.0)
    assert out["resolution"]["mse_100"] == "lowres"


def test_general_metrics_at_high_resolution_for_backgammon_dots_stripes_only():
    """A high-res GT step inside low-res pixel column 15 (high columns 150..154 at 1 px): the
    nearest-neighbour upsampled zero estimate is bad on 5 of the 100 inner high-res columns (5 %)
    for backgammon, while the low-res GT (sampled at the pixel centre, column 155) is flat (0 %)
    for pyramids, which the benchmark scores at low resolution."""
    gt_high = np.zeros((400, 400), np.float32)
    gt_high[:, 150:155] = 1.0
    est = np.zeros((40, 40))
    for kind, expected, where in (
        ("backgammon", 5.0, "highres"),
        ("dots", 5.0, "highres"),
        ("stripes", 5.0, "highres"),
        ("pyramids", 0.0, "lowres"),
        ("", 0.0, "lowres"),
    ):
        out = score(est, region(kind, gt_disp=gt_high), gt=regions.downsampled(gt_high, S))
        assert out["badpix_0070"] == pytest.approx(expected), kind
        assert out["resolution"]["badpix_0070"] == where


def test_high_resolution_border_is_150_px():
    """An estimate error in low column 14 covers high columns 140..149: inside a 15 px border at
    high resolution it would count, inside 150 px it does not."""
    est = np.zeros((40, 40))
    est[:, 14] = 1.0
    assert score(est, region("dots"))["badpix_0070"] == 0.0


def test_masks_upsample_by_blocks_and_estimates_as_the_toolkit_zooms():
    """A mask stored at one resolution repeats each pixel over its block; an estimate comes to
    high resolution as ``scipy.ndimage.zoom(est, 10, order=0)`` does (the toolkit's call):
    output o takes input round(o·511/5119) at 512 px. Worked by hand: outputs 0..5 take input 0
    (6×), 6..15 input 1; input 57 covers the 11 outputs 566..576 (566·511/5119 = 56.5005 and
    576·511/5119 = 57.4987 round to 57; 565 and 577 give 56.40 and 57.60); input 511 the last
    6; 39.5 % of the pixels differ from blocks."""
    image = np.arange(4.0).reshape(2, 2)
    up = regions.upsampled(image, 10)
    assert up.shape == (20, 20)
    assert np.array_equal(up, np.repeat(np.repeat(image, 10, 0), 10, 1))
    assert np.array_equal(regions.downsampled(up, 10), image)
    row = benchmark.toolkit_upsampled(np.arange(512.0)[None, :].repeat(2, 0), 10)[0]
    counts = np.bincount(row.astype(int), minlength=512)
    assert row.shape == (5120,) and list(row[:16]) == [0] * 6 + [1] * 10
    assert np.flatnonzero(row == 57).tolist() == list(range(566, 577))
    assert counts[0] == counts[511] == 6
    assert np.flatnonzero(counts == 11).tolist() == [57, 114, 170, 227, 284, 341, 397, 454]
    same = row == np.repeat(np.arange(512), 10)
    assert 1 - same.mean() ** 2 == pytest.approx(0.395, abs=0.001)


def test_q25_takes_the_sorted_element_at_floor_quarter():
    """100 inner errors 0.00 .. 0.99: the element at index 25 is 0.25 → 25 (an interpolating
    percentile gives 24.75)."""
    est = np.zeros((40, 40))
    est[15:25, 15:25] = (np.arange(100) / 100.0).reshape(10, 10)
    assert score(est)["q_25_100"] == pytest.approx(25.0)


def test_non_finite_estimates_hci_and_strict():
    """4 NaN and 6 +inf of 100 inner pixels: the toolkit counts inf bad, NaN good (6 %); strict
    counts both (10 %); MSE leaves both out in either mode."""
    est = np.zeros((40, 40))
    est[15, 15:19] = np.nan
    est[16, 15:21] = np.inf
    est[17, 15] = 0.5
    toolkit, strict = score(est, hci=True), score(est)
    assert toolkit["badpix_0070"] == pytest.approx(7.0)
    assert strict["badpix_0070"] == pytest.approx(11.0)
    assert toolkit["mse_100"] == pytest.approx(100 * 0.25 / 90) == strict["mse_100"]


def test_bumpiness_of_a_parabola_on_the_planes_mask_is_the_toolkits_five():
    """diff = 0.01·x²: ‖H‖ = 4·0.02 = 0.08 on the toolkit's Scharr scale, clipped at 0.05 → 5."""
    x = np.arange(40.0)
    est = np.tile(0.01 * (x - 20) ** 2, (40, 1))
    planes = np.ones((40, 40))
    out = score(est, region(planes=planes))
    assert out["bumpiness_planes_100_0050"] == pytest.approx(5.0)
    assert out["resolution"]["bumpiness_planes_100_0050"] == "lowres"
    gentle = np.tile(0.001 * (x - 20) ** 2, (40, 1))  # 4·0.002 = 0.008 → 0.8, unclipped
    assert score(gentle, region(planes=planes))["bumpiness_planes_100_0050"] == pytest.approx(0.8)


def test_mae_of_a_slanted_estimate_on_a_fronto_parallel_plane(camera):
    """GT at constant depth z0; estimate at depth z = z0 + a·c (c the column). With the
    benchmark's points (x = c·k·z, y = r·k'·z, z), k = s/(2·(X-1)), the row and column derivatives
    are (0, k'·z, 0) and (k·(z + a·c), k'·r·a, a) (exact for these bilinear and quadratic maps), so
    the normal leans by atan(a / (k·(z0 + 2·a·c))) from the GT's (0, 0, 1)."""
    z0, a = 2.5, 0.004
    rows, cols = np.mgrid[0:40, 0:40].astype(np.float64)
    depth = z0 + a * cols
    est = camera.disparity_from_depth(depth)
    gt = np.full((40, 40), float(camera.disparity_from_depth(np.array(z0))), np.float32)
    s = max(camera.resolution) / camera.focal_length_px
    k = 0.5 * s / 39.0
    expected = np.degrees(np.arctan(a / (k * (z0 + 2 * a * cols))))
    planes = np.ones((40, 40))
    out = score(est, region(planes=planes), gt=gt, camera=camera)
    inner = slice(15, 25)
    assert out["mae_planes"] == pytest.approx(np.median(expected[inner, inner]), rel=1e-6)
    assert score(gt, region(planes=planes), gt=gt, camera=camera)["mae_planes"] == pytest.approx(
        0.0, abs=1e-6
    )


def test_mae_beyond_infinity_keeps_the_toolkits_negative_depth(camera):
    """An estimate beyond infinity everywhere: d = −2·f·b/Zf (f·b = 50/36·40 · 0.01 = 0.5556,
    Zf = 2 m: d = −0.5556) maps by 1/(d/(f·b) + 1/Zf) to Z = −2 m. The toolkit keeps that
    depth: a constant depth is a fronto-parallel plane whatever its sign (the normal is
    ∝ k·k'·z²), so the angle to the GT plane is 0° everywhere; lfsynth finds no depth there
    and scores 180°."""
    fb = camera.focal_length_px * camera.baseline_m[0]
    assert fb == pytest.approx(50 / 36 * 40 * 0.01)
    est = np.full((40, 40), -2 * fb / 2.0, np.float32)
    assert benchmark.toolkit_depth(est[:1, :1], camera)[0, 0] == pytest.approx(-2.0, rel=1e-6)
    gt = np.full((40, 40), float(camera.disparity_from_depth(np.array(3.0))), np.float32)
    planes = region(planes=np.ones((40, 40)))
    assert score(est, planes, gt=gt, hci=True)["mae_planes"] == pytest.approx(0.0, abs=1e-6)
    assert score(est, planes, gt=gt)["mae_planes"] == 180.0


def test_fine_fattening_and_thinning_at_high_resolution():
    """Estimate 0.2 in front (low column 16) over the fine surrounding, 0.2 behind (column 17)
    over the fine structure; both masks are high-res columns 160..179 (20 of the 100 inner). The
    toolkit's zoom puts low column c on the high columns o with round(o·39/399) = c: column 16
    on 159..168, column 17 on 169..179, so 9 of the 20 are fattened and 11 thinned."""
    est = np.zeros((40, 40))
    est[:, 16] = 0.2
    est[:, 17] = -0.2
    mask = np.zeros((400, 400))
    mask[:, 160:180] = 1
    out = score(est, region(fine_surrounding=mask, fine=mask))
    assert out["fine_fattening_0150"] == pytest.approx(45.0)
    assert out["fine_thinning_0150"] == pytest.approx(55.0)
    assert out["resolution"]["fine_thinning_0150"] == "highres"


def test_discontinuities_on_the_high_resolution_mask():
    est = np.zeros((40, 40))
    est[:, 20] = 0.1
    mask = np.zeros((400, 400))
    mask[:, 195:205] = 1  # half in low column 19, half in 20
    assert score(est, region(discontinuities=mask))["discontinuities_0070"] == pytest.approx(50.0)


def test_backgammon_fattening_uses_the_gt_columns():
    """Foreground from high-res GT column 140, background from column W-11 = 389: a foreground
    at 1 and background at 0 put the halfway point at 0.5 over the background."""
    gt_high = np.zeros((400, 400), np.float32)
    gt_high[:, 100:150] = 1.0  # the foreground bar, column 140 on it
    est = np.zeros((40, 40))
    est[:, 15:20] = 0.6  # passes 0.5: fattened
    est[:, 20:22] = 0.4
    fat = np.zeros((400, 400))
    fat[:, 150:250] = 1  # low columns 15..24 → 50 % fattened
    thin = np.zeros((400, 400))
    thin[:, 150:250] = 1
    est_thin = np.where(np.arange(40) < 18, -0.6, 0.0)[None, :].repeat(40, 0)
    data = region("backgammon", gt_disp=gt_high, foreground_fattening=fat, foreground_thinning=thin)
    assert score(est, data)["backgammon_fattening_0070"] == pytest.approx(50.0)
    # thinning: halfway between GT 0 and background 0 is 0: -0.6 in low columns 0..17, which
    # the toolkit's zoom puts on high columns 0..179 (17.5·399/39 = 179.04): 30 of 100 inner
    assert score(est_thin, data)["backgammon_thinning_0070"] == pytest.approx(30.0)
    # a stated foreground of 5 (halfway 2.5: nothing fattened) is lfsynth's; the toolkit reads
    # the GT's column whatever the file says
    data.foreground_disparity = 5.0
    assert score(est, data)["backgammon_fattening_0070"] == 0.0
    assert score(est, data, hci=True)["backgammon_fattening_0070"] == pytest.approx(50.0)


def test_missed_dots_by_box_and_size():
    """Two boxes × three dot sizes; in box 1 dot 1 is found, dot 2 is 60 % bad (missed), dot 3
    40 % bad (found); box 2's dots are all found but dot 3 is empty there (missed): 2 of 6."""
    boxes = np.zeros((400, 400), np.uint8)
    boxes[:, :200] = 1
    boxes[:, 200:] = 2
    dots = np.zeros((400, 400), np.uint8)
    dots[0:10, 0:10] = 1
    dots[20:30, 0:10] = 2
    dots[40:50, 0:10] = 3
    dots[0:10, 200:210] = 1
    dots[20:30, 200:210] = 2
    dots[60:70, 390:400] = 9  # labels above 8 are not scored
    est = np.zeros((40, 40))
    gt_high = np.zeros((400, 400), np.float32)
    gt_high[20:26, 0:10] = 1.0  # dot 2 of box 1: 60 % of its pixels off by 1
    gt_high[40:44, 0:10] = 1.0  # dot 3 of box 1: 40 %
    out = score(est, region("dots", gt_disp=gt_high, boxes=boxes, dots_by_size=dots))
    assert out["missed_dots_50_0400"] == pytest.approx(100.0 * 2 / 6)


def test_stripes_masks_and_dots_background():
    """Errors of 1 px in low columns 15 and 16, which the toolkit's zoom puts on high columns
    149..168: 19 of the mask's 100 inner columns 150..249."""
    est = np.zeros((40, 40))
    est[:, 15:17] = 1.0
    low = np.zeros((400, 400))
    low[:, 150:250] = 1
    out = score(
        est,
        region("stripes", low_texture=low, high_contrast=low, low_contrast=np.zeros((400, 400))),
    )
    assert out["low_texture_0070"] == pytest.approx(19.0) == out["dark_stripes_0070"]
    assert math.isnan(out["bright_stripes_0070"])  # an empty mask
    background = score(est, region("dots", background=low))
    assert background["background_mse_100"] == pytest.approx(100 * 0.19)


def test_runtime_ids():
    out = score(np.zeros((40, 40)), runtime=12.5)
    assert out["runtime"] == 12.5 and out["runtime_log"] == pytest.approx(math.log10(12.5))


# ----- files -------------------------------------------------------------------------------------
@pytest.fixture
def benchmark_h5(tmp_path, camera):
    """An analytic light field of 40×40 views with a high-res GT and masks written into it."""
    from lfsynth.simulation.testpattern import write_test_pattern

    path = tmp_path / "scene.h5"
    write_test_pattern(str(path), camera)
    with h5py.File(path, "r") as f:
        gt = f["gt/disparity"][4, 4]
    gt_high = regions.upsampled(gt, S).astype(np.float32)
    planes = np.zeros((40, 40), np.uint8)
    planes[15:25, 15:25] = 1
    discont = np.zeros((400, 400), np.uint8)
    discont[150:250, 150:200] = 1
    data = RegionData(
        shape=(40, 40),
        scale=S,
        lowres={"mask_planes": planes},
        highres={"gt_disp": gt_high, "mask_discontinuities": discont},
        stratified="stripes",
    )
    with h5py.File(path, "r+") as f:
        regions.write(f, data)
    return path


def test_export_writes_benchmark_files_and_import_reads_them(tmp_path, benchmark_h5):
    from lfsynth.analysis.metrics import evaluate
    from lfsynth.core.lightfield import LightField
    from lfsynth.core.validate import validate
    from lfsynth.interop import export_lightfield, import_lightfield
    from lfsynth.interop.hci2016 import read_cfg

    folder = tmp_path / "hci"
    with LightField(benchmark_h5) as lf:
        export_lightfield(lf, "hci2016", folder)
        gt = lf.gt("disparity")
        est = gt + np.where(np.arange(40) % 3 == 0, 0.1, 0.0)[None, :]
        direct = evaluate(lf, est)["benchmark"]
    names = {p.name for p in folder.iterdir()}
    assert {
        "gt_disp_highres.pfm",
        "gt_depth_highres.pfm",
        "mask_planes_lowres.png",
        "mask_discontinuities_highres.png",
    } <= names
    cfg = read_cfg(folder / "parameters.cfg")[1]
    assert cfg["depth_map_scale"] == 10.0
    # the dataset's read_depth(highres=True) reads gt_depth_highres.pfm: OpenCV's PFM reader
    # finds there the benchmark's disp2depth of the high-resolution disparity
    import cv2

    depth = cv2.imread(str(folder / "gt_depth_highres.pfm"), cv2.IMREAD_UNCHANGED)
    disparity = cv2.imread(str(folder / "gt_disp_highres.pfm"), cv2.IMREAD_UNCHANGED)
    q = cfg["baseline_mm"] * cfg["focal_length_mm"] * 40
    expected = 1.0 / (1000 * cfg["sensor_size_mm"] * disparity / q + 1.0 / cfg["focus_distance_m"])
    assert depth.shape == (400, 400) and np.allclose(depth, expected, rtol=1e-5)
    out = tmp_path / "back.h5"
    import_lightfield(folder, out, fmt="hci2016")
    assert validate(out) == []
    with LightField(out) as lf:
        back = regions.read(lf)
        assert (
            back.stratified == "stripes" and back.scale == S
        )  # from [meta] stratified: the scene is not named stripes
        assert np.array_equal(
            back.highres["gt_disp"], regions.read(LightField(benchmark_h5)).highres["gt_disp"]
        )
        scored = evaluate(lf, est)["benchmark"]
    assert scored["resolution"]["discontinuities_0070"] == "highres"
    for key in ("discontinuities_0070", "bumpiness_planes_100_0050", "mae_planes", "badpix_0070"):
        assert scored[key] == pytest.approx(direct[key]), key


def test_a_mask_of_the_wrong_size_is_refused_before_decoding(tmp_path, benchmark_h5):
    from lfsynth.core.images import write_image
    from lfsynth.core.lightfield import LightField
    from lfsynth.interop import export_lightfield, import_lightfield

    folder = tmp_path / "hci"
    with LightField(benchmark_h5) as lf:
        export_lightfield(lf, "hci2016", folder)
    write_image(folder / "mask_fine_highres.png", np.zeros((41, 40), np.uint8))
    with pytest.raises(InputError, match=r"mask_fine_highres\.png.*41x40 px.*expected 400x400 px"):
        import_lightfield(folder, tmp_path / "x.h5", fmt="hci2016")
    assert not (tmp_path / "x.h5").exists()


def test_a_bad_benchmark_group_is_reported_without_reading_it(tmp_path, benchmark_h5):
    """A mask of the wrong shape, an unknown member and a wrong dtype: validate names each, and
    reading the file's benchmark data is one InputError naming the file."""
    from lfsynth.analysis.metrics import evaluate
    from lfsynth.core.lightfield import LightField
    from lfsynth.core.validate import validate

    for change, expected in (
        (
            lambda g: g["highres"].create_dataset("mask_fine", data=np.zeros((40, 40), np.uint8)),
            r"highres/'?mask_fine'?: shape \(40, 40\), expected \(400, 400\)",
        ),
        (lambda g: g.create_group("extra"), r"unknown member\(s\) 'extra'"),
        (
            lambda g: g["lowres"].create_dataset("mask_x", data=np.zeros((40, 40), np.float64)),
            r"lowres/'mask_x': expected float32 gt_disp or a uint8",
        ),
        (lambda g: g.attrs.__setitem__("scale", 1e9), r"scale .* is not an integer in 1\.\.64"),
    ):
        path = tmp_path / "bad.h5"
        path.write_bytes(benchmark_h5.read_bytes())
        with h5py.File(path, "r+") as f:
            change(f["benchmark"])
        problems = validate(path)
        assert len(problems) == 1 and re.search(expected, problems[0]), problems
        with LightField(path) as lf, pytest.raises(InputError, match=r"bad\.h5.*/benchmark"):
            evaluate(lf, lf.gt("disparity"))
