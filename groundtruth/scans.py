"""Laser / structured-light scans: reading and writing, outlier removal, normals, noise level.

A :class:`Scan` is a point set in its scanner's frame (metres), optionally with triangles and
a ``filled`` mark per triangle (hole fills, see :mod:`.meshing`).

The scan itself and the checks every reader shares are in :mod:`.scan_model`, Open3D's formats in
:mod:`.open3d_scans`, scanner exports in :mod:`.scan_formats`; their names are re-exported here.
"""

from __future__ import annotations

import os
from dataclasses import replace
from enum import StrEnum

import numpy as np

from lfsynth.groundtruth.open3d_scans import (
    Declared,
    declared_counts,
    read_open3d_scan,
    save_scan,
    to_open3d,
)
from lfsynth.groundtruth.scan_formats import load_scans
from lfsynth.groundtruth.scan_model import (
    BYTES_PER_FACE,
    BYTES_PER_POINT,
    CHECK_ROWS,
    CLOUD_SUFFIXES,
    MAX_COORDINATE,
    MESH_SUFFIXES,
    POSE_TOLERANCE,
    SCANNER_EXPORTS,
    Scan,
    ScanRole,
    ScanSuffix,
    check_coordinates,
    check_pose,
    check_scan_file,
    quaternion_rotation,
)

#: Names defined here and those re-exported from the modules that hold them.
__all__ = [
    "BYTES_PER_FACE",
    "BYTES_PER_POINT",
    "CHECK_ROWS",
    "CLOUD_SUFFIXES",
    "Declared",
    "MAX_COORDINATE",
    "MESH_SUFFIXES",
    "POSE_TOLERANCE",
    "SCANNER_EXPORTS",
    "Scan",
    "ScanRole",
    "ScanSuffix",
    "check_coordinates",
    "check_pose",
    "check_scan_file",
    "declared_counts",
    "load_scans",
    "quaternion_rotation",
    "read_open3d_scan",
    "save_scan",
    "to_open3d",
    "load_scan",
    "merged",
    "appearance",
    "thinned",
    "thinned_with_groups",
    "cleaned_with_normals",
    "occupied_voxels",
    "voxel_for",
    "sampled_spacing",
    "point_spacing",
    "remove_outliers",
    "outlier_free",
    "with_normals",
    "with_station_normals",
    "noise_sigma",
    "local_scatter",
    "extent",
    "QUICK_TREE",
    "OutlierMethod",
    "outlier_method",
]

#: scipy k-d tree options for a tree built over millions of points and queried once: built
#: on the sliding midpoint without compacting, it builds in a third of the time (1.6 s against
#: 4.2 s for 5.7 M points) and answers as fast.
QUICK_TREE = {"balanced_tree": False, "compact_nodes": False}


def load_scan(path: str | os.PathLike, role: str = "object") -> Scan:
    """Read a mesh (PLY, OBJ, STL) or a point cloud (PLY, PCD, XYZ) with Open3D, or a scanner
    export (PTS, PTX, E57: :mod:`.scan_formats`; several stations merged into one cloud, without
    their scanner positions: :func:`.scan_formats.load_scans` keeps them apart).

    A PLY with faces is a mesh, without faces a point cloud. What the file declares (header
    counts, its size, its text lines) is checked before Open3D reads it
    (:mod:`.scanheaders`, :mod:`.open3d_scans`), and what Open3D returns is checked against it.

    Raises:
        InputError: missing, of an unknown type, unreadable, truncated, malformed, declaring
            more than :data:`lfsynth.core.limits.MAX_SCAN_POINTS` points, empty, non-finite or
            beyond :data:`MAX_COORDINATE` (:func:`check_coordinates`).
    """
    path, suffix, role = check_scan_file(path, role)
    if suffix in SCANNER_EXPORTS:  # scanner exports: intensity, colours, stations
        stations = load_scans(path, role)
        return stations[0] if len(stations) == 1 else merged(stations)
    return read_open3d_scan(path, suffix, role)


def merged(scans: list[Scan]) -> Scan:
    """One point cloud of several (same frame): positions, and normals, colours, intensity and
    point sigmas where every part has them; the scanner positions are dropped."""

    def joined(name: str):
        parts = [getattr(s, name) for s in scans]
        return None if any(p is None for p in parts) else np.concatenate(parts)

    return Scan(
        joined("points"),
        joined("normals"),
        joined("colors"),
        path=scans[0].path,
        role=scans[0].role,
        intensity=joined("intensity"),
        sigma=joined("sigma"),
    )


