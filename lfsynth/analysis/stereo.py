"""Multi-view stereo baseline: a cost volume over disparity labels, SAD against the centre view.

For label d every other view (v, h) is resampled at ``(x - d (h - ch), y - d r (v - cv))`` (r =
by/bx) onto the centre view; the absolute differences, summed over colour channels and views
and box-filtered over a window, are the cost. Winner takes all, refined by a parabola through
the neighbouring labels; confidence = 1 - best / second-best cost of non-adjacent labels.
"""

from __future__ import annotations

import numpy as np

from lfsynth.analysis.estimate import Estimate, as_float, baseline_ratio


def stereo(
    views,
    camera=None,
    *,
    disparity_range: tuple[float, float] = (-4.0, 4.0),
    labels: int = 64,
    window: int = 5,
    all_views: bool = False,
) -> Estimate:
    """Centre-view disparity by plane sweep over ``labels`` values in ``disparity_range``, using
    the crosshair (centre row and column) or ``all_views``."""
    import cv2

    views = as_float(views)
    V, H, Y, X, _ = views.shape
    cv, ch = V // 2, H // 2
    ratio = baseline_ratio(camera)
    centre = views[cv, ch]
    others = [
        (v, h)
        for v in range(V)
        for h in range(H)
        if (v, h) != (cv, ch) and (all_views or v == cv or h == ch)
    ]
    values = np.linspace(disparity_range[0], disparity_range[1], labels).astype(np.float32)
    ys, xs = np.mgrid[0:Y, 0:X].astype(np.float32)
    cost = np.empty((labels, Y, X), np.float32)
    for k, d in enumerate(values):
        total = np.zeros((Y, X), np.float32)
        for v, h in others:
            warped = cv2.remap(
                views[v, h],
                xs - d * (h - ch),
                ys - d * ratio * (v - cv),
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
            total += np.abs(warped.reshape(centre.shape) - centre).sum(-1)
        cost[k] = cv2.boxFilter(
            total, -1, (window, window), normalize=True, borderType=cv2.BORDER_REFLECT
        )
    best = np.argmin(cost, axis=0)
    c0 = np.take_along_axis(cost, best[None], 0)[0]
    lower = np.take_along_axis(cost, np.maximum(best - 1, 0)[None], 0)[0]
    upper = np.take_along_axis(cost, np.minimum(best + 1, labels - 1)[None], 0)[0]
    curvature = lower - 2 * c0 + upper
    offset = np.where(
        (best > 0) & (best < labels - 1) & (curvature > 1e-12),
        0.5 * (lower - upper) / np.maximum(curvature, 1e-12),
        0.0,
    )
    step = values[1] - values[0] if labels > 1 else 0.0
    disparity = values[best] + np.clip(offset, -0.5, 0.5) * step
    masked = cost.copy()
    for delta in (-1, 0, 1):
        idx = np.clip(best + delta, 0, labels - 1)[None]
        np.put_along_axis(masked, idx, np.inf, 0)
    second = masked.min(axis=0)
    confidence = np.where(np.isfinite(second), 1.0 - c0 / np.maximum(second, 1e-12), 0.0)
    options = {
        "disparity_range": list(disparity_range),
        "labels": labels,
        "window": window,
        "all_views": all_views,
    }
    return Estimate(
        disparity.astype(np.float32),
        np.clip(confidence, 0, 1).astype(np.float32),
        method="stereo",
        options=options,
    )
