"""Colour encodings: linear radiance <-> sRGB (IEC 61966-2-1 transfer function)."""

from __future__ import annotations

import numpy as np


def srgb_from_linear(linear: np.ndarray) -> np.ndarray:
    """uint8 sRGB from linear values (float, any shape); clipped to [0, 1], rounded to nearest."""
    return np.round(srgb_encoded(linear) * 255.0).astype(np.uint8)


def srgb_encoded(linear: np.ndarray) -> np.ndarray:
    """float32 sRGB code values in [0, 1] (not quantised) from linear values, clipped to [0, 1]."""
    x = np.clip(np.asarray(linear, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055).astype(
        np.float32
    )


def linear_from_srgb(srgb: np.ndarray) -> np.ndarray:
    """float32 linear values in [0, 1] from sRGB (uint8 in 0..255, or float in [0, 1])."""
    x = np.asarray(srgb)
    x = x.astype(np.float32) / 255.0 if x.dtype == np.uint8 else x.astype(np.float32)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4)).astype(np.float32)
