"""Focused plenoptic (2.0, Raytrix) raws: all-in-focus views without pixel-wise depth.

The calibration file and its frame are :mod:`lfsynth.capture.raytrix_calibration`; the lens grid
is re-fitted on the raw (:mod:`lfsynth.capture.lens_grid`); the micro-images' orientation, each
lens's patch size and the lens types come from the raw (:mod:`lfsynth.capture.raytrix_depth`).

Rendering (after Lumsdaine & Georgiev's patch rendering): a micro-lens images the main lens's
virtual image at virtual depth ν demagnified by 1/ν, upright (Galilean) or inverted
(Keplerian), so a patch of ``P = D/ν`` pixels from each micro-image (flipped where inverted),
scaled to the output's lens spacing and laid side by side, tiles the virtual image. Views come
from patches displaced inside the micro-images. Each lens type renders its own image from its
sub-lattice (each output pixel from the type's three nearest lenses); the type images are
aligned by normalised cross-correlation on the centre view (sub-pixel) and merged, each weighted
where the lens's virtual depth lies in that type's focal range.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from lfsynth.capture.raytrix_calibration import (
    LensType,
    RaytrixCalibration,
    read_calibration,
)  # noqa: F401 - the calibration API, re-exported
from lfsynth.core.errors import InputError


@dataclass
class Rendering:
    """All-in-focus views of a focused plenoptic raw.

    Attributes:
        views: float32 [V, H, Y, X, C] (V = H = ``views``), upright as the raw.
        patch_size: float64 [K] patch size per lens (px); virtual depth = D / patch_size.
        measured: bool [K] lenses whose patch size was measured (the rest filled from neighbours).
        centres: float64 [K, 2] lens centres (x, y); types: int64 [K].
        virtual_depth_map: float32 [Y, X] virtual depth of the lens each output pixel comes from.
        shifts: per type the (dx, dy) cross-correlation shift applied before merging (px).
        scale: raw pixels per output pixel at the lens plane.
        types_from: "raw" (the lens types were identified in the image), or "calibration".
        type_evidence: what the type identification measured.
        orientation: whether the micro-images are inverted or upright, and the evidence.
    """

    views: np.ndarray
    patch_size: np.ndarray
    measured: np.ndarray
    centres: np.ndarray
    types: np.ndarray
    virtual_depth_map: np.ndarray
    shifts: list
    scale: float
    types_from: str = "calibration"
    type_evidence: dict | None = None
    orientation: dict | None = None


#: Default output scale: raw pixels per output pixel (a total-focus image a third of the raw's size).
DEFAULT_SCALE = 3.0


def _blur_level(scale: float) -> float:
    """Anti-alias σ (raw px, rounded to 0.4 px so few copies are kept) for sampling at
    ``scale`` raw pixels per output pixel."""
    return round(2.5 * 0.5 * math.sqrt(max(scale**2 - 1.0, 0.0))) / 2.5


def _prefiltered(gray_or_rgb: np.ndarray, sigma: float) -> np.ndarray:
    import cv2

    return gray_or_rgb if sigma < 0.05 else cv2.GaussianBlur(gray_or_rgb, (0, 0), sigma)


class _Sampler:
    """Output pixel → raw position for a lens, patch size and patch offset; patches flipped
    (``sign`` +1) where the micro-images are inverted against the raw's upright layout."""

    def __init__(
        self,
        centres: np.ndarray,
        lens_px: float,
        diameter: float,
        shape_yx: tuple,
        out_shape: tuple,
        sign: int = 1,
    ):
        self.centres, self.lens_px, self.sign = centres, lens_px, sign
        H, W = shape_yx
        Y, X = out_shape
        self.positions = (centres - [(W - 1) / 2.0, (H - 1) / 2.0]) * (lens_px / diameter) + [
            (X - 1) / 2.0,
            (Y - 1) / 2.0,
        ]  # lens centres in output px
        ys, xs = np.mgrid[0:Y, 0:X]
        self.pixels = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)

    def raw_xy(self, lens: np.ndarray, patch: np.ndarray, offset, pixels: np.ndarray) -> np.ndarray:
        return (
            self.centres[lens]
            + np.asarray(offset)
            - self.sign * (pixels - self.positions[lens]) * (patch / self.lens_px)[:, None]
        )