def appearance(scan: Scan) -> np.ndarray | None:
    """float32 [N, 3] what the scan shows of its surface: its colours, else its intensity as
    grey, else None."""
    if scan.colors is not None:
        return scan.colors
    if scan.intensity is not None:
        return np.repeat(np.asarray(scan.intensity, np.float32)[:, None], 3, axis=1)
    return None


def thinned(scan: Scan, voxel_m: float | np.ndarray) -> Scan:
    """The point cloud averaged on a voxel grid: one point per occupied voxel, its position,
    colour, intensity and sigma the means of the points inside, its normal their normalised
    sum; the scanner position kept.

    Args:
        voxel_m: the voxel side (m), or float [N] one per point: points are then grouped in
            half-octave bands of voxel size, each band on its own grid (the band's smallest
            size), so resolution can follow e.g. each point's pixel footprint.
    """
    return thinned_with_groups(scan, voxel_m)[0]


def thinned_with_groups(scan: Scan, voxel_m: float | np.ndarray) -> tuple[Scan, np.ndarray]:
    """:func:`thinned` and int64 [N], the thinned point each of the scan's points went into."""
    if scan.is_mesh:
        raise ValueError("thinned() works on point clouds")
    n = len(scan.points)
    sizes = np.broadcast_to(np.asarray(voxel_m, np.float64), (n,))
    if n == 0 or not np.all(np.isfinite(sizes) & (sizes > 0)):
        raise ValueError("voxel sizes must be finite and positive")
    smallest = float(sizes.min())
    band = np.floor(2.0 * np.log2(sizes / smallest)).astype(np.int64)
    side = smallest * 2.0 ** (band / 2.0)
    cells = np.floor(scan.points / side[:, None]).astype(np.int64)
    keys = np.concatenate([band[:, None], cells], axis=1)
    keys -= keys.min(axis=0)
    ranges = keys.max(axis=0) + 1
    if (
        np.prod(ranges.astype(np.float64)) < 2.0**62
    ):  # one int64 per voxel: a 1-D sort, not a row sort
        code = keys[:, 0]
        for k in range(1, 4):
            code = code * ranges[k] + keys[:, k]
        _, inverse, counts = np.unique(code, return_inverse=True, return_counts=True)
    else:
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()

    def mean(values: np.ndarray | None):
        if values is None:
            return None
        values = np.asarray(values)
        flat = values.reshape(n, -1).astype(np.float64)
        sums = np.stack(
            [
                np.bincount(inverse, weights=flat[:, k], minlength=len(counts))
                for k in range(flat.shape[1])
            ],
            axis=1,
        )
        out = sums / counts[:, None]
        return out if values.ndim == 2 else out[:, 0]

    normals = mean(scan.normals)
    if normals is not None:
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)

    def as32(a):
        return None if a is None else a.astype(np.float32)

    out = replace(
        scan,
        points=mean(scan.points),
        normals=normals,
        colors=as32(mean(scan.colors)),
        intensity=as32(mean(scan.intensity)),
        sigma=as32(mean(scan.sigma)),
    )
    return out, inverse


def cleaned_with_normals(
    scan: Scan, method: str, toward: np.ndarray, most_points: int = 300_000
) -> tuple[Scan, int]:
    """The point cloud without outliers (:func:`remove_outliers` ``method``) and with normals
    oriented towards its scanner (:func:`with_station_normals`, ``toward`` where it records
    none); returns it and the number of points removed.

    A cloud of more than ``most_points`` is judged on its averages over voxels that leave about
    that many (:func:`voxel_for`): each point takes its voxel's normal and, with the
    ``statistical`` method, its voxel's fate, the statistic's mean and spread taken over the
    points (a voxel counts as often as it holds points: strays, one to a voxel, would
    otherwise weigh ten times more). Both are neighbourhood statistics, which a voxel's average
    carries at a fraction of the cost (the k-nearest searches dominate, at about 10 µs a
    point on 2 cores). Other methods judge every point.
    """
    if len(scan.points) <= most_points:
        clean, removed = remove_outliers(scan, method)
        return with_station_normals(clean, toward), removed
    voxel = voxel_for(
        scan.points, most_points, sampled_spacing(scan.points)
    )  # voxel_for counts: a sampled start serves
    coarse, group = thinned_with_groups(
        replace(scan, normals=None, colors=None, intensity=None, sigma=None), voxel
    )
    if method == OutlierMethod.STATISTICAL:
        keep = _statistical_inliers(coarse.points, np.bincount(group, minlength=len(coarse.points)))
        kept = np.flatnonzero(keep[group])
    else:
        kept = outlier_free(scan, method)
        keep = np.zeros(len(coarse.points), bool)
        keep[group[kept]] = True
    coarse_normals = np.zeros_like(coarse.points)
    coarse_normals[keep] = with_station_normals(coarse.select(keep), toward).normals
    return replace(scan.select(kept), normals=coarse_normals[group[kept]]), len(scan.points) - len(
        kept
    )


