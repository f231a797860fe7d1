"""Plenoptic 1.0 (Lytro-style) decoding: lenslet raw + white image → a 4-D light field.

Pipeline: read the raw (LFP/LFR container, or a plain 16-bit PNG/TIFF with levels given) →
normalise by the black and white levels → divide by the white image pixel by pixel (removes
vignetting and the colour filters' gains in one step) → demosaic (OpenCV, the Bayer phase from
the metadata) → fit the hexagonal lenslet grid on the white image (:mod:`.lenslet`) → slice:
sub-aperture view ``(v, h)`` samples every lenslet at the offset ``(h - ch, v - cv)`` px (grid
frame) from its centre → resample each view from the hexagonal lattice to a rectangular one of
spacing ``pitch·√3/2`` (rows are exact, columns interpolated along the rows by cubic splines) → write
an lfsynth light field with a per-sample weight (the white image's value there) in
``/capture/weight`` and the lenslet grid in ``/meta/provenance``.

Views are ordered so that ``h`` grows with the micro-image x offset and ``v`` with its y offset;
real lenslet images are inverted against the main lens aperture, so ``flip=True`` reverses both
(a real camera's sign is a property of its optics: check it with one capture of known depth).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from lfsynth.capture.lenslet import SQRT3_2, LensletGrid, calibrate_white
from lfsynth.capture.lfp import (
    find_key,
    finite_number,
    frame_layout,
    frame_level,
    read_lfp,
    unpack_raw,
)
from lfsynth.core import limits
from lfsynth.core.errors import InputError, shown, size_text

#: OpenCV demosaicing codes by the colour of the top-left pixel and its right neighbour.
BAYER_CODES = {
    "bggr": "COLOR_BayerRG2RGB",
    "rggb": "COLOR_BayerBG2RGB",
    "grbg": "COLOR_BayerGB2RGB",
    "gbrg": "COLOR_BayerGR2RGB",
}


@dataclass
class Raw:
    """A normalised lenslet raw: float32 [H, W] in [0, 1] (black → 0, white level → 1), its Bayer
    pattern (``bggr`` … or ``none`` for monochrome), the frame metadata and where it came from."""

    image: np.ndarray
    bayer: str
    metadata: dict
    path: str


def _bayer_from_metadata(meta: dict, path: str) -> str:
    """The Bayer pattern named by the metadata's ``upperLeftPixel`` (``bggr`` where absent)."""
    upper_left = find_key(meta, "upperLeftPixel")
    if upper_left is None:
        return "bggr"
    # Lytro tiles are "r,gr:gb,b"; the upper-left pixel names the phase
    phases = {"b": "bggr", "r": "rggb", "gr": "grbg", "gb": "gbrg"}
    if not isinstance(upper_left, str) or upper_left.lower() not in phases:
        raise InputError(
            path,
            f"unknown Bayer phase upperLeftPixel={shown(upper_left)} (one of {', '.join(phases)} expected)",
        )
    return phases[upper_left.lower()]


def read_raw(
    path: str | os.PathLike,
    black: float | None = None,
    white: float | None = None,
    bayer: str | None = None,
) -> Raw:
    """Read a lenslet raw: an LFP/LFR container, a packed ``.RAW`` with its ``.TXT`` metadata (how
    Lytro cameras keep their white images), or a 16-bit PNG/TIFF image (then ``black``,
    ``white`` and ``bayer`` come from the arguments; defaults 0, the image's maximum code (1.0
    for float images), ``bggr``).

    Every declared size (LFP frame metadata, PNG/TIFF header) is checked against
    :data:`lfsynth.core.limits.MAX_PIXELS` before pixels are unpacked or decoded.

    Raises:
        InputError: unreadable file, wrong magic, truncated sections, unknown pixel format,
            inconsistent or non-finite metadata, non-finite pixel values or levels.
    """
    path = os.fspath(path)
    if path.lower().endswith((".lfp", ".lfr")):
        values, meta, levels, pattern = _read_lfp_raw(path)
    elif path.lower().endswith(".raw"):
        values, meta, levels, pattern = _read_raw_txt(path)
    else:
        values, levels = _read_image_raw(path)
        meta, pattern = {}, "bggr"
    black = levels[0] if black is None else black
    white = levels[1] if white is None else white
    pattern = bayer or pattern
    if pattern not in BAYER_CODES and pattern != "none":
        raise InputError(
            path, f"unknown Bayer pattern {pattern!r} ({', '.join(BAYER_CODES)} or none)"
        )
    for name, level in (("black", black), ("white", white)):
        if not (isinstance(level, (int, float, np.number)) and math.isfinite(level)):
            raise InputError(path, f"{name} level {level!r} is not a finite number")
    if not white > black:
        raise InputError(path, f"white level {white} is not above the black level {black}")
    image = (values.astype(np.float32) - np.float32(black)) / np.float32(white - black)
    return Raw(np.clip(image, 0.0, None), pattern, meta, path)


