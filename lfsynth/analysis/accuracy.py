"""Accuracy, completeness and F1 of a reconstruction against registered ground truth
(``lfsynth.analysis.accuracy``: part of the analysis layer since issue 30; formerly
``groundtruth/evaluate.py``).

The measures of the ETH3D benchmark (Schöps et al., CVPR 2017), at a tolerance ``τ``:

- **accuracy**: the fraction of reconstruction points within ``τ`` of the ground truth;
- **completeness**: the fraction of ground-truth points within ``τ`` of the reconstruction;
- **F1**: their harmonic mean, ``2 a c / (a + c)`` (0 when both are 0).

Distances are Euclidean, to the nearest point of the other set. The ground truth is the
registered scan as a view of the light field sees it: its depth back-projected at the pixels
where it is valid (the validity mask: hits on scan data, away from edges, hole fills and
grazing angles). Reconstruction points count only where they fall on such pixels of the
view — ETH3D likewise ignores points in space its scans did not observe. Unlike ETH3D, the
points are not thinned on a voxel grid: both sets are per-pixel samples of one view, of
comparable density.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField

#: Default tolerances (m).
TOLERANCES_M = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05)


def accuracy_completeness(
    reconstruction: np.ndarray, truth: np.ndarray, tolerances_m=TOLERANCES_M
) -> list[dict]:
    """Per tolerance ``{"tolerance_m", "accuracy", "completeness", "f1"}`` for point sets
    float64 [N, 3] and [M, 3] (m, one frame); an empty set scores 0."""
    from scipy.spatial import cKDTree

    reconstruction = np.asarray(reconstruction, np.float64).reshape(-1, 3)
    truth = np.asarray(truth, np.float64).reshape(-1, 3)
    if len(reconstruction) and len(truth):
        to_truth = cKDTree(truth).query(reconstruction, workers=-1)[0]
        to_reconstruction = cKDTree(reconstruction).query(truth, workers=-1)[0]
    else:
        to_truth = to_reconstruction = np.zeros(0)
    rows = []
    for tau in tolerances_m:
        a = float(np.mean(to_truth <= tau)) if len(to_truth) else 0.0
        c = float(np.mean(to_reconstruction <= tau)) if len(to_reconstruction) else 0.0
        rows.append(
            {
                "tolerance_m": float(tau),
                "accuracy": a,
                "completeness": c,
                "f1": 2 * a * c / (a + c) if a + c > 0 else 0.0,
            }
        )
    return rows


@dataclass(frozen=True)
class ViewTruth:
    """The registered ground truth of one view: ``depth`` float32 [Y, X] (m), ``valid`` bool
    [Y, X], the ``camera`` and the view ``(v, h)``."""

    depth: np.ndarray
    valid: np.ndarray
    camera: CameraGrid
    view: tuple[int, int]

    @classmethod
    def of(cls, lf, view: tuple[int, int]) -> ViewTruth:
        """The GT of ``view`` of an open :class:`lfsynth.core.lightfield.LightField`."""
        return cls(lf.gt("depth", *view), lf.gt("valid", *view), lf.camera, tuple(view))

    def points(self, mask: np.ndarray | None = None) -> np.ndarray:
        """float64 [M, 3] world points (m) of the valid pixels (and ``mask``)."""
        keep = self.valid if mask is None else self.valid & mask
        return _back_projected(self.depth, keep, self.camera, self.view)


def read_truth(path: str, view: tuple[int, int] | None = None) -> ViewTruth:
    """The registered GT of ``view`` (default the centre view) of a light-field file."""
    with LightField(path) as lf:
        camera = lf.camera
        view = tuple(view) if view is not None else camera.center_view
        if "depth" not in lf.gt_names() or "valid" not in lf.gt_names():
            raise InputError(
                path,
                "holds no registered ground truth (depth and valid); make it with lfsynth "
                "groundtruth register",
            )
        if not (0 <= view[0] < camera.grid[0] and 0 <= view[1] < camera.grid[1]):
            raise InputError(
                path, f"has no view {view[0]},{view[1]} (grid {camera.grid[0]}x{camera.grid[1]})"
            )
        if lf.gt_coverage("depth") == "reference" and view != camera.center_view:
            raise InputError(
                path,
                "holds ground truth for the centre view "
                f"{camera.center_view[0]},{camera.center_view[1]} only",
            )
        return ViewTruth.of(lf, view)


def evaluate_depth(truth: ViewTruth, depth: np.ndarray, tolerances_m=TOLERANCES_M) -> dict:
    """Scores of a depth map (float [Y, X] planar depth, m, of the truth's view; NaN/inf =
    no estimate): accuracy over the estimated pixels where the truth is valid, completeness
    over the valid pixels. Also the per-pixel absolute depth error (float32 [Y, X], m, NaN
    outside) under ``error_m``."""
    depth = np.asarray(depth, np.float64)
    if depth.shape != truth.depth.shape:
        raise ValueError(f"depth map {depth.shape} does not match the view {truth.depth.shape}")
    estimated = np.isfinite(depth) & (depth > 0)
    reconstruction = _back_projected(depth, estimated & truth.valid, truth.camera, truth.view)
    rows = accuracy_completeness(reconstruction, truth.points(), tolerances_m)
    error = np.where(estimated & truth.valid, np.abs(depth - truth.depth), np.nan).astype(
        np.float32
    )
    return {
        "view": list(truth.view),
        "points": int(len(reconstruction)),
        "truth_points": int(truth.valid.sum()),
        "tolerances": rows,
        "error_m": error,
    }


def evaluate_points(truth: ViewTruth, points_world: np.ndarray, tolerances_m=TOLERANCES_M) -> dict:
    """Scores of a point cloud (float [N, 3] world points, m): accuracy over the points that
    project onto valid pixels of the truth's view, in front of the camera."""
    points = np.asarray(points_world, np.float64).reshape(-1, 3)
    pixels, z = truth.camera.project(points, *truth.view)
    Y, X = truth.depth.shape
    x, y = (
        np.round(np.nan_to_num(pixels[:, 0], nan=-1)).astype(np.int64),
        np.round(np.nan_to_num(pixels[:, 1], nan=-1)).astype(np.int64),
    )
    inside = (z > 0) & (x >= 0) & (y >= 0) & (x < X) & (y < Y)
    inside[inside] = truth.valid[y[inside], x[inside]]
    rows = accuracy_completeness(points[inside], truth.points(), tolerances_m)
    return {
        "view": list(truth.view),
        "points": int(inside.sum()),
        "points_outside": int((~inside).sum()),
        "truth_points": int(truth.valid.sum()),
        "tolerances": rows,
    }


def _back_projected(depth: np.ndarray, keep: np.ndarray, camera: CameraGrid, view) -> np.ndarray:
    ys, xs = np.nonzero(keep)
    return camera.back_project(np.stack([xs, ys], axis=1).astype(np.float64), depth[ys, xs], *view)