def _statistical_inliers(
    points: np.ndarray, weights: np.ndarray, neighbors: int = 20, std_ratio: float = 2.5
) -> np.ndarray:
    """bool [N]: the points (float64 [N, 3], m) whose mean distance to their ``neighbors``
    nearest is at most ``std_ratio`` standard deviations above the mean, both over the points
    weighted by ``weights`` (int [N]); the statistic of :func:`remove_outliers`."""
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(points, **QUICK_TREE).query(
        points, k=min(neighbors + 1, len(points)), workers=-1
    )
    mean = dist[:, 1:].mean(axis=1)
    centre = np.average(mean, weights=weights)
    spread = np.sqrt(np.average((mean - centre) ** 2, weights=weights))
    return mean <= centre + std_ratio * spread


def occupied_voxels(points: np.ndarray, voxel_m: float) -> int:
    """How many cubes of side ``voxel_m`` (m) on the grid through the origin hold at least one
    of the points (float64 [N, 3], m)."""
    cells = np.floor(points / voxel_m).astype(np.int64)
    cells -= cells.min(axis=0)
    ranges = cells.max(axis=0) + 1
    if np.prod(ranges.astype(np.float64)) >= 2.0**62:
        return len(np.unique(cells, axis=0))
    return len(np.unique((cells[:, 0] * ranges[1] + cells[:, 1]) * ranges[2] + cells[:, 2]))


def voxel_for(points: np.ndarray, most: int, smallest: float) -> float:
    """The voxel side (m), at least ``smallest``, at which the points (float64 [N, 3], m) occupy
    about ``most`` voxels (within 20%): a surface's count goes as 1 / side², so the side is
    corrected by the root of the measured ratio until it fits (three counts at most)."""
    voxel = smallest
    for _ in range(3):
        count = occupied_voxels(points, voxel)
        if count <= 1.2 * most:
            break
        voxel *= float(np.sqrt(count / most))
    return voxel


def sampled_spacing(points: np.ndarray, most: int = 200000) -> float:
    """The median point spacing (m) of a surface's points (float64 [N, 3]), measured on a random
    sample of at most ``most`` and scaled to all of them by the root of their ratio (a surface's
    spacing goes as one over the root of its point count)."""
    n = min(len(points), most)
    sample = (
        points[np.random.default_rng(0).choice(len(points), n, replace=False)]
        if n < len(points)
        else points
    )
    return point_spacing(sample) * float(np.sqrt(n / len(points)))


def point_spacing(points: np.ndarray, sample: int = 20000, seed: int = 0) -> float:
    """Median distance (m) from a point to its nearest neighbour (on a random sample)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    probe = points[rng.choice(len(points), min(sample, len(points)), replace=False)]
    dist, _ = cKDTree(points, **QUICK_TREE).query(probe, k=2)
    return float(np.median(dist[:, 1]))


class OutlierMethod(StrEnum):
    """How :func:`remove_outliers` finds stray points (``none``: it keeps them all)."""

    STATISTICAL = "statistical"
    RADIUS = "radius"
    DENSITY = "density"
    NONE = "none"


def outlier_method(method: str) -> OutlierMethod:
    """``method`` as an :class:`OutlierMethod` (ValueError when it is none)."""
    if method not in tuple(OutlierMethod):
        raise ValueError(f"unknown outlier method {method!r} (statistical, radius, density, none)")
    return OutlierMethod(method)


def remove_outliers(scan: Scan, method: str = "statistical", **options) -> tuple[Scan, int]:
    """Remove stray points from a point-cloud scan; returns (cleaned scan, points removed).

    Methods (:class:`OutlierMethod`) and their ``options`` (keywords of :func:`outlier_free`):
        ``statistical``: mean distance to the ``neighbors`` nearest points more than ``std_ratio``
            standard deviations above the mean over the cloud (Open3D).
        ``radius``: fewer than ``min_points`` other points within ``radius`` (default 4× the
            median point spacing) (Open3D).
        ``density``: local density variant: the point's mean distance to its ``neighbors``
            nearest points against the median of that value over its ``4 × neighbors`` nearest
            points — more than ``density_ratio`` times marks an outlier, so regions the scanner
            sampled sparsely (far, oblique) survive while strays near dense surface go.
    """
    if scan.is_mesh or method == OutlierMethod.NONE:
        return scan, 0
    keep = outlier_free(scan, method, **options)
    return scan.select(keep), len(scan.points) - len(keep)


def outlier_free(
    scan: Scan,
    method: str = "statistical",
    *,
    neighbors: int = 20,
    std_ratio: float = 2.5,
    radius: float | None = None,
    min_points: int = 6,
    density_ratio: float = 3.0,
) -> np.ndarray:
    """int64 [K]: the indices of the point cloud's points that :func:`remove_outliers` keeps."""
    method = outlier_method(method)
    if method == OutlierMethod.NONE:
        return np.arange(len(scan.points))
    cloud = to_open3d(scan)
    if method == OutlierMethod.STATISTICAL:
        _, keep = cloud.remove_statistical_outlier(nb_neighbors=neighbors, std_ratio=std_ratio)
    elif method == OutlierMethod.RADIUS:
        r = radius if radius is not None else 4.0 * point_spacing(scan.points)
        _, keep = cloud.remove_radius_outlier(nb_points=min_points, radius=r)
    else:
        from scipy.spatial import cKDTree

        dist, idx = cKDTree(scan.points).query(scan.points, k=4 * neighbors + 1, workers=-1)
        own = dist[:, 1 : neighbors + 1].mean(axis=1)
        region = np.median(own[idx[:, 1:]], axis=1)  # the typical spacing around the point
        keep = np.flatnonzero(own <= density_ratio * region)
    return np.asarray(keep, np.int64)


