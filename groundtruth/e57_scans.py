"""E57 scans (ASTM E2807) read and written with pye57 (libE57Format), after lfsynth's own checks
of the file (:mod:`.e57_header`); see :mod:`.scan_formats`.
"""

from __future__ import annotations

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.groundtruth import e57_header
from lfsynth.groundtruth.scan_model import (
    BYTES_PER_POINT,
    MAX_COORDINATE,
    Scan,
    check_coordinates,
    check_pose,
    error_line,
    quaternion_rotation,
    station_scan,
)


def read_e57(path: str) -> list[Scan]:
    """Every scan of an E57 file in the file frame, with origin, intensity and colours.

    Before libE57Format (pye57) parses the file, lfsynth's own pass checks its header and the
    nesting of its XML (:func:`.e57_header.check_e57_xml`); before any point is allocated,
    each scan's declared point count is checked against the limit, the memory available and
    the bytes its binary section holds (:func:`.e57_header.check_e57_records`). The points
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

    declared = e57_header.check_e57_xml(path)
    try:
        e57 = pye57.E57(path)
    except Exception as exc:  # libE57Format raises its own exception types
        raise InputError(path, f"not a readable E57 file ({error_line(exc)})") from None
    try:
        headers = _e57_headers(path, e57, declared)
        return [_e57_scan(path, e57, i, header) for i, header in enumerate(headers)]
    finally:
        e57.close()


def _e57_headers(path: str, e57, declared: list) -> list:
    """pye57's scan headers once the point counts they declare are bounded (limit, memory, the
    bytes of each scan's binary section) and agree with lfsynth's pass over the XML."""
    try:
        headers = [e57.get_header(i) for i in range(e57.scan_count)]
        counts = [int(h.point_count) for h in headers]
    except Exception as exc:
        raise InputError(path, f"not a readable E57 file ({error_line(exc)})") from None
    if not headers:
        raise InputError(path, "the E57 file holds no scans")
    if len(counts) != len(declared) or counts != [d.records for d in declared]:
        i = next(
            (i for i, (c, d) in enumerate(zip(counts, declared)) if c != d.records),
            min(len(counts), len(declared)),
        )
        raise InputError(
            path,
            f"E57 XML and libE57Format disagree on scan {i} of {len(counts)} (its points' "
            "recordCount; a malformed data3D section)",
        )
    if sum(counts) > limits.MAX_SCAN_POINTS:
        raise InputError(
            path, f"declares {sum(counts)} points (the limit is {limits.MAX_SCAN_POINTS})"
        )
    for i, (header, points) in enumerate(zip(headers, declared)):
        e57_header.check_e57_records(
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
    return station_scan(path, index, points, intensity, colors, translation, name)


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
        raise InputError(path, f"{what} cannot be read ({error_line(exc)})") from None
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
            f"{what}'s pose is malformed ({error_line(exc)}): rotation w x y z and translation x "
            "y z expected",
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
