"""Plenoptic 1.0 (Lytro-style) decoding: lenslet raw + white image → a 4-D light field.

Pipeline: read the raw (LFP/LFR container, or a plain 16-bit PNG/TIFF with levels given) →
normalise by the black and white levels → divide by the white image pixel by pixel (removes
vignetting and the colour filters' gains in one step) → demosaic (OpenCV, the Bayer phase from
the metadata) → fit the hexagonal lenslet grid on the white image (:mod:`.lattice`) → slice:
sub-aperture view ``(v, h)`` samples every lenslet at the offset ``(h - ch, v - cv)`` px (grid
frame) from its centre → resample each view from the hexagonal lattice to a rectangular one of
spacing ``pitch·√3/2`` (rows are exact, columns interpolated along the rows by cubic splines)
→ write an lfsynth light field with a per-sample weight (the white image's value there) in
``/capture/weight`` and the lenslet grid in ``/meta/provenance``.

Views are ordered so that ``h`` grows with the micro-image x offset and ``v`` with its y offset;
real lenslet images are inverted against the main lens aperture, so ``flip=True`` reverses both
(a real camera's sign is a property of its optics: check it with one capture of known depth).
"""

from __future__ import annotations

import math
import os

import numpy as np

from lfsynth.capture.bayer import BAYER_CODES, Bayer, demosaic  # noqa: F401 - re-exported
from lfsynth.capture.lattice import SQRT3_2, LensLattice, Tiling, calibrate_white
from lfsynth.capture.lfp import find_key, finite_number
from lfsynth.capture.lytro_raw import (  # noqa: F401 - the raw readers, re-exported
    METADATA_TEXT_BYTES,
    Raw,
    choose_white,
    colour_correction,
    lens_steps,
    read_raw,
)
from lfsynth.capture.store import store_views
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.job import LightFieldJob


def rect_columns(grid: LensLattice) -> np.ndarray:
    """float64 [M] grid-frame x positions (px) of the rectangular output columns: spacing
    ``pitch·√3/2`` from half a pitch on, so every column lies between lenslets of both parities."""
    spacing = grid.pitch_px * SQRT3_2
    span = (grid.cols - 1) * grid.pitch_px - 0.5 * grid.pitch_px
    return 0.5 * grid.pitch_px + spacing * np.arange(int(math.floor(span / spacing)) + 1)


def hex_to_rect(samples: np.ndarray, grid: LensLattice, order: int = 3) -> np.ndarray:
    """Resample per-lenslet values [rows, cols, ...] to the rectangular lattice [rows, M, ...]:
    each row is interpolated (spline of ``order``, cubic by default) at :func:`rect_columns` (rows
    are already equally spaced)."""
    from scipy.ndimage import map_coordinates

    x = rect_columns(grid)
    rows = samples.shape[0]
    parity = np.mod(np.arange(rows) + grid.row_shift, 2)
    j = x[None, :] / grid.pitch_px - 0.5 * parity[:, None]  # fractional column of each sample
    i = np.broadcast_to(np.arange(rows, dtype=np.float64)[:, None], j.shape)
    flat = samples.reshape(rows, samples.shape[1], -1)
    out = np.stack(
        [
            map_coordinates(flat[..., c], [i, j], order=order, mode="nearest")
            for c in range(flat.shape[2])
        ],
        axis=-1,
    )
    return out.reshape(rows, len(x), *samples.shape[2:])


def default_views(grid: LensLattice) -> int:
    """The largest odd number of views per axis whose outermost samples (on the axes) keep half
    a pixel inside the micro-image: ``2·floor(pitch/2 - 1/2) + 1``."""
    return 2 * int(math.floor(grid.pitch_px / 2 - 0.5 + 1e-3)) + 1


def dark_corrected(image: np.ndarray, dark: np.ndarray, hot: np.ndarray) -> np.ndarray:
    """float32 [H, W] mosaic ``image`` less the ``dark`` frame, its ``hot`` pixels (bool [H, W])
    replaced by the median of their four same-colour neighbours (two pixels away, so the Bayer
    colour is kept)."""
    out = np.asarray(image, np.float32) - np.asarray(dark, np.float32)
    if hot.any():
        padded = np.pad(out, 2, mode="reflect")
        H, W = out.shape
        around = np.stack(
            [
                padded[2 + dy : 2 + dy + H, 2 + dx : 2 + dx + W]
                for dy, dx in ((-2, 0), (2, 0), (0, -2), (0, 2))
            ]
        )
        out[hot] = np.median(around, axis=0)[hot]
    return out


def hot_pixels(dark: np.ndarray) -> np.ndarray:
    """bool [H, W] pixels of a dark frame (normalised, black = 0) far above the rest: more than
    ten robust standard deviations, and at least 1% of the range, above the median."""
    values = np.asarray(dark, np.float32)
    median = float(np.median(values))
    spread = 1.4826 * float(np.median(np.abs(values - median)))
    return values > median + max(10.0 * spread, 0.01)


