"""PTX scans (Leica, text): stations with their registered poses and matrices, read and
written; see :mod:`.scan_formats`.
"""

from __future__ import annotations

import itertools
import math
import os

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.groundtruth import scan_bytes
from lfsynth.groundtruth.scan_model import (
    BYTES_PER_POINT,
    Scan,
    check_coordinates,
    check_pose,
    error_line,
    station_scan,
)

#: The shortest point line a PTX can hold (``0 0 0 0`` and a newline): bounds the point count.
PTX_MIN_LINE_BYTES = 8


def read_ptx(path: str) -> list[Scan]:
    """Every station of a PTX file in the file frame (each station's matrix applied), with the
    scanner's position in that frame (the matrix's translation) as origin, intensity and
    colours; missing returns dropped.

    Raises:
        InputError: a malformed header (naming the line), a matrix or registered position and
            axes that are not rigid (:func:`.scans.check_pose`) or not related by one transform
            for the whole file (:func:`_check_ptx_frames`), a station declaring more points
            than the file can hold or than :data:`lfsynth.core.limits.MAX_SCAN_POINTS`,
            a point line of another column count, non-finite or huge coordinates, no points.
    """
    scans, frames = [], []
    line_no = total = 0
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        while True:
            header = list(itertools.islice(fh, 10))
            if not header or all(not line.strip() for line in header):
                break
            k, start = len(scans), line_no
            cols, rows = (
                _header_int(path, header[j] if j < len(header) else b"", start + j + 1)
                for j in (0, 1)
            )
            if len(header) < 10:
                raise InputError(
                    path,
                    f"line {line_no + len(header) + 1}: the file ends inside a station header (10 "
                    "lines expected)",
                )
            n = cols * rows
            total += n
            scan_bytes.check_fits(
                path,
                n,
                8 * PTX_MIN_LINE_BYTES,
                size,
                f"line {start + 1}: station {k} ({cols} x {rows})",
                "file",
            )
            if total > limits.MAX_SCAN_POINTS:
                raise InputError(
                    path,
                    f"line {start + 1}: station {k} declares {cols} x {rows} points, {total} in "
                    f"all, more than the limit of {limits.MAX_SCAN_POINTS}",
                )
            matrix, registered = _ptx_poses(path, header, start, k)
            frames.append((matrix, registered, start))
            _check_ptx_frames(path, frames)
            limits.check_memory(path, BYTES_PER_POINT * total, "reading the scan")
            line_no += 10
            values = _point_lines(path, fh, n, line_no)
            line_no += n
            scans.append(_ptx_station(path, k, values, matrix))
    if not scans:
        raise InputError(path, "no stations in the PTX file")
    return scans


def _ptx_station(path: str, index: int, values: np.ndarray, matrix: np.ndarray) -> Scan:
    """Station ``index`` from its point lines (float64 [n, 4 or 7]: x y z intensity [r g b] in
    the scanner frame) and its matrix (float64 [4, 4], file frame from scanner frame)."""
    values = values[np.any(values[:, :3] != 0, axis=1)]  # 0 0 0: no return
    local = values[:, :3]
    check_coordinates(path, local, f"station {index}")
    points = local @ matrix[:3, :3].T + matrix[:3, 3]
    intensity = np.clip(values[:, 3], 0, 1).astype(np.float32)
    colors = (
        np.clip(values[:, 4:7] / 255.0, 0, 1).astype(np.float32) if values.shape[1] >= 7 else None
    )
    return station_scan(
        path, index, points, intensity, colors, matrix[:3, 3].copy(), f"station {index}"
    )


def _ptx_poses(
    path: str, header: list[bytes], start: int, index: int
) -> tuple[np.ndarray, np.ndarray]:
    """(matrix, registered), float64 [4, 4] each, of a station header (its lines ``start + 1``
    on): the 4×4 matrix of lines 7–10 (written transposed: the last line is the translation),
    which maps the station's points to the file frame, and the pose of lines 3–6, the scanner's
    registered position and its X, Y, Z axes (as columns). Both must be rigid."""
    position = _header_numbers(path, header[2], start + 3, 3)
    axes = np.array([_header_numbers(path, header[3 + j], start + 4 + j, 3) for j in range(3)]).T
    matrix = np.array([_header_numbers(path, header[6 + j], start + 7 + j, 4) for j in range(4)]).T
    if not np.allclose(matrix[3], [0, 0, 0, 1], atol=1e-6):
        raise InputError(
            path,
            f"line {start + 7}: station {index}'s matrix is not a rigid transform (the 4th number "
            f"of lines {start + 7}-{start + 10} must be 0 0 0 1)",
        )
    check_pose(path, matrix[:3, :3], matrix[:3, 3], f"line {start + 7}: station {index}'s matrix")
    check_pose(
        path,
        axes,
        position,
        f"lines {start + 3}-{start + 6}: station {index}'s registered pose (position and axes)",
    )
    registered = np.eye(4)
    registered[:3, :3], registered[:3, 3] = axes, position
    return matrix, registered


