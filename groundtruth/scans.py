"""Laser / structured-light scans: reading and writing, outlier removal, normals, noise level.

A :class:`Scan` is a point set in its scanner's frame (metres), optionally with triangles and
a ``filled`` mark per triangle (hole fills, see :mod:`.meshing`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.core.quiet import native_chatter
from lfsynth.groundtruth import scanheaders

MESH_SUFFIXES = (".ply", ".obj", ".stl")
CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts", ".ptx", ".e57")


#: scipy k-d tree options for a tree built over millions of points and queried once: built
#: on the sliding midpoint without compacting, it builds in a third of the time (1.6 s against
#: 4.2 s for 5.7 M points) and answers as fast.
QUICK_TREE = {"balanced_tree": False, "compact_nodes": False}


@dataclass(frozen=True, eq=False)
class Scan:
    """One scan in its scanner frame.

    Attributes:
        points: float64 [N, 3] positions (m).
        normals: float64 [N, 3] unit normals or None.
        colors: float32 [N, 3] linear-ish RGB in [0, 1] or None.
        faces: int64 [F, 3] triangles (a mesh scan) or None (a point cloud).
        filled: bool [F] triangles not backed by scan data (hole fills), or None.
        path: the file it came from.
        role: ``object`` (opaque) or ``transparent`` (a glass surface scanned separately).
        intensity: float32 [N] return intensity in [0, 1] or None.
        origin: float64 [3] the position of the scanner that saw these points (scan frame, m),
            or None (unknown: normals are then oriented towards the light-field camera).
        station: the station's name in a multi-station file ("" otherwise).
        sigma: float32 [N] (per point; per vertex of a mesh made from points) 1-sigma of the
            surface along its normal (m), or None: the scan's single noise figure applies
            (:mod:`.noise`).
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    faces: np.ndarray | None = None
    filled: np.ndarray | None = None
    path: str = ""
    role: str = "object"
    intensity: np.ndarray | None = None
    origin: np.ndarray | None = None
    station: str = ""
    sigma: np.ndarray | None = None

    @property
    def is_mesh(self) -> bool:
        return self.faces is not None

    @property
    def name(self) -> str:
        base = os.path.splitext(os.path.basename(self.path))[0] or "scan"
        return f"{base} ({self.station})" if self.station else base

    def transformed(self, b_from_a: np.ndarray) -> Scan:
        """The scan with points and normals mapped by the 4×4 rigid transform ``b_from_a``."""
        R, t = b_from_a[:3, :3], b_from_a[:3, 3]
        normals = None if self.normals is None else self.normals @ R.T
        origin = None if self.origin is None else R @ self.origin + t
        return replace(self, points=self.points @ R.T + t, normals=normals, origin=origin)

    def select(self, keep: np.ndarray) -> Scan:
        """The point cloud restricted to the points ``keep`` (bool [N] or indices)."""
        if self.is_mesh:
            raise ValueError("select() works on point clouds; meshes keep their vertices")
        return replace(
            self,
            points=self.points[keep],
            normals=None if self.normals is None else self.normals[keep],
            colors=None if self.colors is None else self.colors[keep],
            intensity=None if self.intensity is None else self.intensity[keep],
            sigma=None if self.sigma is None else self.sigma[keep],
        )


