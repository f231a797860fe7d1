"""High-resolution GT and region masks of a generated scene's reference view, from the ray caster
(what ``lfsynth render`` stores in ``/benchmark``, :mod:`lfsynth.core.regions`).

The definitions (docs/estimators.md, "Region masks of generated scenes"), with ``s`` the
high-resolution factor and "px" low-resolution pixels:

- ``gt_disp`` (high): the disparity of the first hit of a ray through the centre of every
  high-resolution pixel, at low-resolution coordinates ``((R + 0.5)/s - 0.5, (C + 0.5)/s - 0.5)``.
- ``mask_planes`` (low): valid pixels of opaque surfaces (diffuse or glossy), no GT edge within
  2 px, every normal of the 5×5 neighbourhood within :data:`PLANE_DEG` of the pixel's.
- ``mask_smooth_surfaces`` (low): the same surfaces, not planar, every normal of the 3×3
  neighbourhood within :data:`SMOOTH_DEG` (no crease).
- ``mask_discontinuities`` (high): pixels within 1 px of a high-resolution disparity jump (4-
  neighbours differing by more than :data:`JUMP_PX`, or a surface next to no surface).
- ``mask_fine`` (high): thin foreground: where the disparity stands more than
  :data:`FINE_PX` in front of its grey opening by a square of :data:`FINE_WIDTH_PX` px (structures
  narrower than that); ``mask_fine_surrounding``: within 2 px of them, behind them.
- ``mask_low_texture`` (low and high): valid pixels whose 7×7 luminance standard deviation in the
  8-bit centre view is under :data:`LOW_TEXTURE_DN`.
- the scene's own masks (:attr:`lfsynth.synthesis.scene.model.Scene.region_masks`), from the object
  labels at both resolutions; for the backgammon analogue the fore- and background disparity are the
  GT's medians over the thinning and fattening masks.
"""

from __future__ import annotations

import fnmatch
import math

import numpy as np

from lfsynth.core.regions import HIGHRES_SCALE, RegionData, upsampled

PLANE_DEG = 1.0
SMOOTH_DEG = 10.0
EDGE_MARGIN_PX = 2
JUMP_PX = 0.1
FINE_PX = 0.15
FINE_WIDTH_PX = 3
FINE_SURROUNDING_PX = 2
LOW_TEXTURE_DN = 2.0
#: Material classes whose layer-0 disparity is what an estimator sees (not mirrors or glass).
OPAQUE_CLASSES = ("diffuse", "glossy")
#: High-resolution rows cast at once (memory: about 100 bytes per ray).
ROWS_PER_CAST = 64


def highres_gt(
    caster, camera, v: int, h: int, scale: int = HIGHRES_SCALE
) -> tuple[np.ndarray, np.ndarray]:
    """``(disparity float32 [s·Y, s·X] px per view step in low-resolution px (NaN = no surface),
    labels uint16 [s·Y, s·X])`` of view ``(v, h)`` by rays through every high-resolution pixel
    centre."""
    Y, X = camera.resolution
    origin = camera.world_from_camera(v, h)[:3, 3]
    cols = (np.arange(X * scale) + 0.5) / scale - 0.5
    depth = np.empty((Y * scale, X * scale), np.float32)
    labels = np.empty((Y * scale, X * scale), np.uint16)
    for start in range(0, Y * scale, ROWS_PER_CAST):
        rows = (np.arange(start, min(start + ROWS_PER_CAST, Y * scale)) + 0.5) / scale - 0.5
        px = np.stack(np.broadcast_arrays(cols[None, :], rows[:, None]), axis=-1).reshape(-1, 2)
        dirs = (
            camera.back_project(px, np.ones(len(px)), v, h) - origin
        )  # camera-z 1: t is planar depth
        hits = caster.cast(origin, dirs, normals=False)
        n = len(rows)
        depth[start : start + n] = np.where(hits.hit, hits.t, np.nan).reshape(n, -1)
        labels[start : start + n] = np.where(
            hits.hit, caster.labels[np.maximum(hits.surface, 0)], 0
        ).reshape(n, -1)
    return camera.disparity_from_depth(depth).astype(np.float32), labels


