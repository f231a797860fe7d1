"""The header of a PCD file (PCL's format), parsed and checked, and its data against it (see
:mod:`.scanheaders`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.scan_bytes import (
    BLANK,
    MAX_HEADER_BYTES,
    LinePattern,
    check_points,
    columns_pattern,
    file_head,
    file_size,
    header_count,
    header_line_end,
    open_binary,
    scan_lines,
)

#: Most values one PCD point may have (the sum of its fields' COUNTs).
MAX_PCD_VALUES = 4096


@dataclass(frozen=True)
class PcdHeader:
    """A parsed PCD header: per field its ``fields`` name, ``sizes`` (bytes), ``types`` (I, U,
    F) and ``counts`` (values); ``width``, ``height``, ``points``, ``data`` (ascii, binary,
    binary_compressed), ``data_offset`` (bytes of header), ``lines`` (lines of header)."""

    fields: tuple[str, ...]
    sizes: tuple[int, ...]
    types: tuple[str, ...]
    counts: tuple[int, ...]
    width: int
    height: int
    points: int
    data: str
    data_offset: int
    lines: int

    @property
    def record_bytes(self) -> int:
        """Bytes of one point in binary data."""
        return sum(s * c for s, c in zip(self.sizes, self.counts))

    @property
    def values(self) -> int:
        """Numbers of one point (one ASCII line)."""
        return sum(self.counts)


_PCD_KEYS = (
    "VERSION",
    "FIELDS",
    "SIZE",
    "TYPE",
    "COUNT",
    "WIDTH",
    "HEIGHT",
    "VIEWPOINT",
    "POINTS",
    "DATA",
)


def read_pcd_header(path: str) -> PcdHeader:
    """Parse the header of the PCD file ``path`` (at most :data:`MAX_HEADER_BYTES`, up to and
    including its ``DATA`` line).

    Raises:
        InputError: no DATA line within the limit, a malformed or inconsistent line, a point
            count above the limit or different from ``WIDTH × HEIGHT``.
    """
    head = file_head(path, MAX_HEADER_BYTES + 1)
    keys, offset, number = {}, 0, 0
    while "DATA" not in keys:
        end = header_line_end(head, offset)
        if end < 0:
            raise InputError(
                path,
                f"PCD header has no DATA line in its first {MAX_HEADER_BYTES // 1024} KB "
                "(truncated or not a PCD file)",
            )
        words, offset, number = head[offset:end].decode("latin-1").split(), end + 1, number + 1
        if not words or words[0].startswith("#"):
            continue
        if words[0] not in _PCD_KEYS:
            raise InputError(
                path,
                f"PCD header line {number}: unknown keyword {words[0][:20]!r} "
                f"({', '.join(_PCD_KEYS)} expected)",
            )
        keys[words[0]] = words[1:]
    return _pcd_header(path, keys, offset, number)


def _pcd_header(path: str, keys: dict, offset: int, lines: int) -> PcdHeader:
    fields = tuple(keys.get("FIELDS", ()))
    n = len(fields)
    if (
        not n
        or any(len(keys.get(k, ())) != n for k in ("SIZE", "TYPE"))
        or len(keys.get("COUNT", fields)) != n
    ):
        raise InputError(
            path, "PCD header: FIELDS, SIZE, TYPE and COUNT must list one entry per field"
        )
    sizes = tuple(header_count(path, s, "PCD SIZE") for s in keys["SIZE"])
    types = tuple(keys["TYPE"])
    counts = tuple(header_count(path, c, "PCD COUNT") for c in keys.get("COUNT", ["1"] * n))
    for field, size, kind, count in zip(fields, sizes, types, counts):
        if (
            kind not in ("I", "U", "F")
            or size not in ((4, 8) if kind == "F" else (1, 2, 4, 8))
            or count < 1
        ):
            raise InputError(
                path,
                f"PCD field {field[:20]!r}: TYPE {kind[:4]!r} SIZE {size} COUNT {count} (TYPE I/U "
                "with SIZE 1, 2, 4, 8 or F with 4, 8; COUNT >= 1 expected)",
            )
    if sum(counts) > MAX_PCD_VALUES:
        raise InputError(
            path,
            f"PCD points have {sum(counts)} values each, more than the limit of {MAX_PCD_VALUES}",
        )
    _check_pcd_fields(path, fields, sizes, counts)
    width, height, points = (_pcd_number(path, keys, k) for k in ("WIDTH", "HEIGHT", "POINTS"))
    for what, value in (("WIDTH", width), ("HEIGHT", height), ("POINTS", points)):
        check_points(path, value, f"points ({what})")
    if points != width * height:
        raise InputError(
            path,
            f"PCD declares POINTS {points} (WIDTH x HEIGHT = {width} x {height} = "
            f"{width * height} expected)",
        )
    data = keys["DATA"][0] if len(keys["DATA"]) == 1 else " ".join(keys["DATA"])
    if data not in ("ascii", "binary", "binary_compressed"):
        raise InputError(
            path, f"PCD DATA {data[:30]!r} (ascii, binary or binary_compressed expected)"
        )
    return PcdHeader(fields, sizes, types, counts, width, height, points, data, offset, lines)


def _check_pcd_fields(path: str, fields: tuple, sizes: tuple, counts: tuple) -> None:
    """x, y, z; normals all three or none (Open3D crashes on some); scalar coordinates and
    normals, colours packed in 4 bytes."""
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(path, f"PCD has no x, y, z fields (FIELDS {' '.join(fields)[:60]})")
    normals = [n for n in ("normal_x", "normal_y", "normal_z") if n in fields]
    if normals and len(normals) != 3:
        raise InputError(
            path,
            f"PCD has the field(s) {', '.join(normals)} (normal_x, normal_y, normal_z all or none "
            "expected)",
        )
    for field, size, count in zip(fields, sizes, counts):
        if field in ("x", "y", "z", "normal_x", "normal_y", "normal_z") and count != 1:
            raise InputError(path, f"PCD field {field!r} has COUNT {count} (1 expected)")
        if field in ("rgb", "rgba") and (size, count) != (4, 1):
            raise InputError(
                path,
                f"PCD field {field!r} has SIZE {size} COUNT {count} (a colour packed in SIZE 4 "
                "COUNT 1 expected)",
            )


def _pcd_number(path: str, keys: dict, key: str) -> int:
    default = {"HEIGHT": ["1"]}.get(key)
    if key == "POINTS" and "POINTS" not in keys and "WIDTH" in keys:
        default = [str(_pcd_number(path, keys, "WIDTH") * _pcd_number(path, keys, "HEIGHT"))]
    words = keys.get(key, default)
    if not words or len(words) != 1:
        raise InputError(path, f"PCD header needs one {key} value")
    return header_count(path, words[0], f"PCD {key}")


def check_pcd(path: str) -> PcdHeader:
    """The header of the PCD file ``path`` once its data is known to hold ``POINTS`` points.

    Raises:
        InputError: see :func:`read_pcd_header`; truncated binary data, compressed data of
            another uncompressed size, ASCII data that is not ``POINTS`` lines of numbers.
    """
    header = read_pcd_header(path)
    have = file_size(path) - header.data_offset
    need = header.points * header.record_bytes
    if header.data == "binary" and have < need:
        raise InputError(
            path,
            f"binary PCD is truncated: {have} bytes after the header ({header.points} points x "
            f"{header.record_bytes} bytes = {need} expected)",
        )
    if header.data == "binary_compressed":
        _check_pcd_compressed(path, header, have, need)
    if header.data == "ascii":
        pattern = LinePattern(
            columns_pattern(header.values, exact=True) + rb"|" + BLANK,
            f"{header.values} numbers (an ASCII PCD point of {' '.join(header.fields)[:40]})",
        )
        lines = scan_lines(path, header.data_offset, pattern, None, header.lines + 1)
        if lines != header.points:
            raise InputError(
                path, f"ASCII PCD has {lines} line(s) of points (POINTS {header.points} expected)"
            )
    return header


def _check_pcd_compressed(path: str, header: PcdHeader, have: int, need: int) -> None:
    with open_binary(path) as fh:
        fh.seek(header.data_offset)
        sizes = fh.read(8)
    if len(sizes) < 8:
        raise InputError(
            path, "binary_compressed PCD is truncated (two uint32 sizes expected after the header)"
        )
    compressed, uncompressed = struct.unpack("<II", sizes)
    if uncompressed != need:
        raise InputError(
            path,
            f"binary_compressed PCD declares {uncompressed} bytes uncompressed ({header.points} "
            f"points x {header.record_bytes} bytes = {need} expected)",
        )
    if compressed > have - 8:
        raise InputError(
            path,
            f"binary_compressed PCD is truncated: {have - 8} bytes of compressed data "
            f"({compressed} declared)",
        )
