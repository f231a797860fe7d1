"""What every estimator takes and returns.

An estimator is ``f(views, camera, **options) -> Estimate``: ``views`` float32 or uint8
[V, H, Y, X, C] (a :class:`LightField` gives them with :func:`load`), ``camera`` the grid (for
the vertical/horizontal baseline ratio). Disparity is in px per horizontal view step, the
lfsynth convention, positive in front of the focus plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lfsynth.core.camera import CameraGrid


@dataclass
class Estimate:
    """An estimator's result.

    Attributes:
        disparity: float32 [Y, X] for the centre view, or [V, H, Y, X] for all views (NaN = none).
        confidence: float32, same shape, in [0, 1] (higher = more reliable).
        layers: second-layer estimates ``{1: disparity}`` (double orientation), same shape.
        layer_valid: ``{1: bool mask}`` where the second layer was found.
        method: the estimator's name; options: the options it ran with.
    """

    disparity: np.ndarray
    confidence: np.ndarray
    layers: dict = field(default_factory=dict)
    layer_valid: dict = field(default_factory=dict)
    method: str = ""
    options: dict = field(default_factory=dict)


def load(lf) -> tuple[np.ndarray, CameraGrid]:
    """``(views float32 [V, H, Y, X, C] in [0, 1], camera)`` of an open :class:`LightField`."""
    views = lf.views()
    return views.astype(np.float32) / (255.0 if views.dtype == np.uint8 else 1.0), lf.camera


def as_float(views: np.ndarray, color: bool = True) -> np.ndarray:
    """float32 [V, H, Y, X, C] (uint8 scaled to [0, 1]; a missing channel axis added); with
    ``color=False`` one luma channel (Rec. 601 weights) instead of the colours."""
    views = np.asarray(views)
    if views.ndim == 4:
        views = views[..., None]
    if not color and views.shape[-1] >= 3:
        weights = np.array([0.299, 0.587, 0.114], np.float32) / (
            255.0 if views.dtype == np.uint8 else 1.0
        )
        return np.tensordot(views[..., :3], weights, axes=([-1], [0])).astype(np.float32)[..., None]
    return views.astype(np.float32) / 255.0 if views.dtype == np.uint8 else views.astype(np.float32)


def baseline_ratio(camera: CameraGrid | None) -> float:
    """by / bx: a vertical view step in units of a horizontal one (1 without a camera)."""
    if camera is None or camera.baseline_m[0] == 0:
        return 1.0
    return camera.baseline_m[1] / camera.baseline_m[0]