def _dark_subtracted(raw: Raw, white: Raw, dark: Raw) -> tuple[Raw, Raw, dict]:
    """Raw and white image less the dark frame, its hot pixels filled in both, and the report."""
    if dark.image.shape != raw.image.shape:
        raise InputError(
            dark.path,
            f"dark frame is {size_text(*dark.image.shape[:2])}, "
            f"the raw {size_text(*raw.image.shape[:2])}",
        )
    hot = hot_pixels(dark.image)
    raw = Raw(dark_corrected(raw.image, dark.image, hot), raw.bayer, raw.metadata, raw.path)
    white = Raw(
        dark_corrected(white.image, dark.image, hot), white.bayer, white.metadata, white.path
    )
    return raw, white, {"path": os.path.abspath(dark.path), "hot_pixels": int(hot.sum())}


def _slice_views(
    planes: list[np.ndarray],
    weight_image: np.ndarray,
    grid: LensLattice,
    n: int,
    flip: bool,
    on_view=None,
) -> tuple[np.ndarray, np.ndarray]:
    """float32 [n, n, Y, X, 3] views and [n, n, Y, X] weights: view (v, h) samples the colour
    ``planes`` and the weights at every lens centre displaced by the view's offset."""
    from scipy.ndimage import map_coordinates

    c = (n - 1) / 2
    centres = grid.centres()  # [rows, cols, 2]
    out = None
    weights = None
    for v in range(n):
        for h in range(n):
            dv, dh = (c - v, c - h) if flip else (v - c, h - c)
            pos = centres + np.array([dh, dv]) @ grid.rotation.T
            coords = [pos[..., 1].ravel(), pos[..., 0].ravel()]
            samples = np.stack(
                [
                    map_coordinates(plane, coords, order=1, mode="constant", cval=0.0)
                    for plane in planes
                ],
                -1,
            ).reshape(*centres.shape[:2], 3)
            wts = map_coordinates(weight_image, coords, order=1, mode="constant", cval=0.0).reshape(
                centres.shape[:2]
            )
            if grid.tiling == Tiling.SQUARE:
                view, wv = np.maximum(samples, 0.0), wts
            else:
                # cubic splines ring at the sensor edge; weights linear, so they stay in [0, 1]
                view = np.maximum(hex_to_rect(samples, grid), 0.0)
                wv = hex_to_rect(wts[..., None], grid, order=1)[..., 0]
            if out is None:
                out = np.zeros((n, n, *view.shape), np.float32)
                weights = np.zeros((n, n, *wv.shape), np.float32)
            out[v, h], weights[v, h] = view, wv
            if on_view is not None:
                on_view(v, h)
    return out, weights


def decode(
    raw: Raw,
    white: Raw,
    views: int | None = None,
    flip: bool = False,
    grid: LensLattice | None = None,
    on_view=None,
    dark: Raw | None = None,
) -> tuple[np.ndarray, np.ndarray, LensLattice, dict]:
    """Decode a lenslet raw into sub-aperture views.

    Returns float32 [V, V, Y, X, 3] linear views (white-normalised), float32 [V, V, Y, X] weights
    (the white image at each sample, 0 outside the micro-images), the lenslet grid and the
    calibration report. A ``dark`` frame (same exposure, lens capped) is subtracted from raw and
    white image, and its hot pixels are filled from their neighbours in both. Hexagonal grids are
    resampled onto a rectangular lattice; square grids give one pixel per lenslet as they are.

    Raises:
        InputError: the white image or the dark frame is of another size than the raw, or the
            white image has no lenslet grid.
    """
    if raw.image.shape != white.image.shape:
        raise InputError(
            white.path,
            f"white image is {size_text(*white.image.shape[:2])}, "
            f"the raw {size_text(*raw.image.shape[:2])}",
        )
    report = {}
    if dark is not None:
        raw, white, report["dark"] = _dark_subtracted(raw, white, dark)
    white_mono = (
        demosaic(white.image, white.bayer).mean(axis=2)
        if white.bayer != Bayer.NONE
        else white.image
    )
    if grid is None:
        grid, fitted = calibrate_white(white_mono, white.path)
        report.update(fitted)
    norm = max(float(np.percentile(white.image, 99.5)), 1e-6)
    white_n = white.image / norm
    ratio = np.where(white_n > 0.05, raw.image / np.maximum(white_n, 1e-6), 0.0).astype(np.float32)
    # one copy, not one per view
    planes = [np.ascontiguousarray(p) for p in np.moveaxis(demosaic(ratio, raw.bayer), 2, 0)]
    del ratio
    weight_image = np.clip(white_mono / max(float(np.percentile(white_mono, 99.5)), 1e-6), 0, 1)
    n = views or default_views(grid)
    if n < 1 or n % 2 == 0 or n > grid.pitch_px:
        raise InputError(
            raw.path,
            f"{n} views per axis: expected an odd number up to the lenslet pitch "
            f"({grid.pitch_px:.1f} px)",
        )
    out, weights = _slice_views(planes, weight_image, grid, n, flip, on_view)
    return out, weights, grid, report