def _neighbour_max_angle(normals: np.ndarray, labels: np.ndarray, radius: int) -> np.ndarray:
    """float [Y, X] the largest angle (deg) between each normal and those of the same label in
    its (2r+1)² window (other labels and pixels without a normal are not compared)."""
    Y, X = labels.shape
    n = np.pad(
        normals.astype(np.float64),
        ((radius, radius), (radius, radius), (0, 0)),
        constant_values=np.nan,
    )
    lab = np.pad(labels, radius, constant_values=0)
    worst = np.zeros((Y, X))
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            other = n[radius + dy : radius + dy + Y, radius + dx : radius + dx + X]
            cosine = np.clip(np.sum(other * normals, axis=-1), -1.0, 1.0)
            with np.errstate(invalid="ignore"):
                angle = np.degrees(np.arccos(cosine))
            same = lab[radius + dy : radius + dy + Y, radius + dx : radius + dx + X] == labels
            worst = np.maximum(worst, np.where(same & np.isfinite(angle), angle, 0.0))
    return worst


def _dilate_square(mask: np.ndarray, radius: int) -> np.ndarray:
    """bool: ``mask`` grown by ``radius`` pixels with a square (2 radius + 1)² kernel
    (Chebyshev distance); unchanged for ``radius <= 0``."""
    import cv2

    if radius <= 0:
        return mask.astype(bool)
    return cv2.dilate(
        mask.astype(np.uint8), np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    ).astype(bool)


def surface_masks(gt: dict, material_classes) -> dict[str, np.ndarray]:
    """``mask_planes`` and ``mask_smooth_surfaces`` (bool [Y, X]) from the low-resolution GT
    (``valid``, ``edges``, ``normals``, ``labels``, ``material``)."""
    opaque = np.isin(
        gt["material"], [i for i, c in enumerate(material_classes) if c in OPAQUE_CLASSES]
    )
    base = (
        gt["valid"]
        & opaque
        & ~_dilate_square(gt["edges"], EDGE_MARGIN_PX)
        & np.isfinite(gt["normals"][..., 0])
    )
    planes = base & (_neighbour_max_angle(gt["normals"], gt["labels"], 2) < PLANE_DEG)
    smooth = base & ~planes & (_neighbour_max_angle(gt["normals"], gt["labels"], 1) < SMOOTH_DEG)
    return {"mask_planes": planes, "mask_smooth_surfaces": smooth}


