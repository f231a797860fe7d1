"""Terrestrial laser scanner exports: E57, PTX and PTS, with every station's pose, intensity and
colour; and the units a scan is written in.

A multi-station file gives one :class:`~.scans.Scan` per station, in the file's common frame
(each station's pose applied), each with its scanner's position as ``origin`` so that normals
and per-point uncertainty can refer to the scanner that saw the point.

Formats:

- **E57** (ASTM E2807), read and written with pye57 (libE57Format): every ``data3D`` scan with
  its pose (rotation quaternion w, x, y, z and translation: file frame from scan frame),
  Cartesian or spherical coordinates, ``intensity`` (scaled by the scan's intensity limits) and
  ``colorRed/Green/Blue`` (by its colour limits, usually 0–255). Invalid points are dropped.
- **PTX** (Leica, text): per station ``cols``, ``rows``, the scanner's registered position, its
  three axes, a 4×4 matrix written transposed (the last line is the translation), then
  ``rows × cols`` lines ``x y z intensity [r g b]`` in the scanner frame, intensity in [0, 1],
  colours 0–255; a missing return is ``0 0 0`` (dropped). Stations follow one another.
- **PTS** (Leica, text): an optional point-count line, then ``x y z [intensity] [r g b]`` lines;
  intensity as written by scanners (−2048 … 2047, mapped to [0, 1]) or already in [0, 1].
"""
from __future__ import annotations

import itertools
import math
import os

import numpy as np

from lfsynth import limits
from lfsynth.errors import InputError

from .scans import BYTES_PER_POINT, Scan

#: Metres per unit of ``--units``.
UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254}
#: Suffixes whose files hold several stations (the others hold one scan each).
STATION_SUFFIXES = (".e57", ".ptx")
#: The shortest point line a PTX can hold (``0 0 0 0`` and a newline): bounds the point count.
PTX_MIN_LINE_BYTES = 8


def metres_per_unit(units: str) -> float:
    """Metres per unit (``m``, ``mm``, ``cm``, ``in``).

    Raises:
        InputError: an unknown unit.
    """
    if units not in UNITS:
        raise InputError("--units", f"unknown unit {units!r} (one of {', '.join(UNITS)})")
    return UNITS[units]


def scaled(scan: Scan, factor: float) -> Scan:
    """The scan with positions (and its scanner's origin) multiplied by ``factor``."""
    from dataclasses import replace

    if factor == 1.0:
        return scan
    return replace(scan, points=scan.points * factor, origin=None if scan.origin is None else scan.origin * factor)


def load_scans(path: str | os.PathLike, role: str = "object", units: str = "m") -> list[Scan]:
    """The scans of one file in metres: one per station for E57 and PTX, else the one scan
    :func:`.scans.load_scan` reads (``units``: what the file's coordinates are in).

    Raises:
        InputError: see the readers; an unknown unit.
    """
    from dataclasses import replace

    from .scans import load_scan

    path = os.fspath(path)
    factor = metres_per_unit(units)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".e57", ".ptx", ".pts"):
        return [scaled(load_scan(path, role), factor)]
    if not os.path.isfile(path):
        raise InputError(path, "scan file not found")
    if role not in ("object", "transparent"):
        raise InputError(path, f"scan role must be 'object' or 'transparent', got {role!r}")
    scans = read_e57(path) if suffix == ".e57" else read_ptx(path) if suffix == ".ptx" else [read_pts(path)]
    return [scaled(replace(scan, role=role), factor) for scan in scans]


# --- E57 -------------------------------------------------------------------------------------


def read_e57(path: str) -> list[Scan]:
    """Every scan of an E57 file in the file frame, with origin, intensity and colours.

    Raises:
        InputError: not an E57 file, no scans, a scan declaring more than
            :data:`lfsynth.limits.MAX_SCAN_POINTS` points or more than fits in memory (checked on
            the XML header, before any point is decoded), no finite points.
    """
    import pye57

    try:
        e57 = pye57.E57(path)
    except Exception as exc:  # libE57Format raises its own exception types
        raise InputError(path, f"not a readable E57 file ({_first_line(exc)})") from None
    try:
        count = e57.scan_count
        if count == 0:
            raise InputError(path, "the E57 file holds no scans")
        headers = [e57.get_header(i) for i in range(count)]
        total = sum(int(h.point_count) for h in headers)
        if total > limits.MAX_SCAN_POINTS:
            raise InputError(path, f"declares {total} points (the limit is {limits.MAX_SCAN_POINTS})")
        limits.check_memory(path, BYTES_PER_POINT * total, "reading the scan")
        scans = []
        for i, header in enumerate(headers):
            cartesian = "cartesianX" in header.point_fields  # placed here (pye57's own placement copies twice); spherical ones by pye57
            try:
                data = e57.read_scan(i, intensity=True, colors=True, ignore_missing_fields=True, transform=not cartesian)
            except Exception as exc:
                raise InputError(path, f"scan {i} cannot be read ({_first_line(exc)})") from None
            points = np.stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]], 1).astype(np.float64)
            if cartesian and header.has_pose():
                points = points @ header.rotation_matrix.T
                points += header.translation
            intensity = colors = None
            if "intensity" in data:
                lo, hi = _limits(header, "intensityLimits", "intensityMinimum", "intensityMaximum", data["intensity"])
                intensity = np.clip((data["intensity"] - lo) / max(hi - lo, 1e-12), 0, 1).astype(np.float32)
            if "colorRed" in data:
                lo, hi = _limits(header, "colorLimits", "colorRedMinimum", "colorRedMaximum", data["colorRed"], default=(0.0, 255.0))
                rgb = np.stack([data["colorRed"], data["colorGreen"], data["colorBlue"]], 1).astype(np.float64)
                colors = np.clip((rgb - lo) / max(hi - lo, 1e-12), 0, 1).astype(np.float32)
            origin = np.asarray(header.translation, np.float64) if header.has_pose() else np.zeros(3)
            scans.append(_station(path, i, points, intensity, colors, origin, _name(header, i)))
    finally:
        e57.close()
    return scans


