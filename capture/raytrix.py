"""Focused plenoptic (2.0, Raytrix) raws into lfsynth light fields.

Steps of :func:`ingest_raytrix`: read the raw (:func:`read_raytrix_image`, demosaiced with a
Bayer pattern) and the calibration (:mod:`lfsynth.capture.raytrix_calibration`), devignette by
a white image when given, re-fit the lens grid on the white image or the raw
(:mod:`lfsynth.capture.ring_fold`), then make the all-in-focus views
(:func:`lfsynth.capture.raytrix_focus.all_in_focus`: micro-image orientation, lens types and
patch sizes from the raw, :mod:`lfsynth.capture.raytrix_depth`).
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from lfsynth.capture.bayer import Bayer, bayer_pattern, demosaic
from lfsynth.capture.raytrix_calibration import (  # noqa: F401 - the calibration API, re-exported
    LensType,
    RaytrixCalibration,
    read_calibration,
    write_calibration,
)
from lfsynth.capture.raytrix_focus import (  # noqa: F401 - the all-in-focus API, re-exported
    DEFAULT_SCALE,
    FocusedViews,
    all_in_focus,
    default_patch_range,
    ncc_shift,
    usable_radius,
)
from lfsynth.capture.ring_fold import fit_lattice
from lfsynth.capture.store import store_views
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError
from lfsynth.core.images import read_image
from lfsynth.core.job import LightFieldJob


def read_raytrix_image(path: str | os.PathLike, bayer: str | None = None) -> np.ndarray:
    """float32 [H, W, C] in [0, 1] from an 8/16-bit (or float, taken as 0–1) grey or RGB PNG/TIFF
    raw (RGBA: the alpha is dropped); a one-channel Bayer mosaic is demosaiced with ``bayer``
    (``rggb``, ``bggr``, ``grbg``, ``gbrg``). The header's size is checked against
    :data:`lfsynth.core.limits.MAX_PIXELS` before decoding (:func:`lfsynth.core.images.read_image`).

    Raises:
        InputError: unreadable or too large, not 1, 3 or 4 channels, a Bayer pattern for a
            colour image, non-finite float values.
    """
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
    if bayer is not None and bayer_pattern(bayer, path) != Bayer.NONE:
        if image.shape[2] != 1:
            raise InputError(
                path,
                f"a Bayer mosaic has one channel; this raw has {image.shape[2]} "
                "(drop --bayer for a demosaiced raw)",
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
            f"the white image is {white.shape[1]}x{white.shape[0]}, "
            f"the raw {image.shape[1]}x{image.shape[0]}",
        )
    level = white.mean(axis=2, keepdims=True) if white.shape[2] != image.shape[2] else white
    level = level / max(float(np.percentile(level, 99)), 1e-6)
    lit = level > 0.05
    return np.where(lit, image / np.where(lit, level, 1.0), 0.0).astype(np.float32)


#: Ring scores below this mean the raw's micro-images are not where the calibration's pitch puts
#: them.
MIN_GRID_SCORE = 0.25


def fit_calibration(
    gray: np.ndarray, calib: RaytrixCalibration, where: str
) -> tuple[RaytrixCalibration, dict]:
    """The calibration with its lattice re-fitted on ``gray`` float [H, W] (the raw, or its
    white image; :func:`lfsynth.capture.ring_fold.fit_lattice`) and what the fit found.

    Raises:
        InputError: the fit finds no micro-image ring (score below :data:`MIN_GRID_SCORE`).
    """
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
            f"no micro-images where the calibration's {calib.diameter_px:g} px lattice puts "
            f"them (ring score {fit.score:.2f} < {MIN_GRID_SCORE}): calibration and raw do not "
            "match",
        )
    distance = float(np.hypot(*fit.shift_px))
    report["shift_from_calibration_px"] = round(distance, 3)
    if distance > 0.25 * calib.diameter_px:
        report["warning"] = (
            f"the micro-images lie {distance:.1f} px from where the calibration's offset puts "
            f"them ({100 * distance / calib.diameter_px:.0f}% of a lens): a crop of the sensor, "
            "or an offset written with y down"
        )
    return calib.with_lattice(fit.origin_xy, fit.basis, H, W), report


def _check_scale(scale: float, calib: RaytrixCalibration) -> None:
    """InputError unless ``scale`` lies between 0.5 and half the micro-lens pitch."""
    if not (math.isfinite(scale) and 0.5 <= scale <= calib.diameter_px / 2):
        raise InputError(
            "--scale",
            f"{scale:g}: raw pixels per output pixel between 0.5 and half the micro-lens pitch "
            f"({calib.diameter_px / 2:g}) expected",
        )


def _provenance(
    raw_path: str,
    calib_path: str,
    white_path: str | None,
    bayer: str | None,
    given: RaytrixCalibration,
    calib: RaytrixCalibration,
    grid: dict | None,
    result: FocusedViews,
    view_step_px: float,
) -> dict:
    """What :func:`ingest_raytrix` read, decided and measured (``/meta/provenance``)."""
    n = result.views.shape[0]
    edges = np.arange(math.floor(result.patch_size.min()), math.ceil(result.patch_size.max()) + 1.0)
    counts, _ = np.histogram(result.patch_size, bins=edges if len(edges) > 1 else 1)
    return {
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
    """Make all-in-focus views of a focused plenoptic raw into the lfsynth light field ``out``;
    returns (path, provenance). Steps: read (demosaic with ``bayer``), devignette by a white
    image when given, re-fit the lens grid on the white image or the raw (``fit_grid``), decide
    micro-image orientation and lens types from the raw, choose patch sizes, make the views.
    Besides the views: ``/capture/virtual_depth`` float32 [Y, X] (virtual depth of the lens each
    output pixel comes from) and ``/capture/lenses`` float64 [K, 5] (x, y, type, patch size px,
    measured)."""
    inputs = [raw_path, calib_path] + ([white_path] if white_path else [])
    job = LightFieldJob(out, inputs=inputs, overwrite=overwrite, command="capture raytrix")
    with job.timed("read"):
        given = read_calibration(calib_path)
        image = read_raytrix_image(raw_path, bayer)
        white = read_raytrix_image(white_path, bayer) if white_path else None
    check_views(given, views, view_step_px, calib_path)
    _check_scale(scale, given)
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
            result = all_in_focus(
                image, calib, views=views, view_step_px=view_step_px, scale=scale, on_view=on_view
            )
    except ValueError as exc:
        raise InputError(raw_path, str(exc)) from None
    n, _, Y, X, _ = result.views.shape
    # views are perspective shifts inside the micro-images; no metric calibration is implied
    camera = CameraGrid(
        grid=(n, n),
        resolution=(Y, X),
        baseline_m=(1e-3, 1e-3),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=math.inf,
    )
    provenance = _provenance(
        raw_path, calib_path, white_path, bayer, given, calib, grid, result, view_step_px
    )
    job.provenance.update(provenance)
    lenses = np.column_stack([result.centres, result.types, result.patch_size, result.measured])
    extras = {"capture/virtual_depth": result.virtual_depth_map, "capture/lenses": lenses}
    store_views(job, camera, "raytrix", raw_path, result.views, extras)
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
            f"{views} views of {view_step_px:g} px steps reach {reach:g} px from the micro-image "
            f"centre, beyond its usable radius ({radius:g} px): at most {max(most, 1)} views per "
            "axis fit",
        )


def render(*args, **kwargs) -> FocusedViews:
    """Deprecated alias of :func:`lfsynth.capture.raytrix_focus.all_in_focus` (lfsynth 0.1)."""
    warnings.warn(
        "lfsynth.capture.raytrix.render is deprecated: use all_in_focus",
        DeprecationWarning,
        stacklevel=2,
    )
    return all_in_focus(*args, **kwargs)


#: Deprecated alias (lfsynth 0.1) of :class:`~lfsynth.capture.raytrix_focus.FocusedViews`.
Rendering = FocusedViews
