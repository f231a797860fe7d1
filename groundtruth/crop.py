"""Crop registered scans to what the light field's views can see, before meshing.

A room-scale scan holds far more than a light field's frustum; meshing all of it spends the
Poisson octree on walls no view sees and coarsens the surfaces that matter.
"""

from __future__ import annotations

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.groundtruth.scans import Scan


def in_views(
    points_scan: np.ndarray, camera: CameraGrid, world_from_scan: np.ndarray, margin: float = 0.15
) -> np.ndarray:
    """bool [N]: the scan-frame points (float64 [N, 3], m) in front of the corner or centre
    views and inside their images enlarged by ``margin`` × the image size on every side (a
    margin for the pose refinements that follow and for surfaces just outside the frame).

    Each view's projection ``K · camera_from_world · world_from_scan`` is applied in float32
    (tens of millions of points; the margin dwarfs its rounding)."""
    V, H = camera.grid
    Y, X = camera.resolution
    points = np.asarray(points_scan, np.float32)
    keep = np.zeros(len(points), bool)
    for v, h in {(0, 0), (0, H - 1), (V - 1, 0), (V - 1, H - 1), camera.center_view}:
        pixel_from_scan = (
            camera.K(v, h) @ (camera.camera_from_world(v, h) @ world_from_scan)[:3]
        ).astype(np.float32)
        uvw = points @ pixel_from_scan[:, :3].T
        uvw += pixel_from_scan[:, 3]
        w = uvw[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            x, y = uvw[:, 0] / w, uvw[:, 1] / w
            keep |= (
                (w > 0)
                & (x >= -margin * X)
                & (x <= (1 + margin) * X)
                & (y >= -margin * Y)
                & (y <= (1 + margin) * Y)
            )
    return keep


def cropped(
    scan: Scan, camera: CameraGrid, world_from_scan: np.ndarray, margin: float = 0.15
) -> Scan:
    """The point-cloud scan without the points no view can see (:func:`in_views`); mesh scans
    are returned unchanged (the ray caster only meets what the views see)."""
    if scan.is_mesh:
        return scan
    return scan.select(np.flatnonzero(in_views(scan.points, camera, world_from_scan, margin)))