def discontinuity_mask(disparity: np.ndarray, scale: int) -> np.ndarray:
    """bool [Y', X']: within ``scale`` pixels (1 low-resolution px) of a disparity jump."""
    hit = np.isfinite(disparity)
    d = np.where(hit, disparity, 0.0)
    jump = np.zeros(d.shape, bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(1, None), slice(None, -1)
        step = (np.abs(d[tuple(a)] - d[tuple(b)]) > JUMP_PX) & hit[tuple(a)] & hit[tuple(b)] | (
            hit[tuple(a)] != hit[tuple(b)]
        )
        jump[tuple(a)] |= step
        jump[tuple(b)] |= step
    return _dilate_square(jump, scale) & hit


def fine_masks(disparity: np.ndarray, scale: int) -> dict[str, np.ndarray]:
    """``mask_fine`` and ``mask_fine_surrounding`` (bool [Y', X']) of a (high-resolution)
    disparity map."""
    import cv2

    hit = np.isfinite(disparity)
    if not hit.any():
        empty = np.zeros(disparity.shape, bool)
        return {"mask_fine": empty, "mask_fine_surrounding": empty}
    floor = float(np.nanmin(disparity)) - 1.0  # no surface: farther than everything
    d = np.where(hit, disparity, floor).astype(np.float32)
    size = FINE_WIDTH_PX * scale + 1
    # a slope reaching the image's edge continues beyond it (odd reflection): cut off there, the
    # opening would flatten the slope's last kernel width and call it a thin structure
    pad = size
    padded = np.pad(d, pad, mode="reflect", reflect_type="odd")
    kernel = np.ones((size, size), np.uint8)
    opened = cv2.morphologyEx(padded, cv2.MORPH_OPEN, kernel)[pad:-pad, pad:-pad]
    fine = hit & (d - opened > FINE_PX)
    surrounding = _dilate_square(fine, FINE_SURROUNDING_PX * scale) & ~fine & hit
    return {"mask_fine": fine, "mask_fine_surrounding": surrounding}


def low_texture_mask(image: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """bool [Y, X]: 7×7 luminance standard deviation under :data:`LOW_TEXTURE_DN` (uint8 view)."""
    import cv2

    rgb = image[..., :3].astype(np.float64)
    luminance = rgb @ np.array([0.299, 0.587, 0.114]) if rgb.shape[-1] == 3 else rgb[..., 0]
    mean = cv2.blur(luminance, (7, 7))
    var = np.maximum(cv2.blur(luminance**2, (7, 7)) - mean**2, 0.0)
    return valid & (np.sqrt(var) < LOW_TEXTURE_DN)


def label_masks(
    spec: dict, labels: np.ndarray, names: dict[int, str], scale: int
) -> dict[str, np.ndarray]:
    """The scene's own masks (uint8 [Y', X']) from a label image at ``scale`` pixels per
    low-resolution px (see :attr:`lfsynth.synthesis.scene.model.Scene.region_masks`)."""

    def matching(pattern: str) -> np.ndarray:
        ids = [i for i, n in names.items() if fnmatch.fnmatchcase(n, pattern)]
        return np.isin(labels, ids)

    out = {}
    for stem, entries in spec.items():
        mask = np.zeros(labels.shape, np.uint8)
        for entry in entries:
            pattern, value = entry[0], int(entry[1])
            where = matching(pattern)
            if len(entry) > 2:
                near, radius = entry[2]
                close = _dilate_square(matching(near), int(round(abs(radius) * scale)))
                where &= close if radius >= 0 else ~close
            mask[where] = value
        out[stem] = mask
    return out


def region_data(
    caster,
    camera,
    view: tuple[int, int],
    gt: dict,
    image: np.ndarray,
    scene,
    scale: int = HIGHRES_SCALE,
) -> RegionData:
    """The ``/benchmark`` data of a generated scene's reference view ``view``: ``gt`` holds its
    low-resolution ``valid``, ``edges``, ``normals``, ``labels``, ``material`` (as written),
    ``image`` its uint8 view."""
    disparity, labels_high = highres_gt(caster, camera, *view, scale)
    low = surface_masks(gt, scene.material_classes)
    texture = low_texture_mask(image, gt["valid"])
    low["mask_low_texture"] = texture
    high = {
        "gt_disp": disparity,
        "mask_discontinuities": discontinuity_mask(disparity, scale),
        **fine_masks(disparity, scale),
    }
    high["mask_low_texture"] = upsampled(texture, scale) & np.isfinite(disparity)
    names = scene.label_names
    low.update(label_masks(scene.region_masks, gt["labels"], names, 1))
    high.update(label_masks(scene.region_masks, labels_high, names, scale))

    def median_over(stem: str) -> float:
        """The high-resolution GT's median over a mask of the scene (NaN: none, or empty)."""
        values = disparity[(high.get(stem, 0) > 0) & np.isfinite(disparity)]
        return float(np.median(values)) if values.size else math.nan

    backgammon = scene.stratified == "backgammon"
    fg = median_over("mask_foreground_thinning") if backgammon else math.nan
    bg = median_over("mask_foreground_fattening") if backgammon else math.nan

    def as_stored(masks: dict) -> dict:
        """The masks as uint8 (``gt_disp`` as it is)."""
        return {k: (v if k == "gt_disp" else np.asarray(v, np.uint8)) for k, v in masks.items()}

    return RegionData(
        shape=camera.resolution,
        scale=scale,
        lowres=as_stored(low),
        highres=as_stored(high),
        stratified=scene.stratified,
        foreground_disparity=fg,
        background_disparity=bg,
    )
