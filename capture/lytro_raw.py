"""Lenslet raws as Lytro cameras and lab sensors write them, and what their metadata says.

:func:`read_raw` reads an LFP/LFR container (:mod:`.lfp`), a packed ``.RAW`` with its ``.TXT``
metadata (how Lytro cameras keep their white images), or a 16-bit PNG/TIFF image, and
normalises it by its black and white levels; :func:`choose_white` picks the white image of a
camera's set by the lens's zoom and focus steps; :func:`colour_correction` reads the colour
matrix and white balance.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from lfsynth.capture.bayer import Bayer, bayer_pattern
from lfsynth.capture.lfp import (
    find_key,
    finite_number,
    frame_layout,
    frame_level,
    read_lfp,
    unpack_raw,
)
from lfsynth.core import limits
from lfsynth.core.errors import InputError, shown
from lfsynth.core.images import read_image
from lfsynth.core.jsontext import parse_json


@dataclass
class Raw:
    """A normalised lenslet raw: float32 [H, W] in [0, 1] (black → 0, white level → 1), its Bayer
    pattern (``bggr`` … or ``none`` for monochrome), the frame metadata and where it came from."""

    image: np.ndarray
    bayer: Bayer
    metadata: dict
    path: str


def _bayer_from_metadata(meta: dict, path: str) -> Bayer:
    """The Bayer pattern named by the metadata's ``upperLeftPixel`` (``bggr`` where absent)."""
    upper_left = find_key(meta, "upperLeftPixel")
    if upper_left is None:
        return Bayer.BGGR
    # Lytro tiles are "r,gr:gb,b"; the upper-left pixel names the phase
    phases = {"b": Bayer.BGGR, "r": Bayer.RGGB, "gr": Bayer.GRBG, "gb": Bayer.GBRG}
    if not isinstance(upper_left, str) or upper_left.lower() not in phases:
        raise InputError(
            path,
            f"unknown Bayer phase upperLeftPixel={shown(upper_left)} "
            f"(one of {', '.join(phases)} expected)",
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
        meta, pattern = {}, Bayer.BGGR
    black = levels[0] if black is None else black
    white = levels[1] if white is None else white
    pattern = bayer_pattern(bayer or pattern, path)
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
            f"is {size} bytes; {os.path.basename(txt)} declares {width}x{height} pixels of "
            f"{bits} bits, {expected} bytes",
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
            "the raw's metadata holds no zoomStep and focusStep to choose a white image by "
            "(give --white a file)",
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
                f"white-balance gains in the metadata are {shown(doc)} "
                "(positive r, gr, gb, b expected)",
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