def _read_lfp_raw(path: str) -> tuple[np.ndarray, dict, tuple[float, float], str]:
    """uint16 [H, W] sensor values, frame metadata, (black, white) levels and Bayer pattern of
    the raw frame in an LFP/LFR container."""
    lfp = read_lfp(path)
    data, meta = lfp.raw_frame()
    height, width, bits = frame_layout(meta, path)  # all metadata is checked before unpacking
    levels = (frame_level(meta, "black", 0.0, path), frame_level(meta, "white", 2**bits - 1, path))
    pattern = _bayer_from_metadata(meta, path)
    return unpack_raw(data, width, height, bits, path), meta, levels, pattern


def _raw_txt_metadata(path: str) -> tuple[dict, str, tuple[int, int, int]]:
    """The frame metadata of a packed ``.RAW`` from the ``.TXT`` beside it (JSON; a frame wrapped
    as in the camera's files is unwrapped), that file's path, and the frame's (height, width,
    bits), checked against the ``.RAW``'s size. Nothing of the ``.RAW`` is read."""
    from lfsynth.core.jsontext import parse_json

    stem = os.path.splitext(path)[0]
    txt = next((stem + ext for ext in (".TXT", ".txt") if os.path.isfile(stem + ext)), None)
    if txt is None:
        raise InputError(path, f"no metadata beside it ({os.path.basename(stem)}.TXT expected)")
    meta = parse_json(
        limits.read_bounded(txt, METADATA_TEXT_BYTES, "metadata file"), txt, where="the metadata"
    )
    frame = find_key(meta, "metadata", max_depth=6)
    meta = frame if isinstance(frame, dict) else meta
    height, width, bits = frame_layout(meta, txt)
    expected = height * width * bits // 8
    if not os.path.isfile(path):
        raise InputError(path, "no such file")
    size = os.path.getsize(path)
    if size != expected:
        raise InputError(
            path,
            f"is {size} bytes; {os.path.basename(txt)} declares {width}x{height} pixels of {bits} bits, {expected} bytes",
        )
    return meta, txt, (height, width, bits)