def _limits(header, group: str, lo_key: str, hi_key: str, values: np.ndarray, default=None) -> tuple[float, float]:
    """(minimum, maximum) declared by the scan header's ``group``, else ``default``, else the
    values' own range."""
    try:
        node = header.node[group]
        return float(node[lo_key].value()), float(node[hi_key].value())
    except Exception:  # the group is optional in E57
        if default is not None:
            return default
        return float(np.min(values)), float(np.max(values))


def _name(header, index: int) -> str:
    try:
        return str(header.node["name"].value())
    except Exception:
        return f"scan {index}"


def write_e57(path: str, scans: list[Scan]) -> str:
    """Write ``scans`` (each a station: points in the file frame, ``origin`` its scanner) as an
    E57 file with pye57: each scan's points in its own frame (translated by its origin, not
    rotated) with the pose back to the file frame, intensity and 8-bit colours when present."""
    import pye57

    e57 = pye57.E57(path, mode="w")
    try:
        for i, scan in enumerate(scans):
            origin = np.zeros(3) if scan.origin is None else np.asarray(scan.origin, np.float64)
            local = scan.points - origin
            data = {"cartesianX": local[:, 0], "cartesianY": local[:, 1], "cartesianZ": local[:, 2]}
            if scan.intensity is not None:
                data["intensity"] = scan.intensity.astype(np.float64)
            if scan.colors is not None:
                rgb = np.clip(np.round(scan.colors * 255), 0, 255).astype(np.uint8)
                data.update(colorRed=rgb[:, 0], colorGreen=rgb[:, 1], colorBlue=rgb[:, 2])
            e57.write_scan_raw(data, name=scan.station or f"station {i}", rotation=np.array([1.0, 0.0, 0.0, 0.0]), translation=origin)
    finally:
        e57.close()
    return path


# --- PTX -------------------------------------------------------------------------------------


def read_ptx(path: str) -> list[Scan]:
    """Every station of a PTX file in the file frame (each station's matrix applied), with the
    scanner's registered position as origin, intensity and colours; missing returns dropped.

    Raises:
        InputError: a malformed header (naming the line), a station declaring more points than
            the file can hold or than :data:`lfsynth.limits.MAX_SCAN_POINTS`, a point line of
            another column count, no points.
    """
    size = os.path.getsize(path)
    scans = []
    line_no = 0
    total = 0
    with open(path, "rb") as fh:
        while True:
            header = list(itertools.islice(fh, 10))
            if not header or all(not line.strip() for line in header):
                break
            start = line_no
            cols, rows = (_header_int(path, header[k] if k < len(header) else b"", start + k + 1) for k in (0, 1))
            if len(header) < 10:
                raise InputError(path, f"line {line_no + len(header) + 1}: the file ends inside a station header (10 lines expected)")
            position = _header_numbers(path, header[2], start + 3, 3)
            matrix = np.array([_header_numbers(path, header[6 + k], start + 7 + k, 4) for k in range(4)]).T  # written transposed
            if not np.allclose(matrix[3], [0, 0, 0, 1], atol=1e-6) or abs(np.linalg.det(matrix[:3, :3]) - 1) > 1e-3:
                raise InputError(path, f"line {start + 7}: station {len(scans)}'s matrix is not a rigid transform")
            n = cols * rows
            total += n
            if total > limits.MAX_SCAN_POINTS or n * PTX_MIN_LINE_BYTES > size:
                raise InputError(path, f"line {start + 1}: station {len(scans)} declares {cols} x {rows} points, more than the file ({size} bytes) can hold")
            limits.check_memory(path, BYTES_PER_POINT * total, "reading the scan")
            line_no += 10
            values = _point_lines(path, fh, n, line_no)
            line_no += n
            keep = np.any(values[:, :3] != 0, axis=1)  # 0 0 0: no return
            values = values[keep]
            local = values[:, :3]
            points = local @ matrix[:3, :3].T + matrix[:3, 3]
            intensity = np.clip(values[:, 3], 0, 1).astype(np.float32) if values.shape[1] >= 4 else None
            colors = np.clip(values[:, 4:7] / 255.0, 0, 1).astype(np.float32) if values.shape[1] >= 7 else None
            scans.append(_station(path, len(scans), points, intensity, colors, np.asarray(position, np.float64), f"station {len(scans)}"))
    if not scans:
        raise InputError(path, "no stations in the PTX file")
    return scans


