"""The HCI 4D benchmark's evaluation protocol, by the toolkit's metric ids (docs/estimators.md,
"The benchmark protocol": every definition written out, reimplemented from it).

:func:`scores` scores one centre-view disparity estimate the way the benchmark's evaluation does:

- general metrics ``mse_100``, ``badpix_0010``/``0030``/``0070``, ``q_25_100``: at low
  resolution, or for the stratified scenes backgammon, dots and stripes against the high-resolution
  GT (``lfsynth.core.regions``) with the estimate brought to it as the toolkit does
  (:func:`toolkit_upsampled`);
- region metrics, where the masks exist: ``discontinuities_0070``, ``fine_fattening_0150`` and
  ``fine_thinning_0150`` at high resolution; ``bumpiness_planes_100_0050``,
  ``bumpiness_contin_surfaces_100_0050``, ``mae_planes`` and ``mae_contin_surfaces`` at low
  resolution;
- the stratified metrics of the scene's kind (backgammon fattening/thinning, pyramids' slanted and
  parallel bumpiness, dots' background MSE and missed dots, stripes' low texture, dark and bright
  stripes);
- ``runtime`` (s) and ``runtime_log`` (log10 of it) when the method states its runtime.

Every mask is cut by a border of 15 px at low resolution and of 15·scale px at high resolution
(missed dots excepted, as in the benchmark), and by valid GT. ``hci=True`` computes as the
toolkit's code does (docs/estimators.md, "The benchmark protocol"): the border alone, NaN and inf
as its arithmetic leaves them (NaN good and ±inf bad in BadPix-like counts, non-finite errors left
out of MSE, Q25, bumpiness and MAE), negative depths beyond infinity in MAE, backgammon's GT
columns, and no region metrics on the stratified scenes; by default every non-finite estimate is
a bad pixel (``lfsynth.analysis.measures``).
"""

from __future__ import annotations

import math

import numpy as np

from lfsynth.analysis import keys
from lfsynth.analysis import measures as m
from lfsynth.core.regions import RegionData, upsampled

BORDER = m.BORDER
#: The general metrics' BadPix thresholds (px), as ids ``badpix_0010`` …
GENERAL_THRESHOLDS = (0.01, 0.03, 0.07)
DISCONTINUITY_THRESHOLD = 0.07
FINE_THRESHOLD = 0.15
MISSED_DOT_THRESHOLD = 0.4
MISSED_DOT_PERCENT = 50
#: Dot sizes scored by the missed-dots metric: labels 1..8 of ``mask_dots_by_size``.
DOT_LABELS = range(1, 9)
#: Backgammon's extrapolated fore- and background: GT columns int(14·scale) and width-11 at the
#: evaluation's resolution.
FOREGROUND_COLUMN = 14
BACKGROUND_COLUMN_FROM_RIGHT = 11


metric_id = keys.metric_id  # the toolkit's ids are defined with lfsynth's keys


def percentage(flags: np.ndarray, mask: np.ndarray) -> float:
    """100 · (flags & mask).sum() / mask.sum(); NaN for an empty mask."""
    n = int(mask.sum())
    return float(100.0 * np.count_nonzero(flags & mask) / n) if n else math.nan


def depth_normals(depth: np.ndarray, sensor_over_focal: float) -> np.ndarray:
    """float64 [Y, X, 3] unit normals of a depth map (m), the benchmark's construction: points
    ``(c/(X-1)·0.5·s·z, r/(Y-1)·0.5·s·z, z)`` with ``s`` = sensor size / focal length, both
    derivatives by the kernel [[3, 10, 3], [0, 0, 0], [-3, -10, -3]] / 64 (a convolution along
    rows and its transpose along columns, wrapping at the image border), the normal their cross
    product (the toolkit's components are a fixed rotation of it: the same angles). NaN where a
    3×3 neighbourhood holds a NaN depth."""
    from scipy import ndimage

    Y, X = depth.shape
    z = depth.astype(np.float64)
    rows, cols = np.mgrid[0:Y, 0:X].astype(np.float64)
    points = (
        cols / max(X - 1, 1) * 0.5 * sensor_over_focal * z,
        rows / max(Y - 1, 1) * 0.5 * sensor_over_focal * z,
        z,
    )
    kernel = np.array([[3.0, 10.0, 3.0], [0.0, 0.0, 0.0], [-3.0, -10.0, -3.0]]) / 64.0
    along_rows = np.stack([ndimage.convolve(p, kernel, mode="wrap") for p in points], axis=-1)
    along_cols = np.stack([ndimage.convolve(p, kernel.T, mode="wrap") for p in points], axis=-1)
    normal = np.cross(along_rows, along_cols)
    with np.errstate(invalid="ignore", divide="ignore"):
        return normal / np.linalg.norm(normal, axis=-1, keepdims=True)