def camera_for(grid: LensLattice, n: int, resolution: tuple[int, int], meta: dict):
    """The camera grid of the decoded views and how it was found.

    From the metadata alone (main-lens focal length and f-number, pixel pitch; defaults where a
    key is missing, named in the second value): each view is a pinhole at one sample of the
    aperture, a pixel is one lenslet row spacing, and zero disparity is put at infinity (the main
    lens's focus distance is not read from the metadata)."""
    missing = [
        key
        for key in ("focalLength", "fNumber", "pixelPitch")
        if not isinstance(find_key(meta, key), (int, float))
    ]
    focal = _positive_number(meta, "focalLength", 6.45e-3)
    f_number = _positive_number(meta, "fNumber", 2.0)
    pixel_pitch = _positive_number(meta, "pixelPitch", 1.4e-6)
    Y, X = resolution
    sample = grid.row_spacing * pixel_pitch  # m on the sensor per output pixel
    baseline = focal / f_number / grid.pitch_px  # aperture width per micro-image pixel
    camera = CameraGrid(
        grid=(n, n),
        resolution=(Y, X),
        baseline_m=(baseline, baseline),
        focal_length_mm=focal * 1e3,
        sensor_size_mm=max(X, Y) * sample * 1e3,
        focus_distance_m=math.inf,
    )
    return camera, "lens metadata" + (f" (defaults for {', '.join(missing)})" if missing else "")


def _positive_number(meta: dict, key: str, default: float) -> float:
    """The metadata's ``key`` when it is a finite positive number, else ``default``."""
    value = find_key(meta, key)
    if finite_number(value) and value > 0:
        return float(value)
    return default


def _colour_corrected(lf: np.ndarray, matrix: np.ndarray, balance: np.ndarray) -> np.ndarray:
    """float32 views ``lf`` [..., 3] white-balanced by ``balance`` and mapped by ``matrix``."""
    return np.maximum(
        np.einsum("ij,...j->...i", matrix, lf * balance.astype(np.float32)), 0.0
    ).astype(np.float32)


def ingest_lytro(
    raw_path: str,
    white_path: str,
    out: str,
    *,
    views: int | None = None,
    flip: bool = False,
    black: float | None = None,
    white_level: float | None = None,
    bayer: str | None = None,
    dark_path: str | None = None,
    colour: bool = True,
    overwrite: bool = False,
    on_view=None,
) -> tuple[str, dict]:
    """Decode a lenslet raw with its white image into the lfsynth light field ``out``; returns
    (path, provenance). Views are sRGB uint8 plus linear float16 (radiance relative to the white
    image's brightest micro-image centre); ``/capture/weight`` float16
    [V, H, Y, X] holds each sample's white-image weight (0 = outside the micro-images). A dark
    frame (``dark_path``) is subtracted from raw and white image, hot pixels filled
    (:func:`decode`). ``colour``: the metadata's colour matrix and white balance
    (:func:`colour_correction`)."""
    job = LightFieldJob(
        out,
        inputs=[raw_path, white_path] + ([dark_path] if dark_path else []),
        overwrite=overwrite,
        command="capture lytro",
    )
    white_choice = None
    if views is not None and (views < 1 or views % 2 == 0):
        raise InputError("--views", f"{views}: expected an odd number of views per axis")
    with job.timed("read"):
        raw = read_raw(raw_path, black, white_level, bayer)
        # a camera's white-image set: the one of the raw's zoom and focus
        if os.path.isdir(white_path):
            white_path, white_choice = choose_white(raw, white_path)
        white = read_raw(white_path, black, white_level, bayer)
        dark = read_raw(dark_path, black, white_level, bayer) if dark_path else None
    with job.timed("decode"):
        lf, weights, grid, report = decode(raw, white, views, flip, on_view=on_view, dark=dark)
    if colour:
        matrix, balance, report["colour"] = colour_correction(
            raw.metadata, white.metadata, raw_path
        )
        lf = _colour_corrected(lf, matrix, balance)
    n = lf.shape[0]
    camera, camera_from = camera_for(grid, n, lf.shape[2:4], raw.metadata)
    if tuple(camera.resolution) != tuple(lf.shape[2:4]) or camera.grid != (n, n):
        camera = camera.replace(grid=(n, n), resolution=tuple(lf.shape[2:4]))
    provenance = {
        "format": "lytro",
        "source": os.path.abspath(raw_path),
        "white": os.path.abspath(white_path),
        "white_choice": white_choice,
        "bayer": str(raw.bayer),
        "flip": flip,
        "lenslet_grid": grid.to_dict(),
        "calibration": report,
        "camera_from": camera_from,
    }
    job.provenance.update(provenance)
    store_views(job, camera, "lytro", raw_path, lf, {"capture/weight": weights})
    return job.out, provenance
