"""Scan-to-scan alignment: point-to-plane ICP, coarse to fine, with a robust (Tukey) kernel."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfsynth.groundtruth.scans import Scan, point_spacing, to_open3d, with_normals


@dataclass(frozen=True)
class Alignment:
    """Result of :func:`align_scan`.

    Attributes:
        target_from_source: float64 [4, 4] rigid transform.
        fitness: fraction of source points with a target point within the finest threshold.
        rmse_m: RMS point-to-point distance of those correspondences (m).
        levels: per level ``(voxel_m, fitness, rmse_m)``.
    """

    target_from_source: np.ndarray
    fitness: float
    rmse_m: float
    levels: list


def align_scan(
    source: Scan,
    target: Scan,
    init: np.ndarray | None = None,
    voxel_m: float | None = None,
    levels: int = 3,
    iterations: int = 60,
) -> Alignment:
    """Align ``source`` onto ``target`` by point-to-plane ICP on a voxel pyramid.

    Args:
        init: float64 [4, 4] initial ``target_from_source`` (default identity: scans of one
            session share the scanner frame up to a small error).
        voxel_m: finest voxel size (default 2× the target's median point spacing); level ``k``
            uses ``voxel_m * 2**k`` and a correspondence threshold of 3 voxels.
        levels: pyramid levels, coarse to fine.

    The robust kernel is Tukey's biweight with its scale at the level's voxel size, so points
    where the scans do not overlap do not pull the alignment.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    voxel = voxel_m if voxel_m is not None else 2.0 * point_spacing(target.points)
    src = to_open3d(with_normals(source))
    dst = to_open3d(with_normals(target))
    transform = np.eye(4) if init is None else np.asarray(init, np.float64)
    history = []
    result = None
    for level in reversed(range(levels)):
        size = voxel * 2**level
        s = src.voxel_down_sample(size)
        d = dst.voxel_down_sample(size)
        estimation = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=size))
        result = reg.registration_icp(
            s,
            d,
            3.0 * size,
            transform,
            estimation,
            reg.ICPConvergenceCriteria(max_iteration=iterations),
        )
        transform = np.asarray(result.transformation)
        history.append((size, float(result.fitness), float(result.inlier_rmse)))
    # report on the full-resolution clouds at the finest threshold
    final = reg.evaluate_registration(src, dst, 3.0 * voxel, transform)
    return Alignment(transform, float(final.fitness), float(final.inlier_rmse), history)
