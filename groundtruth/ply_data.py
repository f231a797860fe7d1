"""The data of a PLY file against its header: ASCII records line by line (chunks of alike
records at once), binary records by their size, lists walked; face indices in range.
"""

from __future__ import annotations

import re
import struct

import numpy as np

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.ply_header import (
    PLY_TYPES,
    PlyElement,
    PlyHeader,
    check_indices,
    check_list_length,
    is_face_list,
    read_ply_header,
    records_text,
)
from lfsynth.groundtruth.scan_bytes import (
    BLANK,
    NUMBER,
    NUMBERS,
    LinePattern,
    file_size,
    line_chunks,
    nonblank_lines,
    open_binary,
)


def check_ply(path: str) -> PlyHeader:
    """The header of the PLY file ``path`` once its data is known to hold what it declares.

    Binary: at least the bytes of :meth:`PlyElement.min_record_bytes` per record, and every list
    inside the file (walked record by record where lists differ in length). ASCII: one line of
    numbers per record, each line as long as its lists say. Either way a face lists 3 or more
    vertex indices (Open3D crashes on fewer).

    Raises:
        InputError: see :func:`read_ply_header`; truncated or malformed data.
    """
    header = read_ply_header(path)
    if header.format == "ascii":
        _check_ply_ascii(path, header)
        return header
    have = file_size(path) - header.data_offset
    need = sum(e.count * e.min_record_bytes() for e in header.elements)
    if have < need:
        raise InputError(
            path,
            f"binary PLY is truncated: {have} bytes after the header ({records_text(header)} need "
            f"at least {need})",
        )
    _check_ply_binary(path, header)
    return header


# ASCII PLY: the records of each element, one line each, in file order.
_NUMBER_LINES = LinePattern(
    rb"(?:" + NUMBERS + rb"|" + BLANK + rb")", "numbers (an ASCII PLY record)"
)
_INT = rb"[-+]?+\d++"


def _check_ply_ascii(path: str, header: PlyHeader) -> None:
    """One line per record, every line a record of its element (lists as long as they say,
    face indices in range); chunks of records alike are checked as a whole."""
    ends = [sum(e.count for e in header.elements[: i + 1]) for i in range(len(header.elements))]
    record, line_no = 0, header.lines + 1
    for chunk in line_chunks(path, header.data_offset, line_no):
        k = _element_at(ends, record)
        lines = nonblank_lines(chunk)
        if (
            k is not None
            and record + lines <= ends[k]
            and _uniform_chunk(header.elements[k], chunk, header.vertices)
        ):
            record += lines
        else:
            _NUMBER_LINES.check(path, chunk, line_no)
            record = _check_ascii_lines(path, header, ends, chunk, record, line_no)
        line_no += chunk.count(b"\n")
    if record != (ends[-1] if ends else 0):
        raise InputError(
            path,
            f"ASCII PLY has {record} data line(s) ({records_text(header)} expected, one line each)",
        )


def _element_at(ends: list[int], record: int) -> int | None:
    """Index of the element holding data line ``record`` (None past the last)."""
    for k, end in enumerate(ends):
        if record < end:
            return k
    return None


def _uniform_chunk(element: PlyElement, chunk: bytes, vertices: int) -> bool:
    """True when every line of ``chunk`` is a record of ``element`` with the list lengths of
    its first line, at least 3 and in-range indices for faces (False: check line by line)."""
    first = chunk.lstrip().split(b"\n", 1)[0].split()
    lengths, at = [], 0
    for prop in element.properties:
        if prop.count_type is not None:
            if at >= len(first) or not first[at].isdigit() or int(first[at]) > 1000:
                return False
            lengths.append(int(first[at]))
            if is_face_list(element, prop) and lengths[-1] < 3:
                return False
            at += lengths[-1]
        at += 1
    line = rb"[ \t]*+" + rb"[ \t]++".join(_record_parts(element, lengths)) + rb"[ \t]*+"
    if not re.fullmatch(
        rb"(?:(?:" + line + rb"|[ \t]*+)\r?\n)*+(?:(?:" + line + rb"|[ \t]*+)\r?)?+", chunk
    ):
        return False
    if not any(is_face_list(element, p) for p in element.properties):
        return True
    values = np.fromstring(chunk, sep=" ").reshape(-1, at)  # the lines are numbers: no parse errors
    column, lists = 0, iter(lengths)
    for prop in element.properties:
        length = 0 if prop.count_type is None else next(lists)
        if is_face_list(element, prop):
            indices = values[:, column + 1 : column + 1 + length]
            if not np.all((indices >= 0) & (indices < vertices)):
                return False
        column += 1 if prop.count_type is None else 1 + length
    return True