def _read_raw_txt(path: str) -> tuple[np.ndarray, dict, tuple[float, float], str]:
    """A packed ``.RAW`` frame and its ``.TXT`` (:func:`_raw_txt_metadata`): uint16 [H, W] values,
    the metadata, (black, white) levels and Bayer pattern."""
    meta, txt, (height, width, bits) = _raw_txt_metadata(path)
    with open(path, "rb") as fh:
        data = fh.read(height * width * bits // 8)
    levels = (frame_level(meta, "black", 0.0, txt), frame_level(meta, "white", 2**bits - 1, txt))
    return (
        unpack_raw(data, width, height, bits, path),
        meta,
        levels,
        _bayer_from_metadata(meta, txt),
    )


#: Largest ``.TXT`` metadata file read (bytes).
METADATA_TEXT_BYTES = 16 * 2**20


def lens_steps(meta: dict) -> tuple[float, float] | None:
    """The main lens's ``(zoomStep, focusStep)`` from frame metadata, or None without them."""
    zoom, focus = find_key(meta, "zoomStep"), find_key(meta, "focusStep")
    if all(finite_number(v) for v in (zoom, focus)):
        return float(zoom), float(focus)
    return None


def choose_white(raw: Raw, folder: str) -> tuple[str, dict]:
    """The white image of a folder (``.RAW`` + ``.TXT`` pairs, ``.lfp``, ``.lfr``) taken at the zoom
    and focus steps nearest the raw's (zoom first: it moves the micro-images more), and what was
    compared: ``{"raw_steps", "chosen_steps", "candidates"}``.

    Raises:
        InputError: no white images in the folder, or the raw or a white image without steps.
    """
    names = sorted(
        n
        for n in os.listdir(folder)
        if n.lower().endswith((".raw", ".lfp", ".lfr")) and os.path.isfile(os.path.join(folder, n))
    )
    if not names:
        raise InputError(folder, "no white images (.RAW with .TXT, .lfp or .lfr) in the folder")
    wanted = lens_steps(raw.metadata)
    if wanted is None:
        raise InputError(
            raw.path,
            "the raw's metadata holds no zoomStep and focusStep to choose a white image by (give --white a file)",
        )
    steps = {}
    for name in names:
        path = os.path.join(folder, name)
        meta = (
            _raw_txt_metadata(path)[0]
            if name.lower().endswith(".raw")
            else read_lfp(path).raw_frame()[1]
        )
        found = lens_steps(meta)
        if found is None:
            raise InputError(path, "white image metadata without zoomStep and focusStep")
        steps[name] = found
    best = min(steps, key=lambda n: (abs(steps[n][0] - wanted[0]), abs(steps[n][1] - wanted[1]), n))
    return os.path.join(folder, best), {
        "raw_steps": list(wanted),
        "chosen": best,
        "chosen_steps": list(steps[best]),
        "candidates": {n: list(v) for n, v in steps.items()},
    }


def colour_correction(
    raw_meta: dict, white_meta: dict, path: str
) -> tuple[np.ndarray, np.ndarray, dict]:
    """The camera's colour correction from the metadata: the 3×3 matrix from sensor RGB to linear
    sRGB (``ccmRgbToSrgbArray`` of F01 files, ``ccm`` of Illum files; identity where absent) and the
    white-balance gains (r, gr, gb, b: ``whiteBalanceGain`` of F01 files, ``awb/computed/gain`` of
    Illum files) of the raw relative to the white
    image's own (dividing by the white image already balanced the sensor to the white image's
    light), and a report. The metadata's ``gamma`` is recorded, not applied (lfsynth keeps views
    linear and writes sRGB itself).

    Raises:
        InputError: a matrix that is not 9 finite numbers, or gains that are not positive numbers.
    """
    found = find_key(raw_meta, "ccmRgbToSrgbArray")
    found = find_key(raw_meta, "ccm") if found is None else found
    matrix = np.eye(3)
    if found is not None:
        values = (
            np.asarray(found, dtype=object).ravel()
            if isinstance(found, list)
            else np.array([], dtype=object)
        )
        if len(values) != 9 or not all(finite_number(v) for v in values):
            raise InputError(
                path, f"colour matrix in the metadata is {shown(found)} (9 finite numbers expected)"
            )
        matrix = np.array([float(v) for v in values]).reshape(3, 3)

    def gains(meta: dict) -> np.ndarray:
        doc = find_key(meta, "whiteBalanceGain")
        if doc is None:
            awb = find_key(meta, "awb")
            computed = awb.get("computed") if isinstance(awb, dict) else None
            doc = computed.get("gain") if isinstance(computed, dict) else None
        if doc is None:
            return np.ones(3)
        if not isinstance(doc, dict) or not all(
            finite_number(doc.get(k)) and doc.get(k) > 0 for k in ("r", "b")
        ):
            raise InputError(
                path,
                f"white-balance gains in the metadata are {shown(doc)} (positive r, gr, gb, b expected)",
            )
        green = [doc[k] for k in ("gr", "gb") if finite_number(doc.get(k)) and doc.get(k) > 0] or [
            1.0
        ]
        return np.array([float(doc["r"]), float(np.mean(green)), float(doc["b"])])

    balance = gains(raw_meta) / gains(white_meta)
    report = {
        "matrix": matrix.tolist(),
        "matrix_from": "metadata" if found is not None else "identity",
        "white_balance": balance.tolist(),
        "gamma_recorded": find_key(raw_meta, "gamma"),
    }
    return matrix, balance, report


def _read_image_raw(path: str) -> tuple[np.ndarray, tuple[float, float]]:
    """[H, W] values of a one-channel PNG/TIFF raw (its header checked before decoding) and the
    default (black, white) levels: 0 and the dtype's largest code (1.0 for float images)."""
    from lfsynth.core.images import read_image

    values = read_image(path)
    if values.ndim == 3:
        if values.shape[2] != 1:
            raise InputError(
                path,
                f"a lenslet raw is one channel (a Bayer mosaic), got {values.shape[2]} channels",
            )
        values = values[..., 0]
    if np.issubdtype(values.dtype, np.integer):
        return values, (0.0, float(np.iinfo(values.dtype).max))
    if not np.isfinite(values).all():
        raise InputError(path, "the raw holds non-finite values (NaN or infinity)")
    return values, (0.0, 1.0)


def demosaic(mosaic: np.ndarray, bayer: str) -> np.ndarray:
    """float32 [H, W, 3] RGB from a float [H, W] Bayer mosaic (OpenCV bilinear, 16-bit)."""
    import cv2

    if bayer == "none":
        return np.repeat(np.asarray(mosaic, np.float32)[..., None], 3, axis=2)
    scaled = np.clip(np.asarray(mosaic, np.float32) / 4.0 * 65535.0, 0, 65535).astype(
        np.uint16
    )  # headroom for values above 1
    rgb = cv2.cvtColor(scaled, getattr(cv2, BAYER_CODES[bayer]))
    return rgb.astype(np.float32) * (4.0 / 65535.0)


def rect_columns(grid: LensletGrid) -> np.ndarray:
    """float64 [M] grid-frame x positions (px) of the rectangular output columns: spacing
    ``pitch·√3/2`` from half a pitch on, so every column lies between lenslets of both parities."""
    spacing = grid.pitch_px * SQRT3_2
    span = (grid.cols - 1) * grid.pitch_px - 0.5 * grid.pitch_px
    return 0.5 * grid.pitch_px + spacing * np.arange(int(math.floor(span / spacing)) + 1)


def hex_to_rect(samples: np.ndarray, grid: LensletGrid, order: int = 3) -> np.ndarray:
    """Resample per-lenslet values [rows, cols, ...] to the rectangular lattice [rows, M, ...]:
    each row is interpolated (spline of ``order``, cubic by default) at :func:`rect_columns` (rows
    are already equally spaced)."""
    from scipy.ndimage import map_coordinates

    x = rect_columns(grid)
    rows = samples.shape[0]
    parity = np.mod(np.arange(rows) + grid.row_shift, 2)
    j = (
        x[None, :] / grid.pitch_px - 0.5 * parity[:, None]
    )  # fractional column of every output sample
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


def default_views(grid: LensletGrid) -> int:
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


def decode(
    raw: Raw,
    white: Raw,
    views: int | None = None,
    flip: bool = False,
    grid: LensletGrid | None = None,
    on_view=None,
    dark: Raw | None = None,
) -> tuple[np.ndarray, np.ndarray, LensletGrid, dict]:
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
    from scipy.ndimage import map_coordinates

    if raw.image.shape != white.image.shape:
        raise InputError(
            white.path,
            f"white image is {size_text(*white.image.shape[:2])}, the raw {size_text(*raw.image.shape[:2])}",
        )
    report = {}
    if dark is not None:
        if dark.image.shape != raw.image.shape:
            raise InputError(
                dark.path,
                f"dark frame is {size_text(*dark.image.shape[:2])}, the raw {size_text(*raw.image.shape[:2])}",
            )
        hot = hot_pixels(dark.image)
        raw = Raw(dark_corrected(raw.image, dark.image, hot), raw.bayer, raw.metadata, raw.path)
        white = Raw(
            dark_corrected(white.image, dark.image, hot), white.bayer, white.metadata, white.path
        )
        report["dark"] = {"path": os.path.abspath(dark.path), "hot_pixels": int(hot.sum())}
    white_mono = (
        demosaic(white.image, white.bayer).mean(axis=2) if white.bayer != "none" else white.image
    )
    if grid is None:
        grid, fitted = calibrate_white(white_mono, white.path)
        report.update(fitted)
    norm = max(float(np.percentile(white.image, 99.5)), 1e-6)
    white_n = white.image / norm
    ratio = np.where(white_n > 0.05, raw.image / np.maximum(white_n, 1e-6), 0.0).astype(np.float32)
    planes = [
        np.ascontiguousarray(plane) for plane in np.moveaxis(demosaic(ratio, raw.bayer), 2, 0)
    ]  # one copy, not one per view
    del ratio
    weight_image = np.clip(white_mono / max(float(np.percentile(white_mono, 99.5)), 1e-6), 0, 1)
    n = views or default_views(grid)
    if n < 1 or n % 2 == 0 or n > grid.pitch_px:
        raise InputError(
            raw.path,
            f"{n} views per axis: expected an odd number up to the lenslet pitch ({grid.pitch_px:.1f} px)",
        )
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
            if grid.tiling == "square":
                view, wv = np.maximum(samples, 0.0), wts
            else:
                view = np.maximum(
                    hex_to_rect(samples, grid), 0.0
                )  # cubic splines ring at the sensor edge
                wv = hex_to_rect(wts[..., None], grid, order=1)[
                    ..., 0
                ]  # linear: weights stay in [0, 1]
            if out is None:
                out = np.zeros((n, n, *view.shape), np.float32)
                weights = np.zeros((n, n, *wv.shape), np.float32)
            out[v, h], weights[v, h] = view, wv
            if on_view is not None:
                on_view(v, h)
    return out, weights, grid, report


def camera_for(grid: LensletGrid, n: int, resolution: tuple[int, int], meta: dict):
    """The camera grid of the decoded views and how it was found.

    From the metadata alone (main-lens focal length and f-number, pixel pitch; defaults where a
    key is missing, named in the second value): each view is a pinhole at one sample of the
    aperture, a pixel is one lenslet row spacing, and zero disparity is put at infinity (the main
    lens's focus distance is not read from the metadata)."""
    from lfsynth.core.camera import CameraGrid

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
    frame (``dark_path``) is subtracted from raw and white image, hot pixels filled (:func:`decode`).
    ``colour``: the metadata's colour matrix and white balance (:func:`colour_correction`)."""
    from lfsynth.core.color import srgb_from_linear
    from lfsynth.core.job import LightFieldJob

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
        if os.path.isdir(
            white_path
        ):  # a camera's white-image set: the one of the raw's zoom and focus
            white_path, white_choice = choose_white(raw, white_path)
        white = read_raw(white_path, black, white_level, bayer)
        dark = read_raw(dark_path, black, white_level, bayer) if dark_path else None
    with job.timed("decode"):
        lf, weights, grid, report = decode(raw, white, views, flip, on_view=on_view, dark=dark)
    if colour:
        matrix, balance, report["colour"] = colour_correction(
            raw.metadata, white.metadata, raw_path
        )
        lf = np.maximum(
            np.einsum("ij,...j->...i", matrix, lf * balance.astype(np.float32)), 0.0
        ).astype(np.float32)
    n = lf.shape[0]
    camera, camera_from = camera_for(grid, n, lf.shape[2:4], raw.metadata)
    if tuple(camera.resolution) != tuple(lf.shape[2:4]) or camera.grid != (n, n):
        camera = camera.replace(grid=(n, n), resolution=tuple(lf.shape[2:4]))
    provenance = {
        "format": "lytro",
        "source": os.path.abspath(raw_path),
        "white": os.path.abspath(white_path),
        "white_choice": white_choice,
        "bayer": raw.bayer,
        "flip": flip,
        "lenslet_grid": grid.to_dict(),
        "calibration": report,
        "camera_from": camera_from,
    }
    job.provenance.update(provenance)
    with job.writer(
        camera,
        source="lytro",
        scene=os.path.splitext(os.path.basename(raw_path))[0],
        category="capture",
        linear_dtype=np.float16,
    ) as writer:
        for v, h in writer.pending():
            writer.write_view(v, h, srgb_from_linear(lf[v, h]), linear=lf[v, h])
        writer.write_extra("capture/weight", weights)
    return job.out, provenance