def with_normals(scan: Scan, neighbors: int = 30, toward: np.ndarray | None = None) -> Scan:
    """The scan with unit normals: kept when present, else estimated from ``neighbors`` nearest
    points (meshes: area-weighted vertex normals); oriented toward the point ``toward`` (the
    scanner or camera position, scan frame) when given, else consistently along the surface."""
    import open3d as o3d

    if scan.normals is not None and len(scan.normals) == len(scan.points):
        return scan
    if scan.is_mesh:
        a, b, c = (scan.points[scan.faces[:, i]] for i in range(3))
        fn = np.cross(b - a, c - a)
        normals = np.zeros_like(scan.points)
        for i in range(3):
            np.add.at(normals, scan.faces[:, i], fn)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
        return replace(scan, normals=normals)
    cloud = to_open3d(scan)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(neighbors))
    if toward is not None:
        cloud.orient_normals_towards_camera_location(np.asarray(toward, np.float64))
    else:
        cloud.orient_normals_consistent_tangent_plane(min(neighbors, 15))
    return replace(scan, normals=np.asarray(cloud.normals))


def with_station_normals(scan: Scan, fallback: np.ndarray, neighbors: int = 30) -> Scan:
    """The scan with normals oriented towards the scanner that saw it (``scan.origin``), or
    towards ``fallback`` (float64 [3], scan frame: the light-field camera) when its scanner is
    unknown. A surface a station saw from behind the camera's objects faces that station."""
    toward = scan.origin if scan.origin is not None else fallback
    return with_normals(scan, neighbors, toward=np.asarray(toward, np.float64))


def noise_sigma(
    points: np.ndarray, neighbors: int = 16, sample: int = 5000, seed: int = 0
) -> float:
    """Scan noise (m, 1-sigma along the normal): the median RMS distance of a point's
    ``neighbors`` nearest points from their least-squares plane, corrected for the fit's lost
    degrees of freedom (:func:`local_scatter`); smooth curvature at the neighbourhood scale adds
    a little."""
    _, variance, _ = local_scatter(points, neighbors, sample, seed)
    return float(np.sqrt(np.median(variance)))


def local_scatter(
    points: np.ndarray, neighbors: int = 16, sample: int = 20000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For a random sample of points (float64 [N, 3], m): indices int64 [M], the variance of
    each one's ``neighbors`` nearest points about their least-squares plane (m², corrected for
    the fit's degrees of freedom) and that plane's unit normal float64 [M, 3]."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    index = rng.choice(len(points), min(sample, len(points)), replace=False)
    _, idx = cKDTree(points, **QUICK_TREE).query(points[index], k=neighbors, workers=-1)
    nb = points[idx] - points[idx].mean(axis=1, keepdims=True)
    values, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
    return index, values[:, 0] / max(neighbors - 3, 1), vectors[:, :, 0]


def extent(points: np.ndarray) -> float:
    """The largest side (m) of the points' (float64 [N, 3]) bounding box, stray points (0.5 %
    at each end) aside."""
    lo, hi = np.percentile(points, [0.5, 99.5], axis=0)
    return float(np.max(hi - lo))
