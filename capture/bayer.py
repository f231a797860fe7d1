"""Bayer colour-filter patterns of lenslet and focused plenoptic raws, and demosaicing.

A pattern names the colours of the top-left 2×2 tile row by row (``bggr``: blue top left, then
green; green, red below); ``none`` is a monochrome sensor.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from lfsynth.core.errors import InputError


class Bayer(StrEnum):
    """A Bayer pattern by the colour of the top-left pixel and its right neighbour."""

    BGGR = "bggr"
    RGGB = "rggb"
    GRBG = "grbg"
    GBRG = "gbrg"
    NONE = "none"


#: OpenCV demosaicing codes by the colour of the top-left pixel and its right neighbour.
BAYER_CODES = {
    Bayer.BGGR: "COLOR_BayerRG2RGB",
    Bayer.RGGB: "COLOR_BayerBG2RGB",
    Bayer.GRBG: "COLOR_BayerGB2RGB",
    Bayer.GBRG: "COLOR_BayerGR2RGB",
}


def bayer_pattern(value, path: str) -> Bayer:
    """``value`` as a :class:`Bayer` pattern (a colour one or ``none``).

    Raises:
        InputError: naming ``path``, for any other value.
    """
    if not isinstance(value, str) or value not in tuple(Bayer):
        raise InputError(
            path, f"unknown Bayer pattern {value!r} ({', '.join(BAYER_CODES)} or none)"
        )
    return Bayer(value)


def demosaic(mosaic: np.ndarray, bayer: str) -> np.ndarray:
    """float32 [H, W, 3] RGB from a float [H, W] Bayer mosaic (OpenCV bilinear, 16-bit)."""
    import cv2

    if bayer == Bayer.NONE:
        return np.repeat(np.asarray(mosaic, np.float32)[..., None], 3, axis=2)
    # headroom for values above 1
    scaled = np.clip(np.asarray(mosaic, np.float32) / 4.0 * 65535.0, 0, 65535).astype(np.uint16)
    rgb = cv2.cvtColor(scaled, getattr(cv2, BAYER_CODES[bayer]))
    return rgb.astype(np.float32) * (4.0 / 65535.0)