def _record_parts(element: PlyElement, lengths: list[int]) -> list[bytes]:
    """Patterns of the values of one record of ``element`` whose lists have ``lengths``."""
    parts, lists = [], iter(lengths)
    for prop in element.properties:
        if prop.count_type is None:
            parts.append(NUMBER)
            continue
        length = next(lists)
        parts.append(rb"\+?+0*+" + str(length).encode() if length else rb"\+?+0++")
        parts.extend([_INT if is_face_list(element, prop) else NUMBER] * length)
    return parts


def _check_ascii_lines(
    path: str, header: PlyHeader, ends: list[int], chunk: bytes, record: int, line_no: int
) -> int:
    """Check the records of ``chunk`` line by line (lists, element boundaries); returns the
    next record's index."""
    for offset, line in enumerate(chunk.split(b"\n")):
        words = line.split()
        if not words:
            continue
        k = _element_at(ends, record)
        if k is not None:
            element = header.elements[k]
            _check_ascii_record(
                path,
                element,
                words,
                record - (ends[k] - element.count),
                line_no + offset,
                header.vertices,
            )
        record += 1
    return record


def _check_ascii_record(
    path: str, element: PlyElement, words: list[bytes], index: int, line_no: int, vertices: int
) -> None:
    """InputError unless ``words`` (one line) are exactly one record of ``element`` (a face's
    vertex indices: integers in [0, vertices))."""
    at = 0
    for prop in element.properties:
        if prop.count_type is None:
            at += 1
            continue
        if at >= len(words) or not re.fullmatch(rb"\+?\d{1,9}", words[at]):
            raise InputError(
                path,
                f"line {line_no}: {element.name[:20]} {index} lacks the integer length of its "
                f"'{prop.name[:20]}' list",
            )
        length = int(words[at])
        check_list_length(path, element, prop, length, index, f" (line {line_no})")
        if is_face_list(element, prop):
            items = words[at + 1 : at + 1 + length]
            if not all(re.fullmatch(_INT, w) for w in items):
                raise InputError(
                    path, f"line {line_no}: face {index} has vertex indices that are not integers"
                )
            check_indices(path, [int(w) for w in items], vertices, index, f" (line {line_no})")
        at += 1 + length
    if at != len(words):
        raise InputError(
            path,
            f"line {line_no} holds {len(words)} numbers ({element.name[:20]} {index}: {at} "
            "expected)",
        )


# Binary PLY: lists are walked; fixed-size elements are skipped by their size.
_NUMPY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _check_ply_binary(path: str, header: PlyHeader) -> None:
    order = "<" if header.format == "binary_little_endian" else ">"
    size, offset = file_size(path), header.data_offset
    for element in header.elements:
        if element.has_lists and element.count:
            offset = _walk_list_element(path, element, offset, size, order, header.vertices)
        else:
            offset += element.count * element.min_record_bytes()
    if offset > size:
        raise InputError(
            path,
            f"binary PLY is truncated: {size - header.data_offset} bytes after the header "
            f"({offset - header.data_offset} expected)",
        )


