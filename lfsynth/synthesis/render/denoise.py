"""OpenImageDenoise on linear HDR views, guided by albedo and normals (the ``pyoidn`` package).

Both backends deliver the guides: Mitsuba through an ``aov`` integrator (``albedo``, shading
normal) rendered once per view, Cycles through its denoising-data passes with every pass. Denoising
runs here, on the mean of the samples, not inside a renderer, so that both backends are denoised by
the same filter and the noise of the result can be measured between two independently denoised
halves (:mod:`lfsynth.synthesis.render.sampling`). Where the denoiser bends the light field is
measured in ``benchmarks/denoise.py`` and documented in docs/rendering.md, "Image quality".
"""

from __future__ import annotations

import numpy as np

from lfsynth.core import signals


def denoise(
    color: np.ndarray, albedo: np.ndarray | None = None, normal: np.ndarray | None = None
) -> np.ndarray:
    """float32 [Y, X, 3] denoised linear radiance.

    Args:
        color: float [Y, X, 3] linear HDR radiance (non-negative).
        albedo: float [Y, X, 3] first-hit albedo in [0, 1], or None.
        normal: float [Y, X, 3] world-space shading normals in [-1, 1], or None (needs ``albedo``).
    """
    import pyoidn

    def prepared(image, low=0.0, high=None):
        image = np.nan_to_num(np.asarray(image, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        return np.ascontiguousarray(np.clip(image, low, high))

    guides = {}
    if albedo is not None:
        guides["albedo"] = prepared(albedo, 0.0, 1.0)
        if normal is not None:
            guides["normal"] = prepared(normal, -1.0, 1.0)
    return np.asarray(
        pyoidn.denoise(prepared(color), hdr=True, quality="high", **guides), np.float32
    )


def available() -> str | None:
    """None when the denoiser can run, else why not (one line)."""
    try:
        import pyoidn  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any failure to load the native library
        signals.raise_if_stopped()
        return f"OpenImageDenoise (pyoidn) cannot be loaded: {exc}"
    return None
