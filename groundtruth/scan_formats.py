"""Terrestrial laser scanner exports: E57, PTX and PTS, with every station's pose, intensity and
colour; and the units a scan is written in.

A multi-station file gives one :class:`~.scans.Scan` per station, in the file's common frame
(each station's pose applied), each with its scanner's position as ``origin`` so that normals
and per-point uncertainty can refer to the scanner that saw the point.

Formats:

- **E57** (ASTM E2807), read and written with pye57 (libE57Format), after lfsynth's own checks
  of its header, XML nesting and declared point counts (:mod:`.scanheaders`): every ``data3D``
  scan with its pose (unit rotation quaternion w, x, y, z and translation: file frame from scan
  frame), Cartesian or spherical coordinates, ``intensity`` (scaled by the scan's intensity
  limits) and ``colorRed/Green/Blue`` (by its colour limits, else its prototype's integer
  bounds, else 0–255), read into float64. Invalid points are dropped.
- **PTX** (Leica, text): per station ``cols``, ``rows``, the scanner's registered position, its
  three axes (a rigid pose, related to the matrix by one user coordinate system for the whole
  file), a 4×4 matrix written transposed (the last line is the translation), then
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

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.groundtruth.scans import (
    BYTES_PER_POINT,
    MAX_COORDINATE,
    Scan,
    check_coordinates,
    check_pose,
    quaternion_rotation,
)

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
    return replace(
        scan,
        points=scan.points * factor,
        origin=None if scan.origin is None else scan.origin * factor,
    )


def load_scans(path: str | os.PathLike, role: str = "object", units: str = "m") -> list[Scan]:
    """The scans of one file in metres: one per station for E57 and PTX, else the one scan
    :func:`.scans.load_scan` reads (``units``: what the file's coordinates are in).

    Raises:
        InputError: see the readers; an unknown unit.
    """
    from dataclasses import replace

    from lfsynth.groundtruth.scans import load_scan

    path = os.fspath(path)
    factor = metres_per_unit(units)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".e57", ".ptx", ".pts"):
        return [scaled(load_scan(path, role), factor)]
    if not os.path.isfile(path):
        raise InputError(path, "scan file not found")
    if role not in ("object", "transparent"):
        raise InputError(path, f"scan role must be 'object' or 'transparent', got {role!r}")
    scans = (
        read_e57(path)
        if suffix == ".e57"
        else read_ptx(path)
        if suffix == ".ptx"
        else [read_pts(path)]
    )
    return [scaled(replace(scan, role=role), factor) for scan in scans]


# --- E57 -------------------------------------------------------------------------------------


def read_e57(path: str) -> list[Scan]:
    """Every scan of an E57 file in the file frame, with origin, intensity and colours.

    Before libE57Format (pye57) parses the file, lfsynth's own pass checks its header and the
    nesting of its XML (:func:`.scanheaders.check_e57_xml`); before any point is allocated,
    each scan's declared point count is checked against the limit, the memory available and
    the bytes its binary section holds (:func:`.scanheaders.check_e57_records`). The points
    are read into float64 buffers by lfsynth (not pye57's ``read_scan``, which fills a short
    read from uninitialised memory and normalises any quaternion): a scan delivering fewer
    points than it declares is refused, and coordinates and poses pass the checks of
    :mod:`.scans` (:func:`.scans.check_coordinates`, :func:`.scans.quaternion_rotation`,
    :func:`.scans.check_pose`) before any arithmetic.

    Raises:
        InputError: not an E57 file, XML nested too deep, no scans, a scan declaring more than
            :data:`lfsynth.core.limits.MAX_SCAN_POINTS` points, more than fits in memory or than its
            data holds, fewer points read than declared, non-finite or huge coordinates,
            intensities or colours, a pose that is not rigid (a quaternion that is not a unit
            one), no valid points.
    """
    import pye57

    from lfsynth.groundtruth import scanheaders

    declared = scanheaders.check_e57_xml(path)
    try:
        e57 = pye57.E57(path)
    except Exception as exc:  # libE57Format raises its own exception types
        raise InputError(path, f"not a readable E57 file ({_first_line(exc)})") from None
    try:
        headers = _e57_headers(path, e57, declared)
        return [_e57_scan(path, e57, i, header) for i, header in enumerate(headers)]
    finally:
        e57.close()


def _e57_headers(path: str, e57, declared: list) -> list:
    """pye57's scan headers once the point counts they declare are bounded (limit, memory, the
    bytes of each scan's binary section) and agree with lfsynth's pass over the XML."""
    from lfsynth.groundtruth import scanheaders

    try:
        headers = [e57.get_header(i) for i in range(e57.scan_count)]
        counts = [int(h.point_count) for h in headers]
    except Exception as exc:
        raise InputError(path, f"not a readable E57 file ({_first_line(exc)})") from None
    if not headers:
        raise InputError(path, "the E57 file holds no scans")
    if len(counts) != len(declared) or counts != [d.records for d in declared]:
        i = next(
            (i for i, (c, d) in enumerate(zip(counts, declared)) if c != d.records),
            min(len(counts), len(declared)),
        )
        raise InputError(
            path,
            f"E57 XML and libE57Format disagree on scan {i} of {len(counts)} (its points' recordCount; a malformed data3D section)",
        )
    if sum(counts) > limits.MAX_SCAN_POINTS:
        raise InputError(
            path, f"declares {sum(counts)} points (the limit is {limits.MAX_SCAN_POINTS})"
        )
    for i, (header, points) in enumerate(zip(headers, declared)):
        scanheaders.check_e57_records(
            path, points, _field_bits(header.points.prototype()), f"scan {i} ({_name(header, i)})"
        )
    limits.check_memory(path, BYTES_PER_POINT * sum(counts), "reading the scan")
    return headers


def _field_bits(node) -> list[tuple[str, int]]:
    """(name, least bits per record) of every terminal field under a prototype node, in the
    order of their bytestreams (depth first): an integer takes ``ceil(log2(max - min + 1))``
    bits, a float 32 or 64, a string none counted."""
    from pye57 import libe57

    kind = node.type()
    if kind in (libe57.NodeType.E57_STRUCTURE, libe57.NodeType.E57_VECTOR):
        parent = (
            libe57.StructureNode(node)
            if kind == libe57.NodeType.E57_STRUCTURE
            else libe57.VectorNode(node)
        )
        return [field for k in range(parent.childCount()) for field in _field_bits(parent.get(k))]
    if kind in (libe57.NodeType.E57_INTEGER, libe57.NodeType.E57_SCALED_INTEGER):
        number = (
            libe57.IntegerNode(node)
            if kind == libe57.NodeType.E57_INTEGER
            else libe57.ScaledIntegerNode(node)
        )
        return [
            (node.elementName(), max(int(number.maximum()) - int(number.minimum()), 0).bit_length())
        ]
    if kind == libe57.NodeType.E57_FLOAT:
        return [
            (
                node.elementName(),
                32
                if libe57.FloatNode(node).precision() == libe57.FloatPrecision.E57_SINGLE
                else 64,
            )
        ]
    return [(node.elementName(), 0)]


#: The fields lfsynth reads of an E57 scan, besides its coordinates.
E57_EXTRA_FIELDS = ("intensity", "colorRed", "colorGreen", "colorBlue")


def _e57_scan(path: str, e57, index: int, header) -> Scan:
    """Scan ``index`` in the file frame: its valid points checked, then posed."""
    name = _name(header, index)
    what = f"scan {index} ({name})"
    fields = header.point_fields
    cartesian = all(f"cartesian{c}" in fields for c in "XYZ")
    if not cartesian and not all(
        f in fields for f in ("sphericalRange", "sphericalAzimuth", "sphericalElevation")
    ):
        raise InputError(
            path, f"{what} has neither cartesianX/Y/Z nor sphericalRange/Azimuth/Elevation fields"
        )
    coords = (
        ("cartesianX", "cartesianY", "cartesianZ")
        if cartesian
        else ("sphericalRange", "sphericalAzimuth", "sphericalElevation")
    )
    state = "cartesianInvalidState" if cartesian else "sphericalInvalidState"
    wanted = list(coords) + [f for f in E57_EXTRA_FIELDS + (state,) if f in fields]
    data = _read_e57_fields(path, e57, header, wanted, what)
    if state in data:
        data = {
            k: v[data[state] == 0] for k, v in data.items() if k != state
        }  # 1, 2: direction only, no return
    local = np.stack([data[c] for c in coords], 1)
    check_coordinates(path, local, what)
    if not cartesian:
        local = _spherical_to_cartesian(local)
    rotation, translation = _e57_pose(path, header, what)
    points = local @ rotation.T + translation
    intensity = colors = None
    if "intensity" in data:
        lo, hi = _limits(
            path,
            header,
            "intensityLimits",
            "intensityMinimum",
            "intensityMaximum",
            data["intensity"],
            "intensity",
            what,
        )
        intensity = np.clip((data["intensity"] - lo) / max(hi - lo, 1e-12), 0, 1).astype(np.float32)
    if all(c in data for c in ("colorRed", "colorGreen", "colorBlue")):
        rgb = np.stack([data["colorRed"], data["colorGreen"], data["colorBlue"]], 1)
        lo, hi = _limits(
            path,
            header,
            "colorLimits",
            "colorRedMinimum",
            "colorRedMaximum",
            rgb,
            "colorRed",
            what,
            default=(0.0, 255.0),
        )
        colors = np.clip((rgb - lo) / max(hi - lo, 1e-12), 0, 1).astype(np.float32)
    return _station(path, index, points, intensity, colors, translation, name)


def _read_e57_fields(path: str, e57, header, names: list[str], what: str) -> dict[str, np.ndarray]:
    """float64 [N] per field of ``names``: all ``N`` records the scan declares, or InputError
    when its data delivers fewer (never a buffer left partly unwritten)."""
    from pye57 import libe57

    count = int(header.point_count)
    if count == 0:
        return {name: np.zeros(0) for name in names}
    data = {name: np.empty(count, np.float64) for name in names}
    buffers = libe57.VectorSourceDestBuffer()
    try:
        for name in names:
            buffers.append(
                libe57.SourceDestBuffer(e57.image_file, name, data[name], count, True, True)
            )
        reader = header.points.reader(buffers)
        try:
            got = reader.read()
        finally:
            reader.close()
    except Exception as exc:
        raise InputError(path, f"{what} cannot be read ({_first_line(exc)})") from None
    if got != count:
        raise InputError(
            path, f"{what} declares {count} points, its data holds {got} (truncated or corrupt)"
        )
    return data


def _spherical_to_cartesian(rae: np.ndarray) -> np.ndarray:
    """float64 [N, 3] x y z of E57 spherical coordinates [N, 3] (range, azimuth from +x towards
    +y, elevation from the xy plane towards +z; radians)."""
    r, azimuth, elevation = rae.T
    flat = r * np.cos(elevation)
    return np.stack([flat * np.cos(azimuth), flat * np.sin(azimuth), r * np.sin(elevation)], 1)


def _e57_pose(path: str, header, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(rotation float64 [3, 3], translation float64 [3]) of a scan's pose: file frame from scan
    frame; identity where the scan has none (or lacks one of its parts), refused unless rigid."""
    rotation, translation = np.eye(3), np.zeros(3)
    if not header.node.isDefined("pose"):
        return rotation, translation
    pose = header.node["pose"]
    try:
        if pose.isDefined("rotation"):
            rotation = quaternion_rotation(
                path, [_node_number(pose["rotation"][k]) for k in "wxyz"], f"{what}'s pose"
            )
        if pose.isDefined("translation"):
            translation = np.array(
                [_node_number(pose["translation"][k]) for k in "xyz"], np.float64
            )
    except InputError:
        raise
    except Exception as exc:  # a missing component, a string where a number belongs
        raise InputError(
            path,
            f"{what}'s pose is malformed ({_first_line(exc)}): rotation w x y z and translation x y z expected",
        ) from None
    check_pose(path, rotation, translation, f"{what}'s pose")
    return rotation, translation


def _limits(
    path: str,
    header,
    group: str,
    lo_key: str,
    hi_key: str,
    values: np.ndarray,
    field: str,
    what: str,
    default=None,
) -> tuple[float, float]:
    """(minimum, maximum) that map ``values`` (float64; finite and within
    :data:`.scans.MAX_COORDINATE`, or InputError) to [0, 1]: the scan header's ``group``, else
    the bounds of an integer ``field`` of its prototype, else ``default``, else the values' own
    range; limits that are not finite or beyond that bound are passed over."""
    from pye57 import libe57

    if not np.all(np.abs(values) <= MAX_COORDINATE):  # NaN fails the comparison
        raise InputError(
            path, f"{what} holds non-finite {field} values or values beyond +-{MAX_COORDINATE:g}"
        )
    found = []
    try:
        node = header.node[group]
        found.append((_node_number(node[lo_key]), _node_number(node[hi_key])))
    except Exception:  # the group is optional in E57
        pass
    try:
        proto = libe57.StructureNode(header.points.prototype()).get(field)
        if proto.type() == libe57.NodeType.E57_INTEGER:
            found.append(
                (
                    float(libe57.IntegerNode(proto).minimum()),
                    float(libe57.IntegerNode(proto).maximum()),
                )
            )
        elif proto.type() == libe57.NodeType.E57_SCALED_INTEGER:
            found.append(
                (
                    float(libe57.ScaledIntegerNode(proto).scaledMinimum()),
                    float(libe57.ScaledIntegerNode(proto).scaledMaximum()),
                )
            )
    except Exception:
        pass
    found += [default] if default is not None else []
    found.append((float(np.min(values)), float(np.max(values))) if values.size else (0.0, 1.0))
    return next(
        ((lo, hi) for lo, hi in found if abs(lo) <= MAX_COORDINATE and abs(hi) <= MAX_COORDINATE),
        (0.0, 1.0),
    )


def _node_number(node) -> float:
    """The value of an E57 Float, Integer or ScaledInteger node (scaled)."""
    return float(node.scaledValue() if hasattr(node, "scaledValue") else node.value())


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
            e57.write_scan_raw(
                data,
                name=scan.station or f"station {i}",
                rotation=np.array([1.0, 0.0, 0.0, 0.0]),
                translation=origin,
            )
    finally:
        e57.close()
    return path


# --- PTX -------------------------------------------------------------------------------------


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
    from lfsynth.groundtruth import scanheaders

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
                    f"line {line_no + len(header) + 1}: the file ends inside a station header (10 lines expected)",
                )
            n = cols * rows
            total += n
            scanheaders.check_fits(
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
                    f"line {start + 1}: station {k} declares {cols} x {rows} points, {total} in all, more than the limit of {limits.MAX_SCAN_POINTS}",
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
    return _station(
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
            f"line {start + 7}: station {index}'s matrix is not a rigid transform (the 4th number of lines {start + 7}-{start + 10} must be 0 0 0 1)",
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
            f"lines {start + 3}-{start + 10}: station {len(frames) - 1}'s registered pose (position and axes) and its matrix do not differ by "
            f"the transform (user coordinate system) they differ by in station 0 (an inconsistent header)",
        )


def _header_int(path: str, line: bytes, line_no: int) -> int:
    try:
        value = int(line.split()[0]) if len(line.split()) == 1 else -1
    except ValueError:
        value = -1
    if value < 1:
        raise InputError(
            path,
            f"line {line_no}: expected a positive whole number (a PTX station's column or row count), got {line[:40]!r}",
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
            f"line {line_no}: expected {count} finite numbers (a PTX station header), got {line[:60]!r}",
        )
    return values


def _point_lines(path: str, fh, n: int, first_line: int) -> np.ndarray:
    """float64 [n, C] of the next ``n`` lines (C = 4 or 7, the same on every line)."""
    lines = list(itertools.islice(fh, n))
    if len(lines) < n:
        raise InputError(
            path,
            f"line {first_line + len(lines) + 1}: the file ends after {len(lines)} of a station's {n} points",
        )
    try:
        values = np.loadtxt(lines, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise InputError(
            path,
            f"near line {first_line + 1}: point lines must be 'x y z intensity [r g b]' ({_first_line(exc)})",
        ) from None
    if values.shape[1] not in (4, 7) or not np.all(np.isfinite(values)):
        raise InputError(
            path,
            f"line {first_line + 1}: point lines must hold 4 or 7 finite numbers (x y z intensity [r g b]), got {values.shape[1]}",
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


# --- PTS -------------------------------------------------------------------------------------


def read_pts(path: str) -> Scan:
    """A PTS point cloud with intensity and colours (columns ``x y z``, ``x y z i``,
    ``x y z r g b`` or ``x y z i r g b``); count lines are skipped.

    Raises:
        InputError: see :func:`.scanheaders.check_text_cloud`; lines of 5 or more than 7 columns,
            or of different column counts; non-finite or huge coordinates
            (:func:`.scans.check_coordinates`), non-finite intensity or colours.
    """
    from lfsynth.groundtruth import scanheaders

    declared = scanheaders.check_text_cloud(path, ".pts")
    limits.check_memory(path, BYTES_PER_POINT * declared, "reading the scan")
    with open(path, "rb") as fh:
        lines = [
            line for line in fh if len(line.split()) > 1 and not line.lstrip().startswith(b"#")
        ]
    widths = {len(line.split()) for line in lines}
    if len(widths) != 1 or next(iter(widths)) not in (3, 4, 6, 7):
        raise InputError(
            path,
            f"PTS lines must all hold 3, 4, 6 or 7 numbers (x y z [intensity] [r g b]), found {sorted(widths)}",
        )
    values = np.loadtxt(lines, dtype=np.float64, ndmin=2)
    check_coordinates(path, values[:, :3])
    if not np.all(np.isfinite(values[:, 3:])):
        raise InputError(path, "PTS holds non-finite intensity or colour values")
    width = values.shape[1]
    intensity = colors = None
    if width in (4, 7):
        raw = values[:, 3]
        intensity = (
            (raw if raw.min() >= 0 and raw.max() <= 1 else (raw + 2048) / 4095)
            .clip(0, 1)
            .astype(np.float32)
        )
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
    """The :class:`.scans.Scan` of a station once it holds points, all within bounds."""
    if len(points) == 0:
        raise InputError(path, f"station {index} ({name}) holds no points")
    check_coordinates(path, points, f"station {index} ({name})")
    return Scan(points, None, colors, path=path, intensity=intensity, origin=origin, station=name)


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:120] if text else type(exc).__name__