def _walk_list_element(
    path: str, element: PlyElement, offset: int, size: int, order: str, vertices: int
) -> int:
    """Byte just past the records of ``element`` (which has lists) starting at ``offset``;
    a face's vertex indices must lie in [0, vertices).

    When every record's lists have the lengths of the first record's (all triangles), the
    records are checked in blocks with numpy; from the first that differs on, one by one.
    """
    reader = _Reader(path, offset, size, vertices)
    lengths = reader.record(element, 0, order)
    dtype = _record_dtype(element, lengths, order)
    whole = min(element.count, (size - offset) // dtype.itemsize)
    same = _uniform_records(path, element, dtype, lengths, offset, whole, vertices)
    if same == element.count:
        return offset + same * dtype.itemsize
    reader = _Reader(path, offset + same * dtype.itemsize, size, vertices)
    for index in range(same, element.count):
        reader.record(element, index, order)
    return reader.position


def _record_dtype(element: PlyElement, lengths: list[int], order: str) -> np.dtype:
    """numpy dtype of one record of ``element`` whose lists have ``lengths``; fields ``p<i>``
    (scalars, list items) and ``n<i>`` (list lengths)."""
    fields, lists = [], iter(lengths)
    for i, prop in enumerate(element.properties):
        if prop.count_type is not None:
            fields.append((f"n{i}", order + _NUMPY_TYPES[prop.count_type]))
            length = next(lists)
            if length:
                fields.append((f"p{i}", order + _NUMPY_TYPES[prop.type], (length,)))
        else:
            fields.append((f"p{i}", order + _NUMPY_TYPES[prop.type]))
    return np.dtype(fields)


def _uniform_records(
    path: str,
    element: PlyElement,
    dtype: np.dtype,
    lengths: list[int],
    offset: int,
    records: int,
    vertices: int,
) -> int:
    """How many of the first ``records`` records (from byte ``offset``) have lists of
    ``lengths``; InputError for a face among them with indices outside [0, vertices)."""
    if records == 0:
        return 0
    try:
        data = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=(records,))
    except (OSError, ValueError) as exc:
        raise InputError(path, f"cannot read the file ({exc})") from None
    names = [f"n{i}" for i, p in enumerate(element.properties) if p.count_type is not None]
    faces = [f"p{i}" for i, p in enumerate(element.properties) if is_face_list(element, p)]
    block = 1 << 20
    for start in range(0, records, block):
        part = data[start : start + block]
        differs = np.zeros(len(part), bool)
        for name, length in zip(names, lengths):
            differs |= part[name] != length
        same = int(np.argmax(differs)) if differs.any() else len(part)
        for name in faces:
            indices = part[name][:same]
            outside = np.any(
                (indices < 0) | (indices >= vertices) | (indices != np.floor(indices)), axis=1
            )
            if outside.any():
                k = int(np.argmax(outside))
                check_indices(path, indices[k].tolist(), vertices, start + k)
        if same < len(part):
            return start + same
    return records


class _Reader:
    """Reads records of a binary PLY one by one from byte ``offset``, buffered; a face's
    vertex indices must lie in [0, vertices)."""

    def __init__(self, path: str, offset: int, size: int, vertices: int):
        self.path, self.size, self.position, self.vertices = path, size, offset, vertices
        self.buffer, self.at = b"", 0

    def take(self, nbytes: int, what: str) -> int:
        """Advance ``nbytes``; returns the buffer index where they start."""
        if self.at + nbytes > len(self.buffer):
            if self.position + nbytes > self.size:
                raise InputError(
                    self.path,
                    f"binary PLY is truncated: {what} ends at byte {self.position + nbytes}, the "
                    f"file has {self.size}",
                )
            with open_binary(self.path) as fh:
                fh.seek(self.position)
                self.buffer, self.at = fh.read(max(nbytes, 1 << 20)), 0
        start = self.at
        self.at += nbytes
        self.position += nbytes
        return start

    def record(self, element: PlyElement, index: int, order: str) -> list[int]:
        """Read record ``index`` of ``element``; returns the lengths of its lists."""
        lengths = []
        for prop in element.properties:
            what = f"{element.name[:20]} {index}"
            if prop.count_type is None:
                self.take(PLY_TYPES[prop.type], what)
                continue
            start = self.take(PLY_TYPES[prop.count_type], what)
            length = struct.unpack_from(order + _STRUCT_TYPES[prop.count_type], self.buffer, start)[
                0
            ]
            check_list_length(self.path, element, prop, length, index)
            start = self.take(length * PLY_TYPES[prop.type], what)
            if is_face_list(element, prop):
                indices = struct.unpack_from(
                    f"{order}{length}{_STRUCT_TYPES[prop.type]}", self.buffer, start
                )
                check_indices(self.path, indices, self.vertices, index)
            lengths.append(length)
        return lengths


_STRUCT_TYPES = {
    "char": "b",
    "int8": "b",
    "uchar": "B",
    "uint8": "B",
    "short": "h",
    "int16": "h",
    "ushort": "H",
    "uint16": "H",
    "int": "i",
    "int32": "i",
    "uint": "I",
    "uint32": "I",
    "float": "f",
    "float32": "f",
    "double": "d",
    "float64": "d",
}