def _sample(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    from scipy.ndimage import map_coordinates

    if image.ndim == 2:
        return map_coordinates(image, [xy[:, 1], xy[:, 0]], order=1, mode="nearest")
    return np.stack(
        [
            map_coordinates(image[..., k], [xy[:, 1], xy[:, 0]], order=1, mode="nearest")
            for k in range(image.shape[2])
        ],
        -1,
    )


def ncc_shift(
    reference: np.ndarray, image: np.ndarray, search: int = 2, min_peak: float = 0.9
) -> tuple[float, float]:
    """Sub-pixel shift (dx, dy) that maps ``image`` onto ``reference``: the peak of their
    normalised cross-correlation over ±``search`` px, refined by a parabola through its
    neighbours; (0, 0) unless the peak is above ``min_peak`` and inside the search window."""
    import cv2

    s = search
    template = np.ascontiguousarray(reference[s:-s, s:-s], np.float32)
    scores = cv2.matchTemplate(
        np.ascontiguousarray(image, np.float32), template, cv2.TM_CCOEFF_NORMED
    )  # [2s+1, 2s+1]
    iy, ix = np.unravel_index(np.argmax(scores), scores.shape)
    if scores[iy, ix] < min_peak or not (0 < ix < 2 * s and 0 < iy < 2 * s):
        return 0.0, 0.0

    def vertex(a, b, c):
        denominator = a - 2 * b + c
        return 0.0 if denominator == 0 else 0.5 * (a - c) / denominator

    dx = ix - s + vertex(scores[iy, ix - 1], scores[iy, ix], scores[iy, ix + 1])
    dy = iy - s + vertex(scores[iy - 1, ix], scores[iy, ix], scores[iy + 1, ix])
    return float(dx), float(dy)


def usable_radius(calib: RaytrixCalibration) -> float:
    """Radius (px) of the part of a micro-image that holds image: half the pitch less the
    calibration's lens border and one pixel of interpolation."""
    return calib.diameter_px / 2.0 - calib.lens_border_px - 1.0


def default_patch_range(calib: RaytrixCalibration) -> tuple[int, int]:
    """Smallest and largest patch size (px): ``D / max depth`` … ``D / min depth`` of the lens
    types, at least 2 and at most what two neighbouring micro-images can still be compared over
    (a 2 px window half-way between them)."""
    D = calib.diameter_px
    lo = int(math.ceil(D / max(t.depth_max for t in calib.types)))
    hi = int(math.floor(D / min(t.depth_min for t in calib.types)))
    return max(lo, 2), min(hi, int(math.floor(2 * (usable_radius(calib) - 2))))


def render(
    image: np.ndarray,
    calib: RaytrixCalibration,
    *,
    views: int = 3,
    view_step_px: float = 1.0,
    scale: float = DEFAULT_SCALE,
    patch_range: tuple[float, float] | None = None,
    patch_step: float = 0.5,
    identify_types: bool = True,
    on_view=None,
) -> Rendering:
    """All-in-focus views of a focused plenoptic raw ``image`` (float [H, W] or [H, W, C], upright
    as cameras store it: the main lens's inversion undone, micro-images inverted).

    Args:
        views: views per axis (odd); view ``(v, h)`` takes its patches displaced by
            ``((c - h)·step, (c - v)·step)`` px inside the micro-images, which orders the views
            like lfsynth's camera grid (``h`` to the right, ``v`` down).
        scale: raw pixels per output pixel (default 3: a total-focus image a third of the raw).
        patch_range: smallest and largest patch size (px); default :func:`default_patch_range`.
        patch_step: spacing of the candidate patch sizes (px).
        identify_types: tell the lens types apart in the raw (:mod:`lfsynth.capture.raytrix_depth`)
            instead of trusting the calibration's lattice classes (a crop's are unknown).
    """
    from scipy.spatial import cKDTree

    from lfsynth.capture.raytrix_depth import estimate_patch_sizes, micro_image_orientation
    from lfsynth.capture.raytrix_depth import identify_types as identify

    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[..., None]
    H, W, C = img.shape
    D = calib.diameter_px
    if not (math.isfinite(scale) and 0.5 <= scale <= D / 2):
        raise ValueError(
            f"output scale {scale:g} raw px per output px is outside 0.5..{D / 2:g} (half the micro-lens pitch)"
        )
    centres, lattice, types = calib.lenses(H, W)
    if len(centres) < 20:
        raise ValueError(
            f"only {len(centres)} micro-images of the calibration lie on the {W}x{H} raw: calibration and image do not match"
        )
    p_min, p_max = patch_range or default_patch_range(calib)
    if not 2 <= p_min <= p_max:
        raise ValueError(
            f"no patch size fits: the lens types' depth ranges give {p_min}..{p_max} px for {D:g} px micro-lenses"
        )
    candidates = np.arange(p_min, p_max + 1e-9, patch_step)
    gray = img.mean(axis=2)
    sign, orientation = micro_image_orientation(
        gray, centres, lattice, calib.basis(), candidates, usable_radius(calib)
    )
    patch, measured = estimate_patch_sizes(
        gray, centres, lattice, calib.basis(), candidates, usable_radius(calib), sign
    )
    types_from, evidence = "calibration", None
    if identify_types and len(calib.types) == 3:
        classes, evidence = identify(
            gray,
            centres,
            lattice,
            D / patch,
            measured,
            [(t.depth_min, t.depth_max) for t in calib.types],
            0.3 * D,
        )
        if classes is not None:
            types = np.zeros(len(lattice), np.int64)
            key = np.mod(lattice[:, 0] - lattice[:, 1], 3)
            for t, c in enumerate(classes):
                types[key == c] = t
            types_from = "raw"
    lens_px = D / scale
    out_shape = (int(round(H / scale)), int(round(W / scale)))
    sampler = _Sampler(centres, lens_px, D, (H, W), out_shape, sign)
    sizes = sorted(set(np.round(patch * 2) / 2))  # prefilter levels by half-pixel patch size
    levels = {P: _blur_level(P / lens_px) for P in sizes}
    blurred = {
        sigma: _prefiltered(img if C > 1 else img[..., 0], sigma)
        for sigma in sorted(set(levels.values()))
    }
    prefiltered = [blurred[levels[P]] for P in sizes]
    level_of = np.searchsorted(np.array(sizes), np.round(patch * 2) / 2)
    reach = usable_radius(calib)
    per_type = [
        _type_weights(sampler, np.flatnonzero(types == t), lens_type, D / patch, lens_px)
        for t, lens_type in enumerate(calib.types)
        if np.any(types == t)
    ]
    n, c = views, (views - 1) / 2
    out = np.zeros((n, n, *out_shape, C), np.float32)
    shifts = None  # the lens types' alignment, measured on the centre view and kept for all
    for v, h in [(int(c), int(c))] + [
        (v, h) for v in range(n) for h in range(n) if (v, h) != (int(c), int(c))
    ]:
        # a patch displaced by +o sees the main-lens aperture at -o: view h (camera to the right) takes -o
        offset = ((c - h) * view_step_px, (c - v) * view_step_px)
        parts = [
            _type_image(
                sampler, lens, weight, patch, level_of, prefiltered, offset, out_shape, C, reach
            )
            for lens, weight in per_type
        ]
        out[v, h], shifts = _merge_types([p[0] for p in parts], [p[1] for p in parts], shifts)
        if on_view is not None:
            on_view(v, h)
    _, owner = cKDTree(sampler.positions).query(sampler.pixels, workers=-1)
    depth_map = (D / patch)[owner].reshape(out_shape).astype(np.float32)
    orientation["micro_images"] = "inverted (Keplerian)" if sign > 0 else "upright (Galilean)"
    return Rendering(
        out,
        patch,
        measured,
        centres,
        types,
        depth_map,
        shifts,
        float(scale),
        types_from,
        evidence,
        orientation,
    )


def _type_weights(
    sampler: _Sampler,
    members: np.ndarray,
    lens_type: LensType,
    depth_of_lens: np.ndarray,
    spacing: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The three lenses of one type nearest each output pixel (int64 [N, 3]) and their weights
    (float64 [N, 3]): a Gaussian of the distance (0.6 lens spacings), ten times lower where the
    lens's virtual depth lies outside the type's focal range."""
    from scipy.spatial import cKDTree

    dist, nearest = cKDTree(sampler.positions[members]).query(sampler.pixels, k=3, workers=-1)
    lens = members[nearest]
    in_range = (depth_of_lens[lens] >= lens_type.depth_min) & (
        depth_of_lens[lens] <= lens_type.depth_max
    )
    return lens, np.exp(-((dist / (0.6 * spacing)) ** 2)) * np.where(in_range, 1.0, 0.1)


def _type_image(
    sampler: _Sampler,
    lens: np.ndarray,
    weight: np.ndarray,
    patch: np.ndarray,
    level_of: np.ndarray,
    prefiltered: list,
    offset,
    out_shape: tuple,
    channels: int,
    reach: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One lens type's image of a view (float32 [Y, X, C]) and its weight (float32 [Y, X]): each
    output pixel the weighted mean of its three nearest lenses' patches, displaced by ``offset``;
    a lens counts only where its sample lies within ``reach`` px of its centre."""
    acc = np.zeros((len(sampler.pixels), channels))
    total = np.zeros(len(sampler.pixels))
    for k in range(3):
        lk = lens[:, k]
        xy = sampler.raw_xy(lk, patch[lk], offset, sampler.pixels)
        inside = np.linalg.norm(xy - sampler.centres[lk], axis=1) <= reach
        w = weight[:, k] * inside
        values = np.zeros((len(lk), channels))
        for level in np.unique(level_of[lk]):
            sel = level_of[lk] == level
            values[sel] = _sample(prefiltered[level], xy[sel]).reshape(sel.sum(), channels)
        acc += w[:, None] * values
        total += w
    image = (
        (acc / np.maximum(total, 1e-12)[:, None]).reshape(*out_shape, channels).astype(np.float32)
    )
    return image, total.reshape(out_shape).astype(np.float32)


def _merge_types(
    images: list[np.ndarray], weights: list[np.ndarray], shifts: list | None = None
) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """The lens types' images aligned to the first (by normalised cross-correlation, or by the
    given ``shifts``) and merged by their weights: float32 [Y, X, C] and the (dx, dy) shift
    applied to each type."""
    import cv2

    Y, X, C = images[0].shape
    reference = images[0].mean(axis=2)
    merged = images[0] * weights[0][..., None]
    total = weights[0].copy()
    measured = [(0.0, 0.0)]
    for i, (image, weight) in enumerate(zip(images[1:], weights[1:]), 1):
        dx, dy = ncc_shift(reference, image.mean(axis=2)) if shifts is None else shifts[i]
        M = np.float32([[1, 0, -dx], [0, 1, -dy]])
        image = cv2.warpAffine(
            image, M, (X, Y), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).reshape(Y, X, C)
        weight = cv2.warpAffine(
            weight, M, (X, Y), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        merged += image * weight[..., None]
        total += weight
        measured.append((float(dx), float(dy)))
    return merged / np.maximum(total, 1e-12)[..., None], measured


def read_raytrix_image(path: str | os.PathLike, bayer: str | None = None) -> np.ndarray:
    """float32 [H, W, C] in [0, 1] from an 8/16-bit (or float, taken as 0–1) grey or RGB PNG/TIFF
    raw (RGBA: the alpha is dropped); a one-channel Bayer mosaic is demosaiced with ``bayer``
    (``rggb``, ``bggr``, ``grbg``, ``gbrg``). The header's size is checked against
    :data:`lfsynth.core.limits.MAX_PIXELS` before decoding (:func:`lfsynth.core.images.read_image`).

    Raises:
        InputError: unreadable or too large, not 1, 3 or 4 channels, a Bayer pattern for a
            colour image, non-finite float values.
    """
    from lfsynth.capture.lytro import BAYER_CODES, demosaic
    from lfsynth.core.images import read_image

    path = os.fspath(path)
    image = read_image(path)
    if image.ndim == 2:
        image = image[..., None]
    if image.shape[2] == 4:
        image = image[..., :3]
    if image.shape[2] not in (1, 3):
        raise InputError(path, f"a raw image has 1 or 3 channels (or RGBA), got {image.shape[2]}")
    if np.issubdtype(image.dtype, np.integer):
        image = image.astype(np.float32) / np.float32(np.iinfo(image.dtype).max)
    image = image.astype(np.float32, copy=False)
    if not np.isfinite(image).all():
        raise InputError(path, "the raw holds non-finite values (NaN or infinity)")
    if bayer not in (None, "none"):
        if bayer not in BAYER_CODES:
            raise InputError(
                path, f"unknown Bayer pattern {bayer!r} ({', '.join(BAYER_CODES)} or none)"
            )
        if image.shape[2] != 1:
            raise InputError(
                path,
                f"a Bayer mosaic has one channel; this raw has {image.shape[2]} (drop --bayer for a demosaiced raw)",
            )
        image = demosaic(image[..., 0], bayer)
    return image


def devignetted(image: np.ndarray, white: np.ndarray, where: str) -> np.ndarray:
    """``image`` divided by a white image of the same camera (float [H, W, C] or [H, W, 1]),
    normalised to its 99th percentile; pixels the white image leaves darker than 5% of that
    (between micro-images) become 0."""
    if white.shape[:2] != image.shape[:2]:
        raise InputError(
            where,
            f"the white image is {white.shape[1]}x{white.shape[0]}, the raw {image.shape[1]}x{image.shape[0]}",
        )
    level = white.mean(axis=2, keepdims=True) if white.shape[2] != image.shape[2] else white
    level = level / max(float(np.percentile(level, 99)), 1e-6)
    lit = level > 0.05
    return np.where(lit, image / np.where(lit, level, 1.0), 0.0).astype(np.float32)


#: Ring scores below this mean the raw's micro-images are not where the calibration's pitch puts them.
MIN_GRID_SCORE = 0.25


def fit_calibration(
    gray: np.ndarray, calib: RaytrixCalibration, where: str
) -> tuple[RaytrixCalibration, dict]:
    """The calibration with its lattice re-fitted on ``gray`` float [H, W] (the raw, or its
    white image; :func:`lfsynth.capture.lens_grid.fit_lattice`) and what the fit found.

    Raises:
        InputError: the fit finds no micro-image ring (score below :data:`MIN_GRID_SCORE`).
    """
    from lfsynth.capture.lens_grid import fit_lattice

    H, W = gray.shape
    try:
        fit = fit_lattice(
            gray, calib.origin(H, W), calib.basis(), ring_radius=calib.diameter_px / 2
        )
    except ValueError as exc:
        raise InputError(where, str(exc)) from None
    report = fit.to_dict()
    if fit.score < MIN_GRID_SCORE:
        raise InputError(
            where,
            f"no micro-images where the calibration's {calib.diameter_px:g} px lattice puts them (ring score {fit.score:.2f} < {MIN_GRID_SCORE}): calibration and raw do not match",
        )
    distance = float(np.hypot(*fit.shift_px))
    report["shift_from_calibration_px"] = round(distance, 3)
    if distance > 0.25 * calib.diameter_px:
        report["warning"] = (
            f"the micro-images lie {distance:.1f} px from where the calibration's offset puts them "
            f"({100 * distance / calib.diameter_px:.0f}% of a lens): a crop of the sensor, or an offset written with y down"
        )
    return calib.with_lattice(fit.origin_xy, fit.basis, H, W), report


def ingest_raytrix(
    raw_path: str,
    calib_path: str,
    out: str,
    *,
    views: int = 3,
    view_step_px: float = 1.0,
    scale: float = DEFAULT_SCALE,
    white_path: str | None = None,
    bayer: str | None = None,
    fit_grid: bool = True,
    overwrite: bool = False,
    on_view=None,
) -> tuple[str, dict]:
    """Render all-in-focus views of a focused plenoptic raw into the lfsynth light field ``out``;
    returns (path, provenance). Steps: read (demosaic with ``bayer``), devignette by a white
    image when given, re-fit the lens grid on the white image or the raw (``fit_grid``), decide
    micro-image orientation and lens types from the raw, choose patch sizes, render. Besides the
    views: ``/capture/virtual_depth`` float32 [Y, X] (virtual depth of the lens each output pixel
    comes from) and ``/capture/lenses`` float64 [K, 5] (x, y, type, patch size px, measured)."""
    from lfsynth.core.camera import CameraGrid
    from lfsynth.core.color import srgb_from_linear
    from lfsynth.core.job import LightFieldJob

    inputs = [raw_path, calib_path] + ([white_path] if white_path else [])
    job = LightFieldJob(out, inputs=inputs, overwrite=overwrite, command="capture raytrix")
    with job.timed("read"):
        given = read_calibration(calib_path)
        image = read_raytrix_image(raw_path, bayer)
        white = read_raytrix_image(white_path, bayer) if white_path else None
    check_views(given, views, view_step_px, calib_path)
    if not (math.isfinite(scale) and 0.5 <= scale <= given.diameter_px / 2):
        raise InputError(
            "--scale",
            f"{scale:g}: raw pixels per output pixel between 0.5 and half the micro-lens pitch ({given.diameter_px / 2:g}) expected",
        )
    if white is not None:
        image = devignetted(image, white, white_path)
    calib, grid = given, None
    if fit_grid:
        with job.timed("grid fit"):
            calib, grid = fit_calibration(
                (white if white is not None else image).mean(axis=2), given, white_path or raw_path
            )
    try:
        with job.timed("render"):
            result = render(
                image, calib, views=views, view_step_px=view_step_px, scale=scale, on_view=on_view
            )
    except ValueError as exc:
        raise InputError(raw_path, str(exc)) from None
    n, _, Y, X, C = result.views.shape
    # views are perspective shifts inside the micro-images; no metric calibration is implied
    camera = CameraGrid(
        grid=(n, n),
        resolution=(Y, X),
        baseline_m=(1e-3, 1e-3),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=math.inf,
    )
    edges = np.arange(math.floor(result.patch_size.min()), math.ceil(result.patch_size.max()) + 1.0)
    counts, _ = np.histogram(result.patch_size, bins=edges if len(edges) > 1 else 1)
    provenance = {
        "format": "raytrix",
        "source": os.path.abspath(raw_path),
        "calibration_file": os.path.abspath(calib_path),
        "calibration": given.to_dict(),
        "calibration_used": calib.to_dict(),
        "white_image": os.path.abspath(white_path) if white_path else None,
        "bayer": bayer or "none",
        "lens_grid": grid if grid is not None else "as calibrated (not fitted)",
        "micro_images": result.orientation,
        "lens_types": {
            "from": result.types_from,
            "evidence": result.type_evidence,
            "counts": np.bincount(result.types, minlength=len(calib.types)).tolist(),
        },
        "views": {"patch_offsets_px": [((n - 1) / 2 - i) * view_step_px for i in range(n)]},
        "scale_raw_px_per_output_px": result.scale,
        "patch_sizes": {
            "histogram_px": {f"{lo:g}-{lo + 1:g}": int(k) for lo, k in zip(edges[:-1], counts)},
            "measured_share": round(float(result.measured.mean()), 4),
            "median_px": round(float(np.median(result.patch_size)), 3),
        },
        "type_shifts_px": result.shifts,
        "camera": "nominal (not a metric calibration)",
    }
    job.provenance.update(provenance)
    with job.writer(
        camera,
        source="raytrix",
        scene=os.path.splitext(os.path.basename(raw_path))[0],
        category="capture",
        channels=3,
        linear_dtype=np.float16,
    ) as writer:
        for v, h in writer.pending():
            view = result.views[v, h]
            view = np.repeat(view, 3, axis=2) if C == 1 else view
            writer.write_view(v, h, srgb_from_linear(view), linear=view)
        writer.write_extra("capture/virtual_depth", result.virtual_depth_map)
        writer.write_extra(
            "capture/lenses",
            np.column_stack([result.centres, result.types, result.patch_size, result.measured]),
        )
    return job.out, provenance


def check_views(
    calib: RaytrixCalibration, views: int, view_step_px: float, where: str = "--views"
) -> None:
    """InputError unless ``views`` per axis (odd) displaced by ``view_step_px`` keep every patch
    inside its micro-image: the outermost displacement ``(views - 1)/2 · step`` must stay below
    :func:`usable_radius`."""
    if not (isinstance(views, (int, np.integer)) and views >= 1 and views % 2 == 1):
        raise InputError("--views", f"{views}: expected an odd number of views per axis")
    if not (math.isfinite(view_step_px) and view_step_px > 0):
        raise InputError(
            "--view-step-px", f"{view_step_px}: expected a positive number of micro-image pixels"
        )
    reach = (views - 1) / 2 * view_step_px
    radius = usable_radius(calib)
    if reach >= radius:
        most = 2 * int(math.floor((radius - 1e-9) / view_step_px)) + 1
        raise InputError(
            "--views",
            f"{views} views of {view_step_px:g} px steps reach {reach:g} px from the micro-image centre, beyond its usable radius "
            f"({radius:g} px): at most {max(most, 1)} views per axis fit",
        )
