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
    """Correlate ``a`` with the 1-D ``kernel`` along ``axis``; float32 out, same shape.

    The last two axes (image rows and columns) go through OpenCV with mirrored borders; any other
    axis (the short view axis) is a weighted sum of shifted slices, its ends extended by even
    reflection or, with ``odd``, by odd reflection ``2 a[0] - a[k]`` (linear extrapolation,
    so EPI lines do not bend at the first and last view). No array is transposed.
    """
    import cv2

    a = np.asarray(a, np.float32)
    axis = axis % a.ndim
    k = np.asarray(kernel, np.float32)
    r = len(k) // 2
    if axis >= a.ndim - 2:
        row = k[None, :] if axis == a.ndim - 1 else k[:, None]
        images = a.reshape(-1, *a.shape[-2:])
        if axis == a.ndim - 1:  # rows of all images at once
            flat = np.ascontiguousarray(images).reshape(-1, a.shape[-1])
            return cv2.filter2D(flat, cv2.CV_32F, row, borderType=cv2.BORDER_REFLECT_101).reshape(
                a.shape
            )
        out = np.empty_like(images)
        for i, image in enumerate(images):
            out[i] = cv2.filter2D(
                np.ascontiguousarray(image), cv2.CV_32F, row, borderType=cv2.BORDER_REFLECT_101
            )
        return out.reshape(a.shape)
    moved = np.moveaxis(a, axis, 0)
    n = moved.shape[0]
    index = np.arange(-r, n + r)
    mirrored = np.abs(index)
    mirrored = np.where(mirrored > n - 1, 2 * (n - 1) - mirrored, mirrored)
    mirrored = np.clip(mirrored, 0, n - 1)
    out = np.zeros_like(moved)
    for i in range(n):
        for j, weight in enumerate(k):
            if weight == 0:
                continue
            src = i + j - r
            if 0 <= src < n:
                out[i] += weight * moved[src]
            else:
                m = mirrored[src + r]
                if odd:  # 2 a[edge] - a[mirror]
                    edge = 0 if src < 0 else n - 1
                    out[i] += weight * (2.0 * moved[edge] - moved[m])
                else:
                    out[i] += weight * moved[m]
    return np.moveaxis(out, 0, axis)


def smooth(a: np.ndarray, sigma: float, axes, odd: bool = False) -> np.ndarray:
    """Gaussian smoothing of ``a`` with scale ``sigma`` along each of ``axes`` (sigma <= 0:
    none)."""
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
