"""Views that agree with each other: every view's diffuse pixels averaged with what the other views
of the light field rendered of the same surface point (``--cross-view``).

A Lambertian surface point has one radiance, whichever view sees it, so every view that sees it
holds an independent Monte Carlo estimate of the same value; their mean has the noise of all
their samples together and is, like the converged light field, the same in every view. The exact
ground truth says where the point lies in each view: a pixel ``p`` of view ``t`` with disparity
``d`` lies at ``p - d · (s - t)`` (rows by the vertical, columns by the horizontal view step) in
view ``s``, and view ``s`` sees the same point there when its own disparity there equals ``d``
within :data:`SAME_POINT_PX` (parallel cameras: a point has one disparity in all views);
otherwise something occludes it.

Only pixels whose radiance does not depend on the view take part (``usable``: diffuse, valid, off
the ground truth's edges, where a pixel mixes two surfaces); glossy, mirror and glass pixels and
edges keep their own estimate. A source view is sampled with bicubic interpolation at the
sub-pixel position, where the whole 4×4 support is usable, weighted by the samples it holds.
Interpolation blurs a little what a view's pixel grid resolved (docs/rendering.md, "Views that
agree": the estimators' metrics against a converged reference).
"""

from __future__ import annotations

import cv2
import numpy as np

#: Largest difference (px) between a pixel's disparity and the source view's at its position for
#: the source to see the same surface point.
SAME_POINT_PX = 0.05


def cross_view_mean(
    linear: np.ndarray,
    disparity: np.ndarray,
    usable: np.ndarray,
    samples: np.ndarray | None = None,
    noise: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Every view's usable pixels as the sample-weighted mean of all views' estimates of their
    surface point.

    Args:
        linear: float [V, H, Y, X, 3] linear radiance (each view the mean of its samples).
        disparity: float [V, H, Y, X] the layer-0 ground-truth disparity (px per view step;
            NaN where nothing is hit).
        usable: bool [V, H, Y, X] pixels whose radiance is the same from every view (diffuse,
            valid, off edges).
        samples: [V, H, Y, X] samples each pixel got (the weights; None: equal).
        noise: float [V, H, Y, X] each pixel's noise (8-bit DN), or None.

    Returns:
        ``(linear, noise, replaced)``: float32 [V, H, Y, X, 3] with every usable pixel that
        another view sees replaced by the mean; float32 [V, H, Y, X] the noise of the result
        (``sqrt(sum w² σ²) / sum w`` of the estimates' noise, None without ``noise``); bool
        [V, H, Y, X] the pixels replaced.
    """
    V, H, Y, X = disparity.shape
    weights = np.ones((V, H, Y, X), np.float32) if samples is None else samples.astype(np.float32)
    weights = np.where(usable, weights, 0.0).astype(np.float32)
    # a source pixel serves when the interpolation's whole 4x4 support is usable
    inner = np.stack(
        [cv2.erode(u.astype(np.uint8), np.ones((5, 5), np.uint8)) for u in usable.reshape(-1, Y, X)]
    ).reshape(V, H, Y, X)
    sources = np.where(inner > 0, weights, 0.0).astype(np.float32)
    d_all = np.nan_to_num(np.asarray(disparity, np.float32), nan=-1e6)
    variance = None if noise is None else np.asarray(noise, np.float32) ** 2  # NaN: unmeasured
    ys, xs = np.mgrid[0:Y, 0:X].astype(np.float32)
    out = np.asarray(linear, np.float32).copy()
    out_noise = None if noise is None else np.asarray(noise, np.float32).copy()
    replaced = np.zeros((V, H, Y, X), bool)
    for v, h in np.ndindex(V, H):
        here = usable[v, h]
        if not here.any():
            continue
        d = d_all[v, h]
        total = out[v, h].astype(np.float64) * weights[v, h][..., None]
        weight = weights[v, h].astype(np.float64)
        spread = None if variance is None else (weights[v, h] ** 2 * variance[v, h]).astype(float)
        others = np.zeros((Y, X), bool)
        for sv, sh in np.ndindex(V, H):
            if (sv, sh) == (v, h):
                continue
            map_y = ys - d * (sv - v)
            map_x = xs - d * (sh - h)
            seen = _remap(d_all[sv, sh], map_x, map_y, cv2.INTER_LINEAR, -1e6)
            w = _remap(sources[sv, sh], map_x, map_y, cv2.INTER_NEAREST, 0.0)
            w = np.where(here & (np.abs(seen - d) <= SAME_POINT_PX), w, 0.0)
            if not w.any():
                continue
            colour = _remap(linear[sv, sh], map_x, map_y, cv2.INTER_CUBIC, 0.0)
            total += np.maximum(colour, 0.0) * w[..., None]
            weight += w
            others |= w > 0
            if spread is not None:
                spread += w**2 * _remap(variance[sv, sh], map_x, map_y, cv2.INTER_NEAREST, 0.0)
        done = here & others
        safe = np.maximum(weight, 1e-12)
        out[v, h][done] = (total / safe[..., None])[done]
        if spread is not None:
            out_noise[v, h][done] = (np.sqrt(spread) / safe)[done]
        replaced[v, h] = done
    return out, out_noise, replaced


def usable_pixels(gt: dict, material_classes) -> np.ndarray:
    """bool [..., Y, X]: the pixels whose radiance is the same from every view: valid, diffuse,
    off the edges (``gt``: ``valid``, ``edges`` and ``material`` arrays of one shape)."""
    diffuse = list(material_classes).index("diffuse")
    return gt["valid"] & ~gt["edges"] & (gt["material"] == diffuse)


def _remap(image: np.ndarray, map_x, map_y, interpolation: int, border: float) -> np.ndarray:
    return cv2.remap(
        np.ascontiguousarray(image, np.float32),
        map_x,
        map_y,
        interpolation,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border,
    )