def toolkit_depth(disparity: np.ndarray, camera) -> np.ndarray:
    """Depth (m) of a disparity map by the benchmark's ``disp2depth``, in its order of
    operations and in the disparity's own precision (float32 stays float32):
    ``1 / (1000 · sensor_mm · d / q + 1/Zf)``, q = baseline_mm · focal_mm · max(W, H). Kept as it
    comes out: beyond infinity (d < −f_px·b/Zf) the depth is negative, at it infinite;
    :meth:`CameraGrid.depth_from_disparity` gives NaN there instead."""
    q = camera.baseline_m[0] * 1000.0 * camera.focal_length_mm * max(camera.resolution)
    d = np.asarray(disparity)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return 1.0 / (1000.0 * camera.sensor_size_mm * d / q + 1.0 / camera.focus_distance_m)


def surface_normals(disparity: np.ndarray, camera, hci: bool = False) -> np.ndarray:
    """float64 [Y, X, 3] :func:`depth_normals` of a disparity map's depth (sensor size / focal
    length from the camera model): depth by :meth:`CameraGrid.depth_from_disparity` (NaN beyond
    infinity), or (hci) by :func:`toolkit_depth`, whose negative depths beyond infinity have
    normals too, as in the toolkit."""
    ratio = max(camera.resolution) / camera.focal_length_px  # sensor size / focal length
    if hci:
        depth = toolkit_depth(disparity, camera)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = camera.depth_from_disparity(disparity.astype(np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        return depth_normals(depth, ratio)


def mae(est, gt, mask, camera, hci: bool = False) -> float:
    """Median angle (degrees) between the normals of the estimate's and the GT's depth
    (:func:`surface_normals`) over ``mask``. lfsynth: pixels whose GT normal is undefined are
    left out, an undefined estimate normal (a non-finite estimate, or one beyond infinity, in its
    3×3 neighbourhood) counts as 180°. hci: as the toolkit, depths beyond infinity keep their
    (negative) depth and normal, and pixels with a non-finite estimate or angle are left out."""
    n_gt = surface_normals(gt, camera, hci)
    with np.errstate(invalid="ignore"):
        angle = np.degrees(
            np.arccos(np.clip(np.sum(surface_normals(est, camera, hci) * n_gt, axis=-1), -1.0, 1.0))
        )
    if hci:
        values = angle[mask & np.isfinite(est) & np.isfinite(angle)]
    else:
        keep = mask & np.isfinite(n_gt[..., 0])
        values = np.where(np.isfinite(angle), angle, 180.0)[keep]
    return float(np.median(values)) if values.size else math.nan


def _signed(est, gt, hci: bool) -> np.ndarray:
    """gt - est, with a non-finite estimate as a value that trips every test (lfsynth) or as
    NaN / ∓inf as computed (hci: a NaN trips none, +inf fattens, -inf thins)."""
    diff = gt.astype(np.float64) - est.astype(np.float64)
    if hci:
        return diff
    return np.where(np.isfinite(est), diff, np.nan)


def fattening(est, gt, mask, threshold: float = FINE_THRESHOLD, hci: bool = False) -> float:
    """Percentage of ``mask`` with gt - est < -threshold (the estimate in front of the GT)."""
    return _off_by_more(est, gt, mask, threshold, hci, in_front=True)


def thinning(est, gt, mask, threshold: float = FINE_THRESHOLD, hci: bool = False) -> float:
    """Percentage of ``mask`` with gt - est > threshold (the estimate behind the GT)."""
    return _off_by_more(est, gt, mask, threshold, hci, in_front=False)


def _off_by_more(est, gt, mask, threshold: float, hci: bool, in_front: bool) -> float:
    """Percentage of ``mask`` where the estimate lies more than ``threshold`` in front of the GT
    (``in_front``) or behind it; a non-finite estimate counts as :func:`_signed` says."""
    diff = _signed(est, gt, hci)
    with np.errstate(invalid="ignore"):
        flags = diff < -threshold if in_front else diff > threshold
    if not hci:
        flags |= np.isnan(diff)
    return percentage(flags, mask)


def closer_than_half(est, gt, other, mask, towards_larger: bool, hci: bool = False) -> float:
    """Percentage of ``mask`` where the estimate passes the halfway point between the GT and
    ``other`` (the extrapolated fore- or background): est > (gt + other)/2 for fattening
    (``towards_larger``), est < (gt + other)/2 for thinning. Non-finite estimates: NaN never
    passes (hci), every one passes (lfsynth)."""
    half = 0.5 * (np.asarray(other, np.float64) + gt.astype(np.float64))
    with np.errstate(invalid="ignore"):
        flags = est > half if towards_larger else est < half
    if not hci:
        flags |= ~np.isfinite(est)
    return percentage(flags, mask)


def missed_dots(est, gt, boxes: np.ndarray, dots_by_size: np.ndarray, hci: bool = False) -> float:
    """Percentage of dots missed: for every box (non-zero label of ``boxes``) and every dot size
    present (labels 1..8 of ``dots_by_size``; hci: labels 1..n for the n present, as the toolkit
    takes them), the dot is missed when BadPix(0.4) over its pixels is >= 50 %, or when it has no
    pixels; no border."""
    box_ids = [int(b) for b in np.unique(boxes) if b != 0]
    sizes = [int(d) for d in np.unique(dots_by_size) if d in DOT_LABELS]
    if hci:  # the toolkit counts the labels present and takes them to be 1..n
        sizes = list(range(1, len(sizes) + 1))
    total = len(box_ids) * len(sizes)
    if not total:
        return math.nan
    # every dot's pixel count and bad-pixel count in one pass (BadPix(0.4) as metrics.badpix)
    on_dot = (boxes > 0) & np.isin(dots_by_size, sizes)
    bad = np.nan_to_num(m.abs_error(est[on_dot], gt[on_dot], hci), nan=0.0) > MISSED_DOT_THRESHOLD
    key = boxes[on_dot].astype(np.int64) * 256 + dots_by_size[on_dot]
    pixels = np.bincount(key, minlength=256 * (max(box_ids) + 1))
    bads = np.bincount(key, weights=bad, minlength=len(pixels))
    missed = 0
    for box in box_ids:
        for size in sizes:
            n = pixels[box * 256 + size]
            missed += n == 0 or 100.0 * bads[box * 256 + size] / n >= MISSED_DOT_PERCENT
    return float(100.0 * missed / total)


def toolkit_upsampled(est: np.ndarray, scale: int) -> np.ndarray:
    """[Y, X] -> [scale·Y, scale·X] as the toolkit brings an estimate to its high-resolution GT:
    ``scipy.ndimage.zoom(est, scale, order=0)``, which maps output index o to input index
    round(o · (Y − 1)/(scale·Y − 1)) (the corners aligned, not each pixel repeated over its
    block: at 512 px and scale 10 the first and last pixel of each row cover 6 columns, eight
    others 11). A pixel's value lands up to 0.45 px away from the pixel's own area."""
    from scipy import ndimage

    return ndimage.zoom(np.asarray(est), scale, order=0) if scale > 1 else np.asarray(est)


class _Levels:
    """The GT, estimate and evaluation mask at low and high resolution: the estimate brought to
    high resolution as the toolkit does it (:func:`toolkit_upsampled`); the mask is the border
    and valid GT (lfsynth), or the border alone (hci: the toolkit has no validity mask, and a
    NaN GT counts as its arithmetic makes it)."""

    def __init__(self, est, gt, valid, regions: RegionData | None, border: int, hci: bool):
        self.regions = regions
        low_base = m.border_mask(gt.shape, border)
        self.low = (est, gt, low_base if hci else low_base & valid & np.isfinite(gt))
        self.high = None
        if regions is not None and "gt_disp" in regions.highres:
            s = regions.scale
            gt_high = regions.highres["gt_disp"]
            base = m.border_mask(gt_high.shape, border * s)
            if not hci:
                base &= upsampled(valid, s) & np.isfinite(gt_high)
            self.high = (toolkit_upsampled(est, s), gt_high, base)

    def at(self, highres: bool):
        """(est, gt, base mask, resolution name): high resolution where asked and available."""
        if highres and self.high is not None:
            return (*self.high, "highres")
        return (*self.low, "lowres")

    def mask(self, name: str, highres: bool) -> np.ndarray | None:
        if self.regions is None:
            return None
        return self.regions.mask(name, highres and self.high is not None)


def scores(
    est: np.ndarray,
    gt: np.ndarray,
    valid: np.ndarray,
    camera,
    regions: RegionData | None = None,
    *,
    runtime: float | None = None,
    hci: bool = False,
    border: int = BORDER,
) -> dict:
    """The benchmark's metrics of a centre-view estimate (float [Y, X], px) against the
    low-resolution GT ``gt`` (float [Y, X]) and ``valid`` (bool [Y, X]), with the light field's
    ``regions`` (high-resolution GT and masks; None: general metrics at low resolution only).

    Returns ``{"<toolkit id>": value, …, "resolution": {"<id>": "lowres"|"highres"}}``; a metric
    whose masks are missing is left out, one whose mask is empty inside the border is NaN.
    """
    levels = _Levels(np.asarray(est), gt, valid, regions, border, hci)
    table = _Table()
    _general(table, levels, regions, hci)
    stratified = _STRATIFIED.get(regions.stratified if regions is not None else "")
    if not (hci and stratified is not None):  # the toolkit scores them on its other scenes only
        _region_metrics(table, levels, camera, hci)
    if stratified is not None:
        stratified(table, levels, regions, hci)
    out = table.values
    if runtime is not None:
        out[keys.RUNTIME] = float(runtime)
        out[keys.RUNTIME_LOG] = float(math.log10(runtime)) if runtime > 0 else math.nan
    out["resolution"] = table.where
    return out


class _Table:
    """The scores by toolkit id and the resolution each was computed at."""

    def __init__(self):
        self.values: dict = {}
        self.where: dict[str, str] = {}

    def put(self, key: str, value: float, resolution: str) -> None:
        self.values[key], self.where[key] = value, resolution


def _general(table: _Table, levels: _Levels, regions: RegionData | None, hci: bool) -> None:
    """MSE, BadPix and Q25 on the whole evaluation mask (at high resolution for the stratified
    scenes that the benchmark scores so)."""
    general_high = regions is not None and regions.general_highres
    e, g, base, res = levels.at(general_high)
    table.put(keys.HCI_MSE, m.mse100(e, g, base, hci), res)
    for t in GENERAL_THRESHOLDS:
        table.put(metric_id("badpix", t), m.badpix(e, g, base, t, hci), res)
    table.put(keys.HCI_Q25, m.q25(e, g, base, hci), res)


def _region_metrics(table: _Table, levels: _Levels, camera, hci: bool) -> None:
    """Discontinuities and fine fattening/thinning at high resolution; bumpiness and MAE on
    planes and smooth surfaces at low resolution; each where its mask exists."""
    e, g, base, res = levels.at(True)
    for name, key, fn in (
        (
            "discontinuities",
            metric_id("discontinuities", DISCONTINUITY_THRESHOLD),
            lambda msk: m.badpix(e, g, msk, DISCONTINUITY_THRESHOLD, hci),
        ),
        (
            "fine_surrounding",
            metric_id("fine_fattening", FINE_THRESHOLD),
            lambda msk: fattening(e, g, msk, FINE_THRESHOLD, hci),
        ),
        (
            "fine",
            metric_id("fine_thinning", FINE_THRESHOLD),
            lambda msk: thinning(e, g, msk, FINE_THRESHOLD, hci),
        ),
    ):
        mask = levels.mask(name, True)
        if mask is not None:
            table.put(key, fn(mask & base), res)

    e, g, base, res = levels.at(False)
    for name, suffix in (("planes", "planes"), ("smooth_surfaces", "contin_surfaces")):
        mask = levels.mask(name, False)
        if mask is not None:
            table.put(f"bumpiness_{suffix}_100_0050", m.bumpiness(e, g, mask & base, hci=hci), res)
            table.put(f"mae_{suffix}", mae(e, g, mask & base, camera, hci), res)


def _backgammon(table: _Table, levels: _Levels, regions: RegionData, hci: bool) -> None:
    """Backgammon's fattening and thinning against the extrapolated fore- and background: the GT's
    columns ⌊14·s⌋ and width − 11 (each row its own), as the toolkit reads them, or (lfsynth
    mode) the file's ``foreground_disparity`` / ``background_disparity`` where stated."""
    e, g, base, res = levels.at(True)
    width = g.shape[1]
    s = regions.scale if res == "highres" else 1
    fg = g[:, int(FOREGROUND_COLUMN * s)][:, None]
    bg = g[:, width - BACKGROUND_COLUMN_FROM_RIGHT][:, None]
    if not hci:  # lfsynth: the file's own fore- and background where it states them
        if math.isfinite(regions.foreground_disparity):
            fg = regions.foreground_disparity
        if math.isfinite(regions.background_disparity):
            bg = regions.background_disparity
    for name, key, other, larger in (
        ("foreground_fattening", "backgammon_fattening_0070", fg, True),
        ("foreground_thinning", "backgammon_thinning_0070", bg, False),
    ):
        mask = levels.mask(name, True)
        if mask is not None:
            table.put(key, closer_than_half(e, g, other, mask & base, larger, hci), res)


def _pyramids(table: _Table, levels: _Levels, regions: RegionData, hci: bool) -> None:
    """Pyramids' bumpiness on the slanted objects and on the parallel plane."""
    e, g, base, res = levels.at(False)
    objects = [levels.mask(n, False) for n in ("sphere_in", "sphere_out", "pyramids")]
    objects = [o for o in objects if o is not None]
    if objects:
        table.put(
            "bumpiness_slanted_100_0050",
            m.bumpiness(e, g, np.logical_or.reduce(objects) & base, hci=hci),
            res,
        )
    plane = levels.mask("plane", False)
    if plane is not None:
        table.put("bumpiness_parallel_100_0050", m.bumpiness(e, g, plane & base, hci=hci), res)


def _dots(table: _Table, levels: _Levels, regions: RegionData, hci: bool) -> None:
    """Dots' background MSE and missed dots."""
    e, g, base, res = levels.at(True)
    background = levels.mask("background", True)
    if background is not None:
        table.put("background_mse_100", m.mse100(e, g, background & base, hci), res)
    boxes, dots = levels.mask("boxes", True), levels.mask("dots_by_size", True)
    if boxes is not None and dots is not None:
        table.put("missed_dots_50_0400", missed_dots(e, g, boxes, dots, hci), res)


def _stripes(table: _Table, levels: _Levels, regions: RegionData, hci: bool) -> None:
    """Stripes' BadPix(0.07) on low texture, dark and bright stripes."""
    e, g, base, res = levels.at(True)
    for name, key in (
        ("low_texture", "low_texture_0070"),
        ("high_contrast", "dark_stripes_0070"),
        ("low_contrast", "bright_stripes_0070"),
    ):
        mask = levels.mask(name, True)
        if mask is not None:
            table.put(key, m.badpix(e, g, mask & base, 0.07, hci), res)


#: The stratified scenes' own metrics, by ``RegionData.stratified``.
_STRATIFIED = {
    "backgammon": _backgammon,
    "pyramids": _pyramids,
    "dots": _dots,
    "stripes": _stripes,
}
