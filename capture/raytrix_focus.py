"""All-in-focus views of a focused plenoptic (2.0, Raytrix) raw, without pixel-wise depth.

The calibration file and its frame are :mod:`lfsynth.capture.raytrix_calibration`; the
micro-images' orientation, each lens's patch size and the lens types come from the raw
(:mod:`lfsynth.capture.raytrix_depth`).

After Lumsdaine & Georgiev's patch rendering: a micro-lens images the main lens's virtual image
at virtual depth ν demagnified by 1/ν, upright (Galilean) or inverted (Keplerian), so a patch of
``P = D/ν`` pixels from each micro-image (flipped where inverted), scaled to the output's lens
spacing and laid side by side, tiles the virtual image. Views come from patches displaced inside
the micro-images. Each lens type makes its own image from its sub-lattice (each output pixel
from the type's three nearest lenses); the type images are aligned by normalised
cross-correlation on the centre view (sub-pixel) and merged, each weighted where the lens's
virtual depth lies in that type's focal range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lfsynth.capture.raytrix_calibration import LensType, RaytrixCalibration
from lfsynth.capture.raytrix_depth import LensSet, estimate_patch_sizes, micro_image_orientation
from lfsynth.capture.raytrix_depth import identify_types as identify_lens_types


@dataclass
class FocusedViews:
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


#: Default output scale: raw pixels per output pixel (a total-focus image a third of the raw's
#: size).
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
        self.out_shape = out_shape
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


@dataclass(frozen=True)
class _LensSurvey:
    """What the raw says about its lenses: where they are, which way their micro-images face,
    each one's patch size and which type each is."""

    centres: np.ndarray
    lattice: np.ndarray
    types: np.ndarray
    sign: int
    orientation: dict
    patch: np.ndarray
    measured: np.ndarray
    types_from: str
    evidence: dict | None


def _survey_lenses(
    gray: np.ndarray,
    calib: RaytrixCalibration,
    patch_range: tuple[float, float] | None,
    patch_step: float,
    identify_types: bool,
) -> _LensSurvey:
    """The lenses on ``gray`` [H, W]: micro-image orientation, patch sizes and lens types
    (:mod:`lfsynth.capture.raytrix_depth`).

    Raises:
        ValueError: fewer than 20 micro-images on the raw, or no patch size that fits.
    """
    H, W = gray.shape
    D = calib.diameter_px
    centres, lattice, types = calib.lenses(H, W)
    if len(centres) < 20:
        raise ValueError(
            f"only {len(centres)} micro-images of the calibration lie on the {W}x{H} raw: "
            "calibration and image do not match"
        )
    p_min, p_max = patch_range or default_patch_range(calib)
    if not 2 <= p_min <= p_max:
        raise ValueError(
            f"no patch size fits: the lens types' depth ranges give {p_min}..{p_max} px for "
            f"{D:g} px micro-lenses"
        )
    candidates = np.arange(p_min, p_max + 1e-9, patch_step)
    compared = LensSet(centres, lattice, calib.basis(), usable_radius(calib))
    sign, orientation = micro_image_orientation(gray, compared, candidates)
    patch, measured = estimate_patch_sizes(gray, compared, candidates, sign)
    types_from, evidence = "calibration", None
    if identify_types and len(calib.types) == 3:
        ranges = [(t.depth_min, t.depth_max) for t in calib.types]
        classes, evidence = identify_lens_types(
            gray, centres, lattice, D / patch, measured, ranges, 0.3 * D
        )
        if classes is not None:
            types = np.zeros(len(lattice), np.int64)
            key = np.mod(lattice[:, 0] - lattice[:, 1], 3)
            for t, c in enumerate(classes):
                types[key == c] = t
            types_from = "raw"
    return _LensSurvey(
        centres, lattice, types, sign, orientation, patch, measured, types_from, evidence
    )


def _prefilter(img: np.ndarray, patch: np.ndarray, lens_px: float) -> tuple[list, np.ndarray]:
    """Anti-aliased copies of ``img`` [H, W, C] per half-pixel patch size (one per blur level)
    and int64 [K] the copy each lens samples."""
    C = img.shape[2]
    sizes = sorted(set(np.round(patch * 2) / 2))  # prefilter levels by half-pixel patch size
    levels = {P: _blur_level(P / lens_px) for P in sizes}
    blurred = {
        sigma: _prefiltered(img if C > 1 else img[..., 0], sigma)
        for sigma in sorted(set(levels.values()))
    }
    prefiltered = [blurred[levels[P]] for P in sizes]
    level_of = np.searchsorted(np.array(sizes), np.round(patch * 2) / 2)
    return prefiltered, level_of


def _views(
    views: int,
    view_step_px: float,
    sampler: _Sampler,
    per_type: list,
    patch: np.ndarray,
    prefiltered: list,
    level_of: np.ndarray,
    reach: float,
    C: int,
    on_view=None,
) -> tuple[np.ndarray, list]:
    """float32 [n, n, Y, X, C] views, the centre view first (it measures the lens types'
    alignment, kept for all), and that alignment."""
    out_shape = sampler.out_shape
    n, c = views, (views - 1) / 2
    out = np.zeros((n, n, *out_shape, C), np.float32)
    shifts = None  # the lens types' alignment, measured on the centre view and kept for all
    for v, h in [(int(c), int(c))] + [
        (v, h) for v in range(n) for h in range(n) if (v, h) != (int(c), int(c))
    ]:
        # a patch displaced by +o sees the main-lens aperture at -o: view h (camera to the
        # right) takes -o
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
    return out, shifts


def all_in_focus(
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
) -> FocusedViews:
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

    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[..., None]
    H, W, C = img.shape
    D = calib.diameter_px
    if not (math.isfinite(scale) and 0.5 <= scale <= D / 2):
        raise ValueError(
            f"output scale {scale:g} raw px per output px is outside 0.5..{D / 2:g} "
            "(half the micro-lens pitch)"
        )
    lenses = _survey_lenses(img.mean(axis=2), calib, patch_range, patch_step, identify_types)
    patch, types = lenses.patch, lenses.types
    lens_px = D / scale
    out_shape = (int(round(H / scale)), int(round(W / scale)))
    sampler = _Sampler(lenses.centres, lens_px, D, (H, W), out_shape, lenses.sign)
    prefiltered, level_of = _prefilter(img, patch, lens_px)
    reach = usable_radius(calib)
    per_type = [
        _type_weights(sampler, np.flatnonzero(types == t), lens_type, D / patch, lens_px)
        for t, lens_type in enumerate(calib.types)
        if np.any(types == t)
    ]
    out, shifts = _views(
        views, view_step_px, sampler, per_type, patch, prefiltered, level_of, reach, C, on_view
    )
    _, owner = cKDTree(sampler.positions).query(sampler.pixels, workers=-1)
    depth_map = (D / patch)[owner].reshape(out_shape).astype(np.float32)
    orientation = lenses.orientation
    orientation["micro_images"] = (
        "inverted (Keplerian)" if lenses.sign > 0 else "upright (Galilean)"
    )
    return FocusedViews(
        out,
        patch,
        lenses.measured,
        lenses.centres,
        types,
        depth_map,
        shifts,
        float(scale),
        lenses.types_from,
        lenses.evidence,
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
