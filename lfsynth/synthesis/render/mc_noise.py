"""Monte Carlo noise of a rendered view, measured from two independent half-sample images.

Two estimates ``a`` and ``b`` of the same pixel, from ``n_a`` and ``n_b`` samples with independent
seeds, differ only by noise: with per-sample variance ``s²``, ``E[(a - b)²] = s² (1/n_a + 1/n_b)``
while their sample-weighted mean has variance ``s² / (n_a + n_b)``. So the standard deviation of
the combined image is ``|a - b| · sqrt(n_a n_b) / (n_a + n_b)`` (``|a - b| / 2`` for equal
halves), without a reference and without assuming anything about the scene (docs/rendering.md,
"Image quality").

Noise is reported in 8-bit sRGB digital numbers (DN, 1/255 of the code range), the units in which
``/views`` is stored: both halves are encoded to sRGB first, so dark pixels, where the sRGB curve
is steep, weigh as much as an 8-bit viewer (and an estimator reading ``/views``) sees them. One
squared difference is a single, very noisy sample of the variance; the map averages it over the
three channels and a small window (:data:`WINDOW` px square).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfsynth.core.color import srgb_encoded

#: Side (px) of the square window the per-pixel variance estimate is averaged over: 3 channels ×
#: 49 pixels give the per-pixel figure a relative standard error of about 6%.
WINDOW = 7

#: The fraction of pixels a noise target applies to (the rest may be noisier: fireflies, caustics).
TARGET_QUANTILE = 0.99


def noise_map_dn(
    half_a: np.ndarray,
    half_b: np.ndarray,
    n_a: int | np.ndarray,
    n_b: int | np.ndarray,
    window: int = WINDOW,
) -> np.ndarray:
    """Per-pixel standard deviation of the combined image, in 8-bit sRGB DN.

    Args:
        half_a, half_b: float [Y, X, 3] linear radiance, the means of ``n_a`` and ``n_b`` samples
            rendered with independent seeds.
        n_a, n_b: samples of each half: one count for the view, or int [Y, X] per pixel
            (adaptive sampling).
        window: side of the averaging window (px, odd); 1 = no averaging.

    Returns:
        float32 [Y, X]: the noise of ``(n_a·a + n_b·b) / (n_a + n_b)`` after sRGB encoding, in DN.
        With per-pixel counts the window averages the variance of one sample (the scene's, smooth
        across pixels) and each pixel divides it by its own count.
    """
    from scipy.ndimage import uniform_filter

    n_a = np.asarray(n_a, np.float64)
    n_b = np.asarray(n_b, np.float64)
    if np.any(n_a < 1) or np.any(n_b < 1):
        raise ValueError(f"both halves need samples, got {n_a.min():g} and {n_b.min():g}")
    diff = (srgb_encoded(half_a) - srgb_encoded(half_b)) * np.float32(255.0)
    # E[diff²] = s² (1/n_a + 1/n_b): the variance of one sample
    per_sample = np.mean(diff.astype(np.float64) ** 2, axis=-1) / (1.0 / n_a + 1.0 / n_b)
    if window > 1:
        per_sample = uniform_filter(per_sample, size=window, mode="reflect")
    return np.sqrt(np.maximum(per_sample / (n_a + n_b), 0.0)).astype(np.float32)


@dataclass(frozen=True)
class NoiseFigures:
    """A view's noise in 8-bit sRGB DN: the :data:`TARGET_QUANTILE` quantile of its noise map
    (what a noise target is met by), its median and its root mean square."""

    p99: float
    median: float
    rms: float

    @classmethod
    def of(cls, noise_map: np.ndarray) -> NoiseFigures:
        values = np.asarray(noise_map, np.float64).ravel()
        return cls(
            float(np.quantile(values, TARGET_QUANTILE)),
            float(np.median(values)),
            float(np.sqrt(np.mean(values**2))),
        )

    @classmethod
    def unknown(cls) -> NoiseFigures:
        """A view rendered in one pass (1 spp): no second half to measure against."""
        return cls(float("nan"), float("nan"), float("nan"))