#: How far (rotation entries; translation relative to the largest coordinate involved, plus one
#: unit) two stations' user coordinate systems (:func:`_check_ptx_frames`) may differ.
PTX_FRAME_TOLERANCE = 1e-3


def _check_ptx_frames(path: str, frames: list[tuple[np.ndarray, np.ndarray, int]]) -> None:
    """The last station's header against the first's: in a PTX, lines 3–6 are the scanner's
    pose after registration, while the matrix also carries the user coordinate system (UCS)
    of the export, which may differ from the registration's frame (Leica: "if you have a
    non-identity UCS when the PTX was exported, the numbers will look different"). So
    ``matrix = UCS @ registered`` with one rigid UCS for the whole file; each station's UCS
    (``frames``: (matrix, registered, first line) per station so far) must be the first's."""

    def ucs(matrix, registered):
        inverse = np.eye(4)
        inverse[:3, :3] = registered[:3, :3].T
        inverse[:3, 3] = -registered[:3, :3].T @ registered[:3, 3]
        return matrix @ inverse

    (m0, r0, _), (m, r, start) = frames[0], frames[-1]
    first, this = ucs(m0, r0), ucs(m, r)
    scale = 1.0 + max(
        np.abs(m0[:3, 3]).max(),
        np.abs(r0[:3, 3]).max(),
        np.abs(m[:3, 3]).max(),
        np.abs(r[:3, 3]).max(),
    )
    if (
        np.abs(this[:3, :3] - first[:3, :3]).max() > PTX_FRAME_TOLERANCE
        or np.abs(this[:3, 3] - first[:3, 3]).max() > PTX_FRAME_TOLERANCE * scale
    ):
        raise InputError(
            path,
            f"lines {start + 3}-{start + 10}: station {len(frames) - 1}'s registered pose "
            "(position and axes) and its matrix do not differ by "
            "the transform (user coordinate system) they differ by in station 0 (an inconsistent "
            "header)",
        )


def _header_int(path: str, line: bytes, line_no: int) -> int:
    try:
        value = int(line.split()[0]) if len(line.split()) == 1 else -1
    except ValueError:
        value = -1
    if value < 1:
        raise InputError(
            path,
            f"line {line_no}: expected a positive whole number (a PTX station's column or row "
            f"count), got {line[:40]!r}",
        )
    return value


def _header_numbers(path: str, line: bytes, line_no: int, count: int) -> list[float]:
    try:
        values = [float(v) for v in line.split()]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise InputError(
            path,
            f"line {line_no}: expected {count} finite numbers (a PTX station header), got "
            f"{line[:60]!r}",
        )
    return values


def _point_lines(path: str, fh, n: int, first_line: int) -> np.ndarray:
    """float64 [n, C] of the next ``n`` lines (C = 4 or 7, the same on every line)."""
    lines = list(itertools.islice(fh, n))
    if len(lines) < n:
        raise InputError(
            path,
            f"line {first_line + len(lines) + 1}: the file ends after {len(lines)} of a station's "
            f"{n} points",
        )
    try:
        values = np.loadtxt(lines, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise InputError(
            path,
            f"near line {first_line + 1}: point lines must be 'x y z intensity [r g b]' "
            f"({error_line(exc)})",
        ) from None
    if values.shape[1] not in (4, 7) or not np.all(np.isfinite(values)):
        raise InputError(
            path,
            f"line {first_line + 1}: point lines must hold 4 or 7 finite numbers (x y z intensity "
            f"[r g b]), got {values.shape[1]}",
        )
    return values


def write_ptx(path: str, scans: list[Scan]) -> str:
    """Write ``scans`` as PTX stations: each scan's points in a frame at its origin (axes of the
    file frame), the matrix back to the file frame, one row of ``N`` columns per station,
    intensity (0.5 where absent) and colours when present."""
    with open(path, "w") as fh:
        for scan in scans:
            origin = np.zeros(3) if scan.origin is None else np.asarray(scan.origin, np.float64)
            local = scan.points - origin
            n = len(local)
            fh.write(f"{n}\n1\n")
            fh.write(" ".join(f"{v:.9g}" for v in origin) + "\n")
            fh.write("1 0 0\n0 1 0\n0 0 1\n")
            matrix = np.eye(4)
            matrix[:3, 3] = origin
            for row in matrix.T:
                fh.write(" ".join(f"{v:.9g}" for v in row) + "\n")
            columns = [
                local,
                (scan.intensity if scan.intensity is not None else np.full(n, 0.5))[:, None],
            ]
            if scan.colors is not None:
                columns.append(np.round(scan.colors * 255))
            np.savetxt(fh, np.hstack(columns), fmt="%.6f")
    return path
