"""Separable Gaussian filters along any axis of a float32 array (OpenCV underneath)."""
from __future__ import annotations

import math

import numpy as np


def gaussian_kernels(sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """float32 1-D Gaussian and derivative-of-Gaussian kernels of scale ``sigma`` px, for
    correlation (as ``cv2.filter2D`` applies them): the derivative kernel maps a unit ramp to 1."""
    radius = max(1, int(math.ceil(3.0 * sigma)))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    dg = x * g
    dg /= (dg * x).sum()  # correlation with a unit ramp gives exactly 1
    return g.astype(np.float32), dg.astype(np.float32)


def filter_axis(a: np.ndarray, kernel: np.ndarray, axis: int, odd: bool = False) -> np.ndarray:
    """Correlate ``a`` with the 1-D ``kernel`` along ``axis``; float32 out.

    Borders are extended by reflection: even (mirror) by default, or odd (``2 a[0] - a[k]``,
    linear extrapolation) with ``odd`` — for filtering images along the short view axis, where a
    mirror would bend every EPI line at the first and last view.
    """
    import cv2

    a = np.ascontiguousarray(np.moveaxis(np.asarray(a, np.float32), axis, -1))
    shape = a.shape
    k = np.asarray(kernel, np.float32)
    pad = len(k) // 2
    flat = np.pad(a.reshape(-1, shape[-1]), ((0, 0), (pad, pad)), mode="reflect", reflect_type="odd" if odd else "even")
    out = cv2.filter2D(flat, cv2.CV_32F, k[None, :], borderType=cv2.BORDER_REFLECT)[:, pad : pad + shape[-1]]
    return np.moveaxis(out.reshape(shape), -1, axis)


def smooth(a: np.ndarray, sigma: float, axes, odd: bool = False) -> np.ndarray:
    """Gaussian smoothing of ``a`` with scale ``sigma`` along each of ``axes`` (sigma <= 0: none)."""
    if sigma <= 0:
        return np.asarray(a, np.float32)
    g, _ = gaussian_kernels(sigma)
    for axis in axes:
        a = filter_axis(a, g, axis, odd)
    return a


def derivative(a: np.ndarray, sigma: float, axis: int, other_axes=()) -> np.ndarray:
    """Gaussian derivative of an image stack ``a`` along ``axis`` at scale ``sigma``, smoothed
    along ``other_axes`` (odd border extension: gradients continue across the ends)."""
    g, dg = gaussian_kernels(sigma)
    out = filter_axis(a, dg, axis, odd=True)
    for other in other_axes:
        out = filter_axis(out, g, other, odd=True)
    return out
