"""A scan and what every reader checks it may hold: the :class:`Scan` (points in its scanner's
frame, metres), the file types and roles a scan can have, one check of coordinates and one of
station poses for every format, and the memory a point or triangle costs while read.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError


class ScanSuffix(StrEnum):
    """The file types a scan is read from, by suffix (lower case, with the dot)."""

    PLY = ".ply"
    OBJ = ".obj"
    STL = ".stl"
    PCD = ".pcd"
    XYZ = ".xyz"
    XYZN = ".xyzn"
    XYZRGB = ".xyzrgb"
    PTS = ".pts"
    PTX = ".ptx"
    E57 = ".e57"


MESH_SUFFIXES = (ScanSuffix.PLY, ScanSuffix.OBJ, ScanSuffix.STL)
CLOUD_SUFFIXES = (
    ScanSuffix.PLY,
    ScanSuffix.PCD,
    ScanSuffix.XYZ,
    ScanSuffix.XYZN,
    ScanSuffix.XYZRGB,
    ScanSuffix.PTS,
    ScanSuffix.PTX,
    ScanSuffix.E57,
)
#: Terrestrial scanner exports (:mod:`.scan_formats`): intensity, colours, stations.
SCANNER_EXPORTS = (ScanSuffix.PTS, ScanSuffix.PTX, ScanSuffix.E57)


class ScanRole(StrEnum):
    """What a scan shows: an opaque ``object`` or a ``transparent`` (glass) surface scanned
    separately."""

    OBJECT = "object"
    TRANSPARENT = "transparent"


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
            (:mod:`.scan_noise`).
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    faces: np.ndarray | None = None
    filled: np.ndarray | None = None
    path: str = ""
    role: str = ScanRole.OBJECT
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


def check_scan_file(path: str | os.PathLike, role: str) -> tuple[str, ScanSuffix, ScanRole]:
    """``(path, suffix, role)`` of a scan file that exists, of a known type, in a known role.

    Raises:
        InputError: a missing file, an unknown suffix or role.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise InputError(path, "scan file not found")
    if suffix not in MESH_SUFFIXES + CLOUD_SUFFIXES:
        raise InputError(
            path,
            f"unknown scan type {suffix!r}: meshes {'/'.join(MESH_SUFFIXES)}, point clouds "
            f"{'/'.join(CLOUD_SUFFIXES)}",
        )
    if role not in tuple(ScanRole):
        raise InputError(path, f"scan role must be 'object' or 'transparent', got {role!r}")
    return path, ScanSuffix(suffix), ScanRole(role)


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
            f"{what} has a non-finite rotation (a station pose must be a rotation and a "
            "translation)",
        )
    s = np.linalg.svd(R, compute_uv=False)
    if np.max(np.abs(s - 1.0)) > POSE_TOLERANCE:
        kind = (
            f"scales by {s.mean():.6g}"
            if s[0] - s[2] <= POSE_TOLERANCE
            else f"scales or shears (singular values {s[0]:.6g} {s[1]:.6g} {s[2]:.6g}, "
            "a rotation has 1 1 1)"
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
            f"{what} has a translation that is not finite or beyond +-{MAX_COORDINATE:g} "
            f"({' '.join(f'{v:g}' for v in t)})",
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
            f"{what}: rotation (w x y z) {' '.join(f'{v:g}' for v in q)} is not a unit quaternion "
            f"(norm {norm:g})",
        )
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


#: numpy copies (positions, normals, colours); a triangle likewise (indices, area test).
BYTES_PER_POINT = 160
BYTES_PER_FACE = 200


def station_scan(path: str, index: int, points, intensity, colors, origin, name: str) -> Scan:
    """The :class:`Scan` of station ``index`` of a multi-station file once it holds points,
    all within bounds."""
    if len(points) == 0:
        raise InputError(path, f"station {index} ({name}) holds no points")
    check_coordinates(path, points, f"station {index} ({name})")
    return Scan(points, None, colors, path=path, intensity=intensity, origin=origin, station=name)


def error_line(exc: BaseException) -> str:
    """The first line of a library's exception (at most 120 characters), else its type."""
    text = str(exc).strip()
    return text.splitlines()[0][:120] if text else type(exc).__name__
