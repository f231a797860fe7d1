"""Meshes and point clouds read and written through Open3D (PLY, OBJ, STL, PCD, XYZ), each file
first checked against its format (:mod:`.scanheaders`) and what Open3D returns against what the
file declares.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.core.quiet import native_chatter
from lfsynth.groundtruth import scanheaders
from lfsynth.groundtruth.scan_model import (
    BYTES_PER_FACE,
    BYTES_PER_POINT,
    Scan,
    check_coordinates,
    error_line,
)


def read_open3d_scan(path: str, suffix: str, role: str) -> Scan:
    """The mesh or point cloud of a checked scan file (:func:`.scan_model.check_scan_file`)
    as Open3D reads it, within the limits of what it declares; degenerate triangles dropped.

    Raises:
        InputError: unreadable, truncated, malformed, declaring more than
            :data:`lfsynth.core.limits.MAX_SCAN_POINTS` points, empty, non-finite or beyond
            :data:`.scan_model.MAX_COORDINATE` (:func:`.scan_model.check_coordinates`).
    """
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
            f"none of the {declared.faces} faces could be read as triangles (polygons that cannot "
            "be triangulated?)",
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
        raise InputError(path, f"Open3D cannot read the scan ({error_line(exc)})") from None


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
            f"triangle {i} refers to vertex {faces[i].tolist()} of {vertices} (indices 0 to "
            f"{vertices - 1} expected)",
        )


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