def _header_int(path: str, line: bytes, line_no: int) -> int:
    try:
        value = int(line.split()[0]) if len(line.split()) == 1 else -1
    except ValueError:
        value = -1
    if value < 1:
        raise InputError(path, f"line {line_no}: expected a positive whole number (a PTX station's column or row count), got {line[:40]!r}")
    return value


def _header_numbers(path: str, line: bytes, line_no: int, count: int) -> list[float]:
    try:
        values = [float(v) for v in line.split()]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise InputError(path, f"line {line_no}: expected {count} finite numbers (a PTX station header), got {line[:60]!r}")
    return values


def _point_lines(path: str, fh, n: int, first_line: int) -> np.ndarray:
    """float64 [n, C] of the next ``n`` lines (C = 4 or 7, the same on every line)."""
    lines = list(itertools.islice(fh, n))
    if len(lines) < n:
        raise InputError(path, f"line {first_line + len(lines) + 1}: the file ends after {len(lines)} of a station's {n} points")
    try:
        values = np.loadtxt(lines, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise InputError(path, f"near line {first_line + 1}: point lines must be 'x y z intensity [r g b]' ({_first_line(exc)})") from None
    if values.shape[1] not in (4, 7) or not np.all(np.isfinite(values)):
        raise InputError(path, f"line {first_line + 1}: point lines must hold 4 or 7 finite numbers (x y z intensity [r g b]), got {values.shape[1]}")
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
            columns = [local, (scan.intensity if scan.intensity is not None else np.full(n, 0.5))[:, None]]
            if scan.colors is not None:
                columns.append(np.round(scan.colors * 255))
            np.savetxt(fh, np.hstack(columns), fmt="%.6f")
    return path


# --- PTS -------------------------------------------------------------------------------------


def read_pts(path: str) -> Scan:
    """A PTS point cloud with intensity and colours (columns ``x y z``, ``x y z i``,
    ``x y z r g b`` or ``x y z i r g b``); count lines are skipped.

    Raises:
        InputError: see :func:`.scanheaders.check_text_cloud`; lines of 5 or more than 7 columns,
            or of different column counts.
    """
    from . import scanheaders

    declared = scanheaders.check_text_cloud(path, ".pts")
    limits.check_memory(path, BYTES_PER_POINT * declared, "reading the scan")
    with open(path, "rb") as fh:
        lines = [line for line in fh if len(line.split()) > 1 and not line.lstrip().startswith(b"#")]
    widths = {len(line.split()) for line in lines}
    if len(widths) != 1 or next(iter(widths)) not in (3, 4, 6, 7):
        raise InputError(path, f"PTS lines must all hold 3, 4, 6 or 7 numbers (x y z [intensity] [r g b]), found {sorted(widths)}")
    values = np.loadtxt(lines, dtype=np.float64, ndmin=2)
    width = values.shape[1]
    intensity = colors = None
    if width in (4, 7):
        raw = values[:, 3]
        intensity = (raw if raw.min() >= 0 and raw.max() <= 1 else (raw + 2048) / 4095).clip(0, 1).astype(np.float32)
    if width >= 6:
        colors = np.clip(values[:, width - 3 :] / 255.0, 0, 1).astype(np.float32)
    return Scan(values[:, :3].copy(), None, colors, path=path, intensity=intensity)


def write_pts(path: str, scan: Scan) -> str:
    """Write a PTS file: the point count, then ``x y z intensity r g b`` (Leica's intensity
    range −2048 … 2047 and 8-bit colours), columns left out where the scan has none."""
    columns = [scan.points]
    if scan.intensity is not None:
        columns.append(np.round(scan.intensity * 4095 - 2048)[:, None])
    if scan.colors is not None:
        columns.append(np.round(scan.colors * 255))
    with open(path, "w") as fh:
        fh.write(f"{len(scan.points)}\n")
        np.savetxt(fh, np.hstack(columns), fmt="%.6f")
    return path


# --- common ----------------------------------------------------------------------------------


def _station(path: str, index: int, points, intensity, colors, origin, name: str) -> Scan:
    if len(points) == 0:
        raise InputError(path, f"station {index} ({name}) holds no points")
    if not np.all(np.isfinite(points)):
        raise InputError(path, f"station {index} ({name}) holds non-finite coordinates")
    return Scan(points, None, colors, path=path, intensity=intensity, origin=origin, station=name)


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:120] if text else type(exc).__name__