def load_scan(path: str | os.PathLike, role: str = "object") -> Scan:
    """Read a mesh (PLY, OBJ, STL) or a point cloud (PLY, PCD, XYZ) with Open3D, or a scanner
    export (PTS, PTX, E57: :mod:`.scan_formats`; several stations merged into one cloud, without
    their scanner positions: :func:`.scan_formats.load_scans` keeps them apart).

    A PLY with faces is a mesh, without faces a point cloud. What the file declares (header
    counts, its size, its text lines) is checked before Open3D reads it
    (:mod:`.scanheaders`), and what Open3D returns is checked against it.

    Raises:
        InputError: missing, of an unknown type, unreadable, truncated, malformed, declaring
            more than :data:`lfsynth.core.limits.MAX_SCAN_POINTS` points, empty, non-finite or
            beyond :data:`MAX_COORDINATE` (:func:`check_coordinates`).
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise InputError(path, "scan file not found")
    if suffix not in MESH_SUFFIXES + CLOUD_SUFFIXES:
        raise InputError(
            path,
            f"unknown scan type {suffix!r}: meshes {'/'.join(MESH_SUFFIXES)}, point clouds {'/'.join(CLOUD_SUFFIXES)}",
        )
    if role not in ("object", "transparent"):
        raise InputError(path, f"scan role must be 'object' or 'transparent', got {role!r}")
    if suffix in (".pts", ".ptx", ".e57"):  # scanner exports: intensity, colours, stations
        from lfsynth.groundtruth.scan_formats import load_scans

        stations = load_scans(path, role)
        return stations[0] if len(stations) == 1 else merged(stations)
    declared = declared_counts(path, suffix)
    limits.check_memory(
        path,
        BYTES_PER_POINT * declared.most_points + BYTES_PER_FACE * (declared.faces or 0),
        "reading the scan",
    )
    points, normals, colors, faces = _read_open3d(path, suffix, declared)
    if declared.attributes is not None:
        normals = normals if "normals" in declared.attributes else None
        colors = colors if "colors" in declared.attributes else None
    if len(points) == 0:
        raise InputError(path, "no points could be read (empty or not a scan file)")
    if declared.points is not None and len(points) != declared.points:
        raise InputError(path, f"{len(points)} points could be read ({declared.points} declared)")
    check_coordinates(path, points)
    for what, values in (("normals", normals), ("colours", colors)):
        if values is not None and not np.all(np.isfinite(values)):
            raise InputError(path, f"scan holds non-finite {what}")
    if faces is not None:
        _check_faces(path, faces, len(points))
        # drop degenerate triangles (zero area), which scanners leave behind
        a, b, c = (points[faces[:, i]] for i in range(3))
        area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        faces = faces[area > 0]
        if len(faces) == 0:
            raise InputError(path, "all triangles are degenerate")
    return Scan(
        points,
        normals,
        colors,
        faces,
        None if faces is None else np.zeros(len(faces), bool),
        path,
        role,
    )


# ----- what a scan may hold: one check of coordinates and one of station poses for every format --
#: Largest magnitude of a scan coordinate (in the file's units, and so in metres once read: no
#: unit of ``--units`` is longer than a metre): :data:`lfsynth.core.limits.MAX_SCAN_COORDINATE`, so
#: that distances, normals, covariances, k-d trees and projections cannot overflow.
MAX_COORDINATE = limits.MAX_SCAN_COORDINATE
#: Tolerance of a station pose: the singular values of its rotation must lie within this of 1
#: (no scale, no shear), and so must a quaternion's norm (PTX writes 6 decimals: errors of 1e-6).
POSE_TOLERANCE = 1e-4
#: Rows checked at a time by :func:`check_coordinates` (so no copy of a whole scan is made).
CHECK_ROWS = 1 << 20


def check_coordinates(path: str, points: np.ndarray, what: str = "scan") -> None:
    """InputError unless every coordinate of ``points`` (float [N, 3], file units or m) is
    finite and at most :data:`MAX_COORDINATE` in magnitude; ``what`` names the scan or station.

    Every reader (Open3D's formats, E57, PTX, PTS) calls this on the coordinates it read before
    any arithmetic on them, so NaN, inf and values that would overflow later never pass.
    """
    for start in range(0, len(points), CHECK_ROWS):
        part = np.abs(points[start : start + CHECK_ROWS])
        if part.size == 0 or part.max() <= MAX_COORDINATE:  # NaN fails the comparison
            continue
        i = int(np.argmax(~np.all(part <= MAX_COORDINATE, axis=1)))
        row = points[start + i]
        kind = (
            "non-finite coordinates"
            if not np.all(np.isfinite(row))
            else f"coordinates beyond +-{MAX_COORDINATE:g}"
        )
        raise InputError(
            path, f"{what} holds {kind} (point {start + i}: {' '.join(f'{v:g}' for v in row)})"
        )


def check_pose(path: str, rotation: np.ndarray, translation: np.ndarray, what: str) -> None:
    """InputError unless a station pose is rigid: ``rotation`` float [3, 3] finite, its singular
    values within :data:`POSE_TOLERANCE` of 1 (no scale, no shear) and its determinant +1 (no
    mirror); ``translation`` float [3] (file units) within :func:`check_coordinates`' bound.
    ``what`` names the pose (and where it is written) for the message."""
    R = np.asarray(rotation, np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(
            path,
            f"{what} has a non-finite rotation (a station pose must be a rotation and a translation)",
        )
    s = np.linalg.svd(R, compute_uv=False)
    if np.max(np.abs(s - 1.0)) > POSE_TOLERANCE:
        kind = (
            f"scales by {s.mean():.6g}"
            if s[0] - s[2] <= POSE_TOLERANCE
            else f"scales or shears (singular values {s[0]:.6g} {s[1]:.6g} {s[2]:.6g}, a rotation has 1 1 1)"
        )
        raise InputError(path, f"{what} is not a rigid transform: its rotation {kind}")
    if np.linalg.det(R) < 0:
        raise InputError(
            path, f"{what} is not a rigid transform: its rotation mirrors (determinant -1)"
        )
    t = np.asarray(translation, np.float64).reshape(-1)
    if t.shape != (3,) or not np.all(np.abs(t) <= MAX_COORDINATE):  # NaN fails the comparison
        raise InputError(
            path,
            f"{what} has a translation that is not finite or beyond +-{MAX_COORDINATE:g} ({' '.join(f'{v:g}' for v in t)})",
        )


def quaternion_rotation(path: str, quaternion, what: str) -> np.ndarray:
    """float64 [3, 3]: the rotation of the unit quaternion ``(w, x, y, z)`` (Hamilton's, as E57
    writes it: ``p' = q p q*``), normalised.

    Raises:
        InputError: a non-finite quaternion, or one whose norm is not 1 within
            :data:`POSE_TOLERANCE` (a zero quaternion would put every point on the station).
    """
    q = np.asarray(quaternion, np.float64).reshape(-1)
    norm = math.hypot(*q) if q.size == 4 and np.all(np.isfinite(q)) else math.nan
    if not abs(norm - 1.0) <= POSE_TOLERANCE:
        raise InputError(
            path,
            f"{what}: rotation (w x y z) {' '.join(f'{v:g}' for v in q)} is not a unit quaternion (norm {norm:g})",
        )
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


#: Memory estimates for :func:`lfsynth.core.limits.check_memory` (bytes): a point in Open3D and its
#: numpy copies (positions, normals, colours); a triangle likewise (indices, area test).
BYTES_PER_POINT = 160
BYTES_PER_FACE = 200


@dataclass(frozen=True)
class Declared:
    """What a scan file declares: ``points`` it must give (None: not known before reading, as
    for OBJ and STL, whose readers merge vertices), ``faces`` (triangles or polygons; 0 for a
    point cloud, None: not known), ``mesh`` (read it as a mesh), ``attributes``, which of
    ``normals`` and ``colors`` to keep of what Open3D returns (None: all), and
    ``most_points``, a bound of the points read (for the memory needed)."""

    points: int | None
    faces: int | None
    mesh: bool
    attributes: frozenset | None = None
    most_points: int = 0


def declared_counts(path: str, suffix: str) -> Declared:
    """Check the file against its format (:mod:`.scanheaders`) and say what it declares.

    Raises:
        InputError: see the ``check_*`` functions of :mod:`.scanheaders`.
    """
    if suffix == ".ply":
        header = scanheaders.check_ply(path)
        return Declared(
            header.vertices,
            header.faces,
            header.faces > 0,
            scanheaders.vertex_attributes(header),
            header.vertices,
        )
    if suffix == ".stl":
        triangles = scanheaders.check_stl(path)
        return Declared(None, triangles, True, most_points=3 * triangles)
    if suffix == ".obj":
        vertices = scanheaders.check_obj(path)
        return Declared(None, None, vertices > 0, most_points=vertices)
    points = (
        scanheaders.check_pcd(path).points
        if suffix == ".pcd"
        else scanheaders.check_text_cloud(path, suffix)
    )
    return Declared(points, 0, False, most_points=points)


def _read_open3d(path: str, suffix: str, declared: Declared):
    """(points float64 [N, 3] m, normals float64 [N, 3] or None, colours float32 [N, 3] or
    None, faces int64 [F, 3] or None) as Open3D reads them, its own messages silenced."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    if declared.mesh:
        with native_chatter(), _open3d_errors(path):
            mesh = o3d.io.read_triangle_mesh(
                path, enable_post_processing=False, print_progress=False
            )
        if len(mesh.triangles):
            if suffix == ".stl" and len(mesh.triangles) != declared.faces:
                raise InputError(
                    path,
                    f"{len(mesh.triangles)} triangles could be read ({declared.faces} declared)",
                )
            points = np.asarray(mesh.vertices, np.float64)
            normals = np.asarray(mesh.vertex_normals) if mesh.has_vertex_normals() else None
            colors = _float32(mesh.vertex_colors) if mesh.has_vertex_colors() else None
            return points, normals, colors, np.asarray(mesh.triangles, np.int64)
    if suffix == ".stl" or suffix == ".obj":
        raise InputError(path, "no triangles could be read")
    if declared.mesh:
        raise InputError(
            path,
            f"none of the {declared.faces} faces could be read as triangles (polygons that cannot be triangulated?)",
        )
    with native_chatter(), _open3d_errors(path):
        cloud = o3d.io.read_point_cloud(
            path, format="xyz" if suffix == ".pts" else "auto", print_progress=False
        )
    points = np.asarray(cloud.points, np.float64)
    normals = np.asarray(cloud.normals) if cloud.has_normals() else None
    colors = _float32(cloud.colors) if cloud.has_colors() else None
    return points, normals, colors, None


@contextmanager
def _open3d_errors(path: str) -> Iterator[None]:
    """Open3D's own errors (it raises RuntimeError for some) as one InputError line."""
    try:
        yield
    except (RuntimeError, MemoryError) as exc:
        first = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        raise InputError(path, f"Open3D cannot read the scan ({first})") from None


def _float32(values) -> np.ndarray:
    """float32 copy of an Open3D vector (values beyond float32 become inf, without a warning)."""
    with np.errstate(over="ignore"):
        return np.asarray(values, np.float64).astype(np.float32)


def _check_faces(path: str, faces: np.ndarray, vertices: int) -> None:
    """InputError unless every index of ``faces`` (int64 [F, 3]) is a vertex in [0, vertices)."""
    bad = np.flatnonzero(np.any((faces < 0) | (faces >= vertices), axis=1))
    if len(bad):
        i = bad[0]
        raise InputError(
            path,
            f"triangle {i} refers to vertex {faces[i].tolist()} of {vertices} (indices 0 to {vertices - 1} expected)",
        )


def _ply_has_faces(path: str) -> bool:
    """True when the PLY header declares a non-empty face element.

    Raises:
        InputError: a malformed header (see :func:`.scanheaders.read_ply_header`).
    """
    return scanheaders.read_ply_header(path).faces > 0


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


def save_scan(scan: Scan, path: str | os.PathLike) -> str:
    """Write a scan as PLY/OBJ/STL (mesh) or PLY/PCD/XYZ (point cloud); returns the path."""
    import open3d as o3d

    path = os.fspath(path)
    if scan.is_mesh:
        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(scan.points),
            o3d.utility.Vector3iVector(scan.faces.astype(np.int32)),
        )
        if scan.colors is not None:
            mesh.vertex_colors = o3d.utility.Vector3dVector(scan.colors.astype(np.float64))
        if path.lower().endswith(".stl"):
            mesh.compute_triangle_normals()
        with (
            native_chatter()
        ):  # RPly prints a line per failed write (a full disk: tens of thousands)
            ok = o3d.io.write_triangle_mesh(path, mesh, write_ascii=False, print_progress=False)
    else:
        cloud = to_open3d(scan)
        with native_chatter():
            ok = o3d.io.write_point_cloud(path, cloud, print_progress=False)
    if not ok:
        raise InputError(path, "could not write the scan")
    return path


def to_open3d(scan: Scan):
    """An Open3D point cloud of the scan's points (with normals and colours when present)."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scan.points))
    if scan.normals is not None:
        cloud.normals = o3d.utility.Vector3dVector(scan.normals)
    if scan.colors is not None:
        cloud.colors = o3d.utility.Vector3dVector(scan.colors.astype(np.float64))
    return cloud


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
    as32 = lambda a: None if a is None else a.astype(np.float32)  # noqa: E731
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
    if method == "statistical":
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


def remove_outliers(
    scan: Scan,
    method: str = "statistical",
    *,
    neighbors: int = 20,
    std_ratio: float = 2.5,
    radius: float | None = None,
    min_points: int = 6,
    density_ratio: float = 3.0,
) -> tuple[Scan, int]:
    """Remove stray points from a point-cloud scan; returns (cleaned scan, points removed).

    Methods:
        ``statistical``: mean distance to the ``neighbors`` nearest points more than ``std_ratio``
            standard deviations above the mean over the cloud (Open3D).
        ``radius``: fewer than ``min_points`` other points within ``radius`` (default 4× the
            median point spacing) (Open3D).
        ``density``: local density variant: the point's mean distance to its ``neighbors``
            nearest points against the median of that value over its ``4 × neighbors`` nearest
            points — more than ``density_ratio`` times marks an outlier, so regions the scanner
            sampled sparsely (far, oblique) survive while strays near dense surface go.
    """
    if scan.is_mesh or method == "none":
        return scan, 0
    keep = outlier_free(
        scan,
        method,
        neighbors=neighbors,
        std_ratio=std_ratio,
        radius=radius,
        min_points=min_points,
        density_ratio=density_ratio,
    )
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
    if method == "none":
        return np.arange(len(scan.points))
    cloud = to_open3d(scan)
    if method == "statistical":
        _, keep = cloud.remove_statistical_outlier(nb_neighbors=neighbors, std_ratio=std_ratio)
    elif method == "radius":
        r = radius if radius is not None else 4.0 * point_spacing(scan.points)
        _, keep = cloud.remove_radius_outlier(nb_points=min_points, radius=r)
    elif method == "density":
        from scipy.spatial import cKDTree

        dist, idx = cKDTree(scan.points).query(scan.points, k=4 * neighbors + 1, workers=-1)
        own = dist[:, 1 : neighbors + 1].mean(axis=1)
        region = np.median(own[idx[:, 1:]], axis=1)  # the typical spacing around the point
        keep = np.flatnonzero(own <= density_ratio * region)
    else:
        raise ValueError(f"unknown outlier method {method!r} (statistical, radius, density, none)")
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
