"""Edge-weighted TV-L1 denoising of a disparity map (primal-dual, Chambolle & Pock 2011).

Minimises  sum g |grad u| + lam * sum w |u - f|  with edge weights g = exp(-alpha |grad I|^beta)
from the centre image I (smoothing stops at image edges) and data weights w (the estimator's
confidence), by the first-order primal-dual algorithm with step sizes tau = sigma = 1/sqrt(8).
"""

from __future__ import annotations

import numpy as np


def _grad(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gx = np.zeros_like(u)
    gy = np.zeros_like(u)
    gx[:, :-1] = u[:, 1:] - u[:, :-1]
    gy[:-1] = u[1:] - u[:-1]
    return gx, gy


def _div(px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Negative adjoint of :func:`_grad`."""
    d = np.zeros_like(px)
    d[:, 0] = px[:, 0]
    d[:, 1:-1] = px[:, 1:-1] - px[:, :-2]
    d[:, -1] = -px[:, -2]
    d[0] += py[0]
    d[1:-1] += py[1:-1] - py[:-2]
    d[-1] -= py[-2]
    return d


def edge_weights(image: np.ndarray, alpha: float = 10.0, beta: float = 0.8) -> np.ndarray:
    """float32 [Y, X] g = exp(-alpha |grad I|^beta) of a grey or colour image in [0, 1]."""
    grey = image.mean(-1) if image.ndim == 3 else image
    gx, gy = _grad(np.asarray(grey, np.float32))
    return np.exp(-alpha * np.hypot(gx, gy) ** beta).astype(np.float32)


def tv_l1(
    disparity: np.ndarray,
    image: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    lam: float = 1.0,
    iterations: int = 300,
    alpha: float = 10.0,
    beta: float = 0.8,
) -> np.ndarray:
    """float32 [Y, X] denoised disparity; NaN input pixels get data weight 0 (filled in)."""
    f = np.asarray(disparity, np.float32)
    known = np.isfinite(f)
    f = np.where(known, f, np.nanmedian(f) if known.any() else 0.0).astype(np.float32)
    w = (
        np.ones_like(f)
        if confidence is None
        else np.clip(np.nan_to_num(np.asarray(confidence, np.float32)), 0, 1)
    )
    w = np.where(known, w, 0.0).astype(np.float32)
    g = (
        np.ones_like(f)
        if image is None
        else edge_weights(np.asarray(image, np.float32), alpha, beta)
    )
    tau = sigma = np.float32(1.0 / np.sqrt(8.0))
    u = f.copy()
    u_bar = f.copy()
    px = np.zeros_like(f)
    py = np.zeros_like(f)
    for _ in range(int(iterations)):
        gx, gy = _grad(u_bar)
        px += sigma * gx
        py += sigma * gy
        norm = np.maximum(1.0, np.hypot(px, py) / np.maximum(g, 1e-6))
        px /= norm
        py /= norm
        z = u + tau * _div(px, py)
        t = tau * lam * w
        u_new = np.where(z - f > t, z - t, np.where(z - f < -t, z + t, f))
        u_bar = 2 * u_new - u
        u = u_new
    return u.astype(np.float32)
