"""What a scan file declares, checked before Open3D reads it (PLY, STL, PCD, OBJ and XYZ text).

Open3D (and RPly inside it) trusts a file's header: a PLY claiming 2e9 vertices makes it
allocate 48 GB, and a truncated or header-only file comes back with its missing points filled
from uninitialised memory. So every scan is checked here first, from the public format
definitions, without decoding its data:

* **PLY** (Greg Turk's format): the header (``ply``, ``format ascii|binary_little_endian|
  binary_big_endian 1.0``, ``element NAME COUNT``, ``property TYPE NAME``, ``property list CTYPE
  ITYPE NAME``, ``end_header``; at most :data:`MAX_HEADER_BYTES`) is parsed; counts above
  :data:`lfsynth.core.limits.MAX_SCAN_POINTS` are refused; a binary file must hold at least the bytes
  its records need (a list: its length, plus 3 indices for a face), an ASCII file one line of
  numbers per record. The lists are walked (with numpy where all have one length): a face
  must list 3 or more vertex indices, all in range, and Open3D's vertex properties (x y z,
  nx ny nz, red green blue) must come in that order, since Open3D crashes or writes past its
  arrays otherwise.
* **STL**: binary is an 80-byte header, a uint32 triangle count and exactly 50 bytes per
  triangle; a file that does not have that size and starts with ``solid`` is ASCII STL, whose
  lines must be ``solid``/``facet normal``/``outer loop``/``vertex``/``endloop``/``endfacet``/
  ``endsolid`` with 3 vertices per facet.
* **PCD** (PCL's format): the header (``FIELDS``, ``SIZE``, ``TYPE``, ``COUNT``, ``WIDTH``,
  ``HEIGHT``, ``POINTS``, ``DATA ascii|binary|binary_compressed``) is parsed; the point count is
  bounded, binary data must hold ``POINTS`` records, compressed data must declare exactly that
  many bytes uncompressed, ASCII data must be ``POINTS`` lines of numbers; normals must be all
  three fields or none (Open3D crashes on two).
* **XYZ / PTS / OBJ** declare no counts: their lines are checked to be numbers (``v``/``f``
  statements for OBJ), and the points they hold bounded by the limit.

Every problem is an :class:`lfsynth.core.errors.InputError` naming the file, in one line.
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError

#: Longest PLY or PCD header read (bytes).
MAX_HEADER_BYTES = 65536
#: Longest line of a text scan (bytes); longer lines are refused, so a chunk stays bounded.
MAX_LINE_BYTES = 65536
#: Bytes read at a time when the lines of a text scan are checked.
CHUNK_BYTES = 1 << 22
#: Most values one PCD point may have (the sum of its fields' COUNTs).
MAX_PCD_VALUES = 4096

#: PLY scalar types and their sizes (bytes), both spellings of the specification.
PLY_TYPES = {
    "char": 1,
    "uchar": 1,
    "int8": 1,
    "uint8": 1,
    "short": 2,
    "ushort": 2,
    "int16": 2,
    "uint16": 2,
    "int": 4,
    "uint": 4,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "float32": 4,
    "double": 8,
    "float64": 8,
}
PLY_INTEGER_TYPES = {name for name in PLY_TYPES if "float" not in name and name != "double"}
PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")
#: The list property of a face element that holds its vertex indices (at least 3 of them).
FACE_INDEX_LISTS = ("vertex_indices", "vertex_index")

# One number as C's strtod/sscanf read it (nan and inf too: the reader refuses them later,
# naming them as non-finite coordinates).
# Atomic and possessive, so a long run of digits cannot make the line patterns backtrack.
_NUM = rb"(?>[-+]?(?:\d++(?:\.\d*+)?+|\.\d++)(?:[eE][-+]?\d++)?+|[-+]?(?i:nan|inf(?:inity)?))"
_NUMS = rb"[ \t]*+" + _NUM + rb"(?:[ \t]++" + _NUM + rb")*+[ \t]*+"
_BLANK = rb"[ \t]*+"
_COMMENT = rb"[ \t]*+#.*"
_ANY_LINE = re.compile(rb"^[ \t]*\S", re.M)


# ----- text lines --------------------------------------------------------------------------
class LinePattern:
    """A pattern every line of a text part must match: ``good`` (bytes regex of one line without
    its line end) and ``what`` a line should be, for messages (``"3 numbers (x y z)"``)."""

    def __init__(self, good: bytes, what: str):
        self.what = what
        self.whole = re.compile(rb"(?:(?:" + good + rb")\r?\n)*+(?:(?:" + good + rb")\r?)?+")
        self.bad = re.compile(rb"^(?!(?:" + good + rb")\r?$).*$", re.M)

    def check(self, path: str, chunk: bytes, line_no: int) -> None:
        """InputError naming the first line of ``chunk`` (whose first line is ``line_no``)
        that does not match."""
        if self.whole.fullmatch(chunk):
            return
        found = self.bad.search(chunk)
        if found:
            number = line_no + chunk.count(b"\n", 0, found.start())
            raise InputError(path, f"line {number} is not {self.what}: {_excerpt(found.group())}")


def scan_lines(
    path: str,
    offset: int,
    pattern: LinePattern,
    count: re.Pattern | None = None,
    first_line: int = 1,
) -> int:
    """Check that every line of ``path`` from byte ``offset`` on matches ``pattern``, chunk by
    chunk; returns how many lines ``count`` (a MULTILINE regex) matches, or without it how
    many lines are not blank.

    Raises:
        InputError: the first line that does not match (its number and start), or a line
            longer than :data:`MAX_LINE_BYTES`.
    """
    lines, line_no = 0, first_line
    for chunk in _line_chunks(path, offset, first_line):
        pattern.check(path, chunk, line_no)
        lines += nonblank_lines(chunk) if count is None else len(count.findall(chunk))
        line_no += chunk.count(b"\n")
    return lines


_BLANK_LINE = re.compile(rb"(?:^|\n)[ \t\r]*(?:\n|$)")


def nonblank_lines(chunk: bytes) -> int:
    """Lines of ``chunk`` that hold something other than spaces."""
    if _BLANK_LINE.search(chunk):
        return len(_ANY_LINE.findall(chunk))
    return chunk.count(b"\n") + (not chunk.endswith(b"\n"))


def _line_chunks(path: str, offset: int, first_line: int):
    """The bytes of ``path`` from ``offset`` in pieces that end at a line end (the last piece
    at the end of the file), each at most about :data:`CHUNK_BYTES` + :data:`MAX_LINE_BYTES`."""
    line_no = first_line
    with _open(path) as fh:
        fh.seek(offset)
        rest = b""
        while True:
            block = fh.read(CHUNK_BYTES)
            if not block:
                break
            data = rest + block
            cut = data.rfind(b"\n") + 1
            rest = data[cut:]
            if len(rest) > MAX_LINE_BYTES:
                number = line_no + data.count(b"\n", 0, cut)
                raise InputError(
                    path,
                    f"line {number} is longer than {MAX_LINE_BYTES} bytes (a text scan expected)",
                )
            if cut:
                line_no += data.count(b"\n", 0, cut)
                yield data[:cut]
        if rest:
            yield rest


def _excerpt(line: bytes, size: int = 40) -> str:
    """A line for a message: printable, one line, at most ``size`` characters."""
    text = line.rstrip(b"\r").decode("latin-1")
    return repr(text[:size] + ("..." if len(text) > size else ""))


def _open(path: str):
    try:
        return open(path, "rb")
    except OSError as exc:
        raise InputError(path, f"cannot read the file ({exc.strerror or exc})") from None


def _size(path: str) -> int:
    try:
        return os.path.getsize(path)
    except OSError as exc:
        raise InputError(path, f"cannot read the file ({exc.strerror or exc})") from None


def _head(path: str, size: int) -> bytes:
    with _open(path) as fh:
        try:
            return fh.read(size)
        except OSError as exc:
            raise InputError(path, f"cannot read the file ({exc.strerror or exc})") from None


def _line_end(head: bytes, offset: int) -> int:
    """Where the header line starting at ``offset`` ends (its newline, or the end of a file
    shorter than :data:`MAX_HEADER_BYTES`); -1 past the header limit or the end of the file."""
    end = head.find(b"\n", offset)
    if end < 0 and offset < len(head) <= MAX_HEADER_BYTES:
        end = len(head)
    return end if end < MAX_HEADER_BYTES else -1


def _count_int(path: str, text: str, what: str) -> int:
    """A non-negative decimal integer from a header, or InputError naming ``what``."""
    if not re.fullmatch(r"\+?\d{1,30}", text):
        raise InputError(path, f"{what} {text[:20]!r} is not a non-negative integer")
    return int(text)


def check_points(path: str, points: int, what: str = "points") -> None:
    """InputError when a declared number of points exceeds :data:`lfsynth.core.limits.MAX_SCAN_POINTS`."""
    if points > limits.MAX_SCAN_POINTS:
        raise InputError(
            path, f"declares {points} {what}, more than the limit of {limits.MAX_SCAN_POINTS}"
        )


# ----- PLY ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlyProperty:
    """One property: ``name``, scalar ``type`` (a :data:`PLY_TYPES` key) and, for a list, the
    type of its length ``count_type`` (None for a scalar)."""

    name: str
    type: str
    count_type: str | None = None


@dataclass(frozen=True)
class PlyElement:
    """One element: ``name``, ``count`` records, ``properties`` in file order."""

    name: str
    count: int
    properties: tuple[PlyProperty, ...]

    def min_record_bytes(self) -> int:
        """The fewest bytes one binary record holds: its scalars, and per list its length plus
        3 indices for a face's vertex list (nothing more for other lists)."""
        nbytes = 0
        for prop in self.properties:
            if prop.count_type is None:
                nbytes += PLY_TYPES[prop.type]
            else:
                nbytes += PLY_TYPES[prop.count_type] + (
                    3 * PLY_TYPES[prop.type] if _is_face_list(self, prop) else 0
                )
        return nbytes

    @property
    def has_lists(self) -> bool:
        return any(p.count_type is not None for p in self.properties)


@dataclass(frozen=True)
class PlyHeader:
    """A parsed PLY header: ``format`` (a :data:`PLY_FORMATS` entry), ``elements`` in file
    order, ``data_offset`` (bytes of header), ``lines`` (lines of header)."""

    format: str
    elements: tuple[PlyElement, ...]
    data_offset: int
    lines: int

    def count(self, name: str) -> int:
        """Records of the element ``name`` (0 when there is none)."""
        return sum(e.count for e in self.elements if e.name == name)

    @property
    def vertices(self) -> int:
        return self.count("vertex")

    @property
    def faces(self) -> int:
        return self.count("face")


def read_ply_header(path: str) -> PlyHeader:
    """Parse the header of the PLY file ``path`` (at most :data:`MAX_HEADER_BYTES`).

    Raises:
        InputError: not a PLY file, an unknown format, type or keyword, a malformed line, no
            ``end_header`` within the limit, no vertex element with x, y, z.
    """
    head = _head(path, MAX_HEADER_BYTES + 1)
    if not re.match(rb"ply\r?\n", head):
        raise InputError(path, "not a PLY file (it does not start with a 'ply' line)")
    offset, fmt, elements, number = 0, None, [], 0
    while True:
        end = _line_end(head, offset)
        if end < 0:
            raise InputError(
                path,
                f"PLY header has no end_header line in its first {MAX_HEADER_BYTES // 1024} KB (truncated or not a PLY file)",
            )
        line, offset, number = head[offset:end].decode("latin-1"), end + 1, number + 1
        words = line.split()
        if number == 1 or not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header" and len(words) == 1:
            break
        if words[0] == "format":
            fmt = _ply_format(path, words, number)
        elif words[0] == "element":
            elements.append(_ply_element(path, words, number))
        elif words[0] == "property":
            if not elements:
                raise InputError(path, f"PLY header line {number}: a property before any element")
            last = elements[-1]
            elements[-1] = PlyElement(
                last.name, last.count, last.properties + (_ply_property(path, words, number),)
            )
        else:
            raise InputError(
                path,
                f"PLY header line {number}: unknown keyword {words[0][:20]!r} (format, element, property, comment, end_header expected)",
            )
    if fmt is None:
        raise InputError(
            path,
            "PLY header has no format line (ascii, binary_little_endian or binary_big_endian expected)",
        )
    header = PlyHeader(fmt, tuple(elements), offset, number)
    _check_ply_elements(path, header)
    return header


def _ply_format(path: str, words: list[str], number: int) -> str:
    if len(words) != 3 or words[1] not in PLY_FORMATS:
        raise InputError(
            path,
            f"PLY header line {number}: format {' '.join(words[1:])[:40]!r} ({', '.join(PLY_FORMATS)} expected)",
        )
    if words[2] not in ("1.0", "1"):
        raise InputError(
            path, f"PLY header line {number}: version {words[2][:20]!r} (1.0 expected)"
        )
    return words[1]


def _ply_element(path: str, words: list[str], number: int) -> PlyElement:
    if len(words) != 3:
        raise InputError(
            path,
            f"PLY header line {number}: malformed element line ('element NAME COUNT' expected)",
        )
    return PlyElement(
        words[1],
        _count_int(path, words[2], f"PLY header line {number}: element {words[1][:20]!r} count"),
        (),
    )


def _ply_property(path: str, words: list[str], number: int) -> PlyProperty:
    if len(words) == 3 and words[1] in PLY_TYPES:
        return PlyProperty(words[2], words[1])
    if (
        len(words) == 5
        and words[1] == "list"
        and words[2] in PLY_INTEGER_TYPES
        and words[3] in PLY_TYPES
    ):
        return PlyProperty(words[4], words[3], words[2])
    raise InputError(
        path,
        f"PLY header line {number}: malformed property {' '.join(words[1:])[:40]!r} "
        "('property TYPE NAME' or 'property list INTTYPE TYPE NAME' with PLY types expected)",
    )


#: Vertex properties Open3D reads, in threes it fills one array from (in this order).
VERTEX_TRIPLES = {
    "points": ("x", "y", "z"),
    "normals": ("nx", "ny", "nz"),
    "colors": ("red", "green", "blue"),
}


def _check_ply_elements(path: str, header: PlyHeader) -> None:
    """Bounded counts, properties for every non-empty element, one vertex element with x, y, z
    and Open3D's other vertex properties as scalars in their order, a face index list.

    Open3D fills a point's x, y, z (nx, ny, nz; red, green, blue) in file order and moves to
    the next point after the third: out of order it writes past its arrays, so that is refused.
    """
    names = [e.name for e in header.elements]
    for element in header.elements:
        if names.count(element.name) > 1:
            raise InputError(path, f"PLY header declares the element {element.name[:20]!r} twice")
        if element.count and not element.properties:
            raise InputError(
                path,
                f"PLY element {element.name[:20]!r} has {element.count} records but no properties",
            )
        limit = limits.MAX_SCAN_POINTS if element.name == "vertex" else 2 * limits.MAX_SCAN_POINTS
        if element.count > limit:
            raise InputError(
                path,
                f"PLY declares {element.count} {element.name[:20]} records, more than the limit of {limit}",
            )
    if "vertex" not in names:
        raise InputError(path, "PLY header declares no vertex element")
    _check_vertex_properties(path, header.elements[names.index("vertex")])
    if "face" in names:
        face = header.elements[names.index("face")]
        index = {p.name: p for p in face.properties}
        prop = index.get("vertex_indices", index.get("vertex_index"))
        if face.count and (prop is None or prop.count_type is None):
            raise InputError(
                path,
                "PLY face element has no 'vertex_indices' list ('property list uchar int vertex_indices' expected)",
            )


def _check_vertex_properties(path: str, vertex: PlyElement) -> None:
    order = [p.name for p in vertex.properties]
    read = {name for triple in VERTEX_TRIPLES.values() for name in triple}
    for prop in vertex.properties:
        if prop.name in read and (prop.count_type is not None or order.count(prop.name) > 1):
            raise InputError(
                path,
                f"PLY vertex property {prop.name!r} is a list or declared twice (one scalar property expected)",
            )
    missing = [c for c in "xyz" if c not in order]
    if missing:
        raise InputError(
            path, f"PLY vertex element lacks the property {', '.join(missing)} (x, y, z expected)"
        )
    for triple in VERTEX_TRIPLES.values():
        present = [name for name in triple if name in order]
        if sorted(present, key=order.index) != present:
            raise InputError(
                path,
                f"PLY vertex properties {', '.join(present)} are out of order (declared as {' '.join(n for n in order if n in triple)}; {' '.join(triple)} expected)",
            )


def vertex_attributes(header: PlyHeader) -> frozenset[str]:
    """Which of ``normals`` and ``colors`` the vertices of ``header`` have all three
    properties of (Open3D fills the others from uninitialised memory)."""
    vertex = next(e for e in header.elements if e.name == "vertex")
    names = {p.name for p in vertex.properties}
    return frozenset(
        k for k, triple in VERTEX_TRIPLES.items() if k != "points" and set(triple) <= names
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
    have = _size(path) - header.data_offset
    need = sum(e.count * e.min_record_bytes() for e in header.elements)
    if have < need:
        raise InputError(
            path,
            f"binary PLY is truncated: {have} bytes after the header ({_records(header)} need at least {need})",
        )
    _check_ply_binary(path, header)
    return header


def _is_face_list(element: PlyElement, prop: PlyProperty) -> bool:
    """True for the list of vertex indices of a face."""
    return element.name == "face" and prop.name in FACE_INDEX_LISTS and prop.count_type is not None


def _check_list_length(
    path: str, element: PlyElement, prop: PlyProperty, length: int, index: int, where: str = ""
) -> None:
    """InputError for a negative list length, or fewer than 3 indices of a face."""
    minimum = 3 if _is_face_list(element, prop) else 0
    if length < minimum:
        raise InputError(
            path,
            f"{element.name[:20]} {index}{where} has a '{prop.name[:20]}' list of {length} (at least {minimum} expected)",
        )


def _check_indices(path: str, indices, vertices: int, index: int, where: str = "") -> None:
    """InputError unless the vertex ``indices`` of face ``index`` lie in [0, vertices)."""
    for i in indices:
        if not 0 <= i < vertices or i != int(i):
            raise InputError(
                path,
                f"face {index}{where} refers to vertex {i} (indices 0 to {vertices - 1} of the {vertices} vertices expected)",
            )


# ASCII PLY: the records of each element, one line each, in file order.
_NUMBER_LINES = LinePattern(
    rb"(?:" + _NUMS + rb"|" + _BLANK + rb")", "numbers (an ASCII PLY record)"
)
_INT = rb"[-+]?+\d++"


def _check_ply_ascii(path: str, header: PlyHeader) -> None:
    """One line per record, every line a record of its element (lists as long as they say,
    face indices in range); chunks of records alike are checked as a whole."""
    ends = [sum(e.count for e in header.elements[: i + 1]) for i in range(len(header.elements))]
    record, line_no = 0, header.lines + 1
    for chunk in _line_chunks(path, header.data_offset, line_no):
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
            f"ASCII PLY has {record} data line(s) ({_records(header)} expected, one line each)",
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
            if _is_face_list(element, prop) and lengths[-1] < 3:
                return False
            at += lengths[-1]
        at += 1
    line = rb"[ \t]*+" + rb"[ \t]++".join(_record_parts(element, lengths)) + rb"[ \t]*+"
    if not re.fullmatch(
        rb"(?:(?:" + line + rb"|[ \t]*+)\r?\n)*+(?:(?:" + line + rb"|[ \t]*+)\r?)?+", chunk
    ):
        return False
    if not any(_is_face_list(element, p) for p in element.properties):
        return True
    values = np.fromstring(chunk, sep=" ").reshape(-1, at)  # the lines are numbers: no parse errors
    column, lists = 0, iter(lengths)
    for prop in element.properties:
        length = 0 if prop.count_type is None else next(lists)
        if _is_face_list(element, prop):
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
            parts.append(_NUM)
            continue
        length = next(lists)
        parts.append(rb"\+?+0*+" + str(length).encode() if length else rb"\+?+0++")
        parts.extend([_INT if _is_face_list(element, prop) else _NUM] * length)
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
                f"line {line_no}: {element.name[:20]} {index} lacks the integer length of its '{prop.name[:20]}' list",
            )
        length = int(words[at])
        _check_list_length(path, element, prop, length, index, f" (line {line_no})")
        if _is_face_list(element, prop):
            items = words[at + 1 : at + 1 + length]
            if not all(re.fullmatch(_INT, w) for w in items):
                raise InputError(
                    path, f"line {line_no}: face {index} has vertex indices that are not integers"
                )
            _check_indices(path, [int(w) for w in items], vertices, index, f" (line {line_no})")
        at += 1 + length
    if at != len(words):
        raise InputError(
            path,
            f"line {line_no} holds {len(words)} numbers ({element.name[:20]} {index}: {at} expected)",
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
    size, offset = _size(path), header.data_offset
    for element in header.elements:
        if element.has_lists and element.count:
            offset = _walk_list_element(path, element, offset, size, order, header.vertices)
        else:
            offset += element.count * element.min_record_bytes()
    if offset > size:
        raise InputError(
            path,
            f"binary PLY is truncated: {size - header.data_offset} bytes after the header ({offset - header.data_offset} expected)",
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
    faces = [f"p{i}" for i, p in enumerate(element.properties) if _is_face_list(element, p)]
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
                _check_indices(path, indices[k].tolist(), vertices, start + k)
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
                    f"binary PLY is truncated: {what} ends at byte {self.position + nbytes}, the file has {self.size}",
                )
            with _open(self.path) as fh:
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
            _check_list_length(self.path, element, prop, length, index)
            start = self.take(length * PLY_TYPES[prop.type], what)
            if _is_face_list(element, prop):
                indices = struct.unpack_from(
                    f"{order}{length}{_STRUCT_TYPES[prop.type]}", self.buffer, start
                )
                _check_indices(self.path, indices, self.vertices, index)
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


def _records(header: PlyHeader) -> str:
    return " + ".join(f"{e.count} {e.name[:20]}" for e in header.elements) + " records"


# ----- STL ---------------------------------------------------------------------------------
_STL_LINE = (
    rb"[ \t]*(?i:solid|endsolid)(?:[ \t].*)?"
    rb"|[ \t]*(?i:facet[ \t]+normal)[ \t]+"
    + _NUM
    + rb"[ \t]+"
    + _NUM
    + rb"[ \t]+"
    + _NUM
    + rb"[ \t]*"
    rb"|[ \t]*(?i:vertex)[ \t]+" + _NUM + rb"[ \t]+" + _NUM + rb"[ \t]+" + _NUM + rb"[ \t]*"
    rb"|[ \t]*(?i:outer[ \t]+loop|endloop|endfacet)[ \t]*"
    rb"|" + _BLANK
)
_STL_FACET = re.compile(rb"^[ \t]*(?i:facet)[ \t]", re.M)
_STL_VERTEX = re.compile(rb"^[ \t]*(?i:vertex)[ \t]", re.M)
_STL_LINES = LinePattern(
    _STL_LINE,
    "an ASCII STL line (solid, facet normal N N N, outer loop, vertex X Y Z, endloop, endfacet, endsolid)",
)


def check_stl(path: str) -> int:
    """The number of triangles the STL file ``path`` holds, binary or ASCII.

    Binary when the file is exactly ``84 + 50 × count`` bytes (its header may start with
    ``solid`` too); ASCII when it is not, starts with ``solid`` and has a ``facet`` in its
    first KB (or is shorter than a binary header).

    Raises:
        InputError: a binary STL of the wrong size, a malformed ASCII STL, too many triangles.
    """
    size = _size(path)
    head = _head(path, 84)
    declared = struct.unpack("<I", head[80:84])[0] if len(head) == 84 else None
    if declared is not None and size == 84 + 50 * declared:
        check_points(path, 3 * declared, "triangle corners")
        return declared
    if head.lstrip()[:5].lower() == b"solid" and (
        declared is None or b"facet" in _head(path, 1024).lower()
    ):
        return _check_stl_ascii(path)
    if declared is None:
        raise InputError(
            path,
            f"binary STL of {size} bytes is shorter than its 84-byte header (80 bytes and a uint32 triangle count expected)",
        )
    raise InputError(
        path,
        f"binary STL of {size} bytes declares {declared} triangles (84 + 50 x {declared} = {84 + 50 * declared} bytes expected)",
    )


def _check_stl_ascii(path: str) -> int:
    facets = vertices = 0
    line_no = 1
    for chunk in _line_chunks(path, 0, 1):
        _STL_LINES.check(path, chunk, line_no)
        facets += len(_STL_FACET.findall(chunk))
        vertices += len(_STL_VERTEX.findall(chunk))
        line_no += chunk.count(b"\n")
    if vertices != 3 * facets:
        raise InputError(
            path,
            f"ASCII STL has {vertices} vertex lines for {facets} facets (3 per facet expected)",
        )
    check_points(path, vertices, "triangle corners")
    return facets


# ----- PCD ---------------------------------------------------------------------------------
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
    head = _head(path, MAX_HEADER_BYTES + 1)
    keys, offset, number = {}, 0, 0
    while "DATA" not in keys:
        end = _line_end(head, offset)
        if end < 0:
            raise InputError(
                path,
                f"PCD header has no DATA line in its first {MAX_HEADER_BYTES // 1024} KB (truncated or not a PCD file)",
            )
        words, offset, number = head[offset:end].decode("latin-1").split(), end + 1, number + 1
        if not words or words[0].startswith("#"):
            continue
        if words[0] not in _PCD_KEYS:
            raise InputError(
                path,
                f"PCD header line {number}: unknown keyword {words[0][:20]!r} ({', '.join(_PCD_KEYS)} expected)",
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
    sizes = tuple(_count_int(path, s, "PCD SIZE") for s in keys["SIZE"])
    types = tuple(keys["TYPE"])
    counts = tuple(_count_int(path, c, "PCD COUNT") for c in keys.get("COUNT", ["1"] * n))
    for field, size, kind, count in zip(fields, sizes, types, counts):
        if (
            kind not in ("I", "U", "F")
            or size not in ((4, 8) if kind == "F" else (1, 2, 4, 8))
            or count < 1
        ):
            raise InputError(
                path,
                f"PCD field {field[:20]!r}: TYPE {kind[:4]!r} SIZE {size} COUNT {count} (TYPE I/U with SIZE 1, 2, 4, 8 or F with 4, 8; COUNT >= 1 expected)",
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
            f"PCD declares POINTS {points} (WIDTH x HEIGHT = {width} x {height} = {width * height} expected)",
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
            f"PCD has the field(s) {', '.join(normals)} (normal_x, normal_y, normal_z all or none expected)",
        )
    for field, size, count in zip(fields, sizes, counts):
        if field in ("x", "y", "z", "normal_x", "normal_y", "normal_z") and count != 1:
            raise InputError(path, f"PCD field {field!r} has COUNT {count} (1 expected)")
        if field in ("rgb", "rgba") and (size, count) != (4, 1):
            raise InputError(
                path,
                f"PCD field {field!r} has SIZE {size} COUNT {count} (a colour packed in SIZE 4 COUNT 1 expected)",
            )


def _pcd_number(path: str, keys: dict, key: str) -> int:
    default = {"HEIGHT": ["1"]}.get(key)
    if key == "POINTS" and "POINTS" not in keys and "WIDTH" in keys:
        default = [str(_pcd_number(path, keys, "WIDTH") * _pcd_number(path, keys, "HEIGHT"))]
    words = keys.get(key, default)
    if not words or len(words) != 1:
        raise InputError(path, f"PCD header needs one {key} value")
    return _count_int(path, words[0], f"PCD {key}")


def check_pcd(path: str) -> PcdHeader:
    """The header of the PCD file ``path`` once its data is known to hold ``POINTS`` points.

    Raises:
        InputError: see :func:`read_pcd_header`; truncated binary data, compressed data of
            another uncompressed size, ASCII data that is not ``POINTS`` lines of numbers.
    """
    header = read_pcd_header(path)
    have = _size(path) - header.data_offset
    need = header.points * header.record_bytes
    if header.data == "binary" and have < need:
        raise InputError(
            path,
            f"binary PCD is truncated: {have} bytes after the header ({header.points} points x {header.record_bytes} bytes = {need} expected)",
        )
    if header.data == "binary_compressed":
        _check_pcd_compressed(path, header, have, need)
    if header.data == "ascii":
        pattern = LinePattern(
            _columns_pattern(header.values, exact=True) + rb"|" + _BLANK,
            f"{header.values} numbers (an ASCII PCD point of {' '.join(header.fields)[:40]})",
        )
        lines = scan_lines(path, header.data_offset, pattern, None, header.lines + 1)
        if lines != header.points:
            raise InputError(
                path, f"ASCII PCD has {lines} line(s) of points (POINTS {header.points} expected)"
            )
    return header


def _check_pcd_compressed(path: str, header: PcdHeader, have: int, need: int) -> None:
    with _open(path) as fh:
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
            f"binary_compressed PCD declares {uncompressed} bytes uncompressed ({header.points} points x {header.record_bytes} bytes = {need} expected)",
        )
    if compressed > have - 8:
        raise InputError(
            path,
            f"binary_compressed PCD is truncated: {have - 8} bytes of compressed data ({compressed} declared)",
        )


# ----- XYZ / PTS / OBJ text ----------------------------------------------------------------
#: Numbers per line Open3D reads for each text point-cloud suffix (x y z, then normals or RGB).
TEXT_COLUMNS = {".xyz": 3, ".xyzn": 6, ".xyzrgb": 6, ".pts": 3}
_TWO_TOKENS = re.compile(rb"^[ \t]*[^\s#]\S*[ \t]+\S", re.M)
_DATA_LINE = re.compile(rb"^[ \t]*[^\s#]", re.M)


def check_text_cloud(path: str, suffix: str) -> int:
    """The number of points of the text point cloud ``path`` (``.xyz``, ``.xyzn``, ``.xyzrgb``,
    ``.pts``): its lines of at least :data:`TEXT_COLUMNS` numbers. Blank and ``#`` lines are
    skipped, and in ``.pts`` a line of one integer (a point count before a block of points).

    Raises:
        InputError: any other line (garbage, too few numbers, binary data), too many points.
    """
    columns = TEXT_COLUMNS[suffix]
    good = _columns_pattern(columns) + rb"|" + _COMMENT + rb"|" + _BLANK
    if suffix == ".pts":
        good += rb"|[ \t]*+\+?\d++[ \t]*+"
    names = "x y z" + {6: (" r g b" if suffix == ".xyzrgb" else " nx ny nz")}.get(columns, "")
    pattern = LinePattern(good, f"{columns} or more numbers ({names} ...)")
    points = scan_lines(path, 0, pattern, _TWO_TOKENS if suffix == ".pts" else _DATA_LINE)
    check_points(path, points)
    return points


def _columns_pattern(columns: int, exact: bool = False) -> bytes:
    """Pattern of a line of at least (``exact``: exactly) ``columns`` numbers."""
    repeat = str(columns - 1).encode() + (b"" if exact else b",")
    return rb"[ \t]*+" + _NUM + rb"(?:[ \t]++" + _NUM + rb"){" + repeat + rb"}+[ \t]*+"


_OBJ_REF = rb"-?\d+(?:/-?\d*(?:/-?\d+)?)?"
_OBJ_LINE = (
    rb"[ \t]*v[ \t]+" + _NUM + rb"(?:[ \t]+(?:" + _NUM + rb")){2,6}[ \t]*(?:#.*)?"
    rb"|[ \t]*f(?:[ \t]+" + _OBJ_REF + rb"){3,}[ \t]*(?:#.*)?"
    rb"|[ \t]*(?![vf][ \t])(?!v\r?$|f\r?$).*"
)
_OBJ_VERTEX = re.compile(rb"^[ \t]*v[ \t]", re.M)
_OBJ_LINES = LinePattern(_OBJ_LINE, "an OBJ statement ('v X Y Z' or 'f I J K ...' expected)")


def check_obj(path: str) -> int:
    """The number of ``v`` (vertex) lines of the OBJ file ``path``: every ``v`` line must be 3
    coordinates (optionally a weight or an RGB colour), every ``f`` line 3 or more vertex
    references (``i``, ``i/t``, ``i//n``, ``i/t/n``); other statements are left to the reader.

    Raises:
        InputError: a malformed ``v`` or ``f`` line, more vertices than the limit.
    """
    vertices = scan_lines(path, 0, _OBJ_LINES, _OBJ_VERTEX)
    check_points(path, vertices, "vertices")
    check_obj_references(path)
    return vertices


_OBJ_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]+)", re.M)
_MTL_MAP = re.compile(
    rb"^[ \t]*(?:map_\w+|bump|disp|decal|refl)[ \t]+(?:-\w+(?:[ \t]+[-+.\w]+)*?[ \t]+)*?([^\s]+)[ \t]*\r?$",
    re.M,
)


def check_obj_references(path: str) -> None:
    """Refuse an OBJ whose ``mtllib`` material files, or the textures they name, lie outside
    the OBJ's own folder (absolute paths, ``..``): the mesh reader would open them.

    Raises:
        InputError: naming the reference that leaves the folder.
    """
    folder = os.path.realpath(os.path.dirname(os.path.abspath(path)))

    def inside(name: bytes, where: str) -> str:
        text = name.decode("utf-8", "replace").strip()
        target = os.path.realpath(os.path.join(folder, text))
        if os.path.commonpath([target, folder]) != folder:
            raise InputError(
                path,
                f"{where} names {text[:80]!r} outside the scan's folder; lfsynth reads no file a scan points to outside its folder",
            )
        return target

    for chunk in _line_chunks(path, 0, 1):
        for match in _OBJ_MTLLIB.finditer(chunk):
            for name in match.group(1).split():
                mtl = inside(name, "mtllib")
                if os.path.isfile(mtl) and os.path.getsize(mtl) <= MAX_LINE_BYTES * 64:
                    with open(mtl, "rb") as fh:
                        for texture in _MTL_MAP.finditer(fh.read()):
                            inside(texture.group(1), f"material file {os.path.basename(mtl)}")


# ----- declared records against the bytes that hold them -----------------------------------
def check_fits(
    path: str, records: int, record_bits: int, have_bytes: int, what: str, where: str
) -> None:
    """InputError when ``records`` records (points) of at least ``record_bits`` bits each cannot
    fit in the ``have_bytes`` bytes of ``where`` (e.g. "file", "file's cartesianX data"):
    a count a file declares is bounded by what the file holds before anything is allocated."""
    if records * record_bits > 8 * have_bytes:
        raise InputError(
            path,
            f"{what} declares {records} points, more than the {where} ({limits.byte_text(have_bytes)}) can hold "
            f"at {record_bits} bits or more each",
        )


# ----- E57 (ASTM E2807) --------------------------------------------------------------------
#: An E57 file is pages of 1024 bytes, each 1020 bytes of data and a CRC-32C; offsets in the
#: file are physical (counting the CRCs), lengths logical (not counting them).
E57_PAGE_BYTES = 1024
E57_PAGE_DATA = 1020
E57_NAMESPACE = "http://www.astm.org/COMMIT/E57/2010-e57-v1.0"
#: Logical bytes of the XML section fed to the nesting check at a time.
E57_XML_CHUNK = 1 << 20
#: Most packets of one scan's binary section walked (a 300 M-point scan in packets of 64 kB,
#: the most a packet holds, needs about 100 000).
E57_MAX_PACKETS = 1 << 22
_E57_PACKET = struct.Struct("<BBH")  # packet type, flags, logical length - 1
#: The path of a scan's points in the XML section (elements of the E57 namespace).
E57_POINTS_PATH = ("e57Root", "data3D", "vectorChild", "points")


@dataclass(frozen=True)
class E57Points:
    """One ``data3D`` scan's points as the XML section declares them: ``records`` (its
    ``recordCount``) and ``offset``, the physical byte of its binary section (``fileOffset``)."""

    records: int
    offset: int


class _E57Reader:
    """Logical bytes of an E57 file (its pages without their CRCs), read in blocks of
    :data:`E57_XML_CHUNK` so that walking small packets costs no system call each."""

    def __init__(self, path: str, fh):
        self.path, self.fh = path, fh
        size = os.fstat(fh.fileno()).st_size
        self.logical_size = size // E57_PAGE_BYTES * E57_PAGE_DATA + min(
            size % E57_PAGE_BYTES, E57_PAGE_DATA
        )
        self.block_at, self.block = 0, b""

    def logical(self, physical: int, what: str) -> int:
        """The logical offset of the physical byte ``physical`` (InputError on a CRC or past the end)."""
        if physical < 0 or physical % E57_PAGE_BYTES >= E57_PAGE_DATA:
            raise InputError(
                self.path,
                f"E57 {what} offset {physical} points into a page checksum (corrupt file)",
            )
        at = physical // E57_PAGE_BYTES * E57_PAGE_DATA + physical % E57_PAGE_BYTES
        if at > self.logical_size:
            raise InputError(
                self.path, f"E57 {what} offset {physical} lies past the end of the file"
            )
        return at

    def read(self, at: int, size: int, what: str) -> bytes:
        """``size`` logical bytes from logical offset ``at`` (InputError when the file ends first)."""
        if at + size > self.logical_size:
            raise InputError(self.path, f"E57 {what} runs past the end of the file (truncated)")
        if not (self.block_at <= at and at + size <= self.block_at + len(self.block)):
            self.block_at, self.block = (
                at,
                self._load(at, max(size, min(E57_XML_CHUNK, self.logical_size - at))),
            )
        return self.block[at - self.block_at : at - self.block_at + size]

    def _load(self, at: int, size: int) -> bytes:
        """``size`` logical bytes from ``at``: the pages holding them, read at once, less their CRCs."""
        page, inside = divmod(at, E57_PAGE_DATA)
        self.fh.seek(page * E57_PAGE_BYTES)
        raw = self.fh.read(-(-(inside + size) // E57_PAGE_DATA) * E57_PAGE_BYTES)
        data = b"".join(raw[i : i + E57_PAGE_DATA] for i in range(0, len(raw), E57_PAGE_BYTES))[
            inside : inside + size
        ]
        if len(data) < size:
            raise InputError(self.path, "E57 file ends early (truncated while being read)")
        return data


def check_e57_xml(path: str) -> list[E57Points]:
    """lfsynth's own pass over an E57 file before libE57Format parses it: the 48-byte header
    (signature, page size, file length, an XML section inside the file) and the XML section,
    streamed through expat: no DOCTYPE (E57 XML has none, so no entities), elements nested at
    most :data:`lfsynth.core.limits.MAX_NESTING` deep (deeper, libE57Format's parser hangs). Returns
    the points each ``data3D`` scan declares, in file order.

    Raises:
        InputError: not an E57 file, a header or XML section the file cannot hold, XML that is
            not well-formed, too deep or carries a DOCTYPE, a malformed ``recordCount`` or
            ``fileOffset``.
    """
    with _open(path) as fh:
        reader = _E57Reader(path, fh)
        xml_at, xml_size = _e57_header(path, reader)
        return _E57Xml(path).parse(reader, xml_at, xml_size)


def _e57_header(path: str, reader: _E57Reader) -> tuple[int, int]:
    """(logical offset, logical length) of the XML section the E57 header declares."""
    head = reader.fh.read(48)
    if len(head) < 48 or head[:8] != b"ASTM-E57":
        raise InputError(path, "not an E57 file (no ASTM-E57 header)")
    _, major, _, length, xml_offset, xml_size, page = struct.unpack("<8sIIQQQQ", head)
    size = os.fstat(reader.fh.fileno()).st_size
    if page != E57_PAGE_BYTES or major != 1 or length != size:
        raise InputError(
            path,
            f"not a readable E57 file (header: version {major}, page size {page}, length {length} of a {size}-byte file; "
            f"version 1, pages of {E57_PAGE_BYTES} bytes and the file's length expected)",
        )
    xml_at = reader.logical(xml_offset, "XML section")
    if xml_at + xml_size > reader.logical_size:
        raise InputError(
            path, f"E57 XML section of {xml_size} bytes runs past the end of the file (truncated)"
        )
    return xml_at, xml_size


class _Refused(Exception):
    """A problem found by an expat handler: stops the parse at once."""


class _E57Xml:
    """The streaming pass of :func:`check_e57_xml`: the element path, the points found."""

    def __init__(self, path: str):
        self.path, self.stack, self.points = path, [], []

    def parse(self, reader: _E57Reader, at: int, size: int) -> list[E57Points]:
        from xml.parsers import expat

        parser = expat.ParserCreate(namespace_separator=" ")
        parser.StartElementHandler, parser.EndElementHandler = self.start, self.end
        parser.StartDoctypeDeclHandler = self.doctype
        try:
            for offset in range(at, at + size, E57_XML_CHUNK):
                parser.Parse(
                    reader.read(offset, min(E57_XML_CHUNK, at + size - offset), "XML section"),
                    False,
                )
            parser.Parse(b"", True)
        except _Refused as exc:
            raise InputError(self.path, str(exc)) from None
        except expat.ExpatError as exc:
            raise InputError(
                self.path,
                f"E57 XML section is not well-formed XML (line {exc.lineno}: {expat.ErrorString(exc.code)})",
            ) from None
        return self.points

    def start(self, name: str, attrs: dict) -> None:
        uri, _, local = name.rpartition(" ")
        self.stack.append(local if uri == E57_NAMESPACE else name)
        if len(self.stack) > limits.MAX_NESTING:
            raise _Refused(
                f"E57 XML section nests elements deeper than {limits.MAX_NESTING} levels"
            )
        if tuple(self.stack) == E57_POINTS_PATH and attrs.get("type") == "CompressedVector":
            where = f"E57 scan {len(self.points)}'s points"
            self.points.append(
                E57Points(
                    _count_int(self.path, attrs.get("recordCount", ""), f"{where} recordCount"),
                    _count_int(self.path, attrs.get("fileOffset", ""), f"{where} fileOffset"),
                )
            )

    def end(self, name: str) -> None:
        self.stack.pop()

    def doctype(self, *args) -> None:
        raise _Refused("E57 XML section has a DOCTYPE declaration (E57 XML has none)")


def check_e57_records(
    path: str, points: E57Points, fields: list[tuple[str, int]], what: str
) -> None:
    """The records a scan declares against the bytes of its binary section, before any is read:
    each field's bytestream, summed over the section's data packets, must hold ``records ×
    bits`` of that field (``fields``: (name, least bits per record) in prototype order, which
    is the order of the bytestreams; a constant integer takes 0 bits).

    Raises:
        InputError: a count the section cannot hold (:func:`check_fits`), a record of no bits
            (every point would be the same), a corrupt section header or data packet.
    """
    if points.records and not any(bits for _, bits in fields):
        raise InputError(
            path,
            f"{what} declares {points.records} points whose fields take no bits (every point would be the same)",
        )
    with _open(path) as fh:
        reader = _E57Reader(path, fh)
        start = reader.logical(points.offset, f"{what} binary section")
        kind, length, data = struct.unpack(
            "<B7xQQ", reader.read(start, 24, f"{what} binary section header")
        )
        if kind != 1 or length < 32 or start + length > reader.logical_size:
            raise InputError(
                path,
                f"{what}'s binary section (type {kind}, {length} bytes) is not a compressed vector inside the file (corrupt or truncated)",
            )
        check_fits(
            path,
            points.records,
            sum(bits for _, bits in fields),
            length,
            what,
            "file's binary section",
        )
        need = [-(-points.records * bits // 8) for _, bits in fields]
        have = _e57_stream_bytes(
            path, reader, reader.logical(data, f"{what} data"), start + length, need, what
        )
    for (name, bits), count in zip(fields, have):
        check_fits(path, points.records, bits, count, what, f"file's {name} data")


def _e57_stream_bytes(
    path: str, reader: _E57Reader, at: int, end: int, need: list[int], what: str
) -> list[int]:
    """Bytes per bytestream in the data packets from logical ``at`` to ``end``, walked until
    every stream holds its ``need`` (or the section ends); index and empty packets skipped, at
    most :data:`E57_MAX_PACKETS` packets walked."""
    have = [0] * len(need)
    short = sum(n > 0 for n in need)  # streams still short of what they need
    for _ in range(E57_MAX_PACKETS):
        if at >= end or not short:
            return have
        kind, _, size = _E57_PACKET.unpack(reader.read(at, 4, f"{what} data packet"))
        size += 1
        if kind not in (0, 1, 2) or size < 4 or at + size > end:
            raise InputError(
                path,
                f"{what} has a corrupt data packet at logical byte {at} (type {kind}, {size} bytes in a section ending at {end})",
            )
        if kind == 1:
            lengths = _e57_packet_streams(path, reader, at, size, len(need), what)
            have = [h + n for h, n in zip(have, lengths)]
            short = sum(h < n for h, n in zip(have, need))
        at += size
    if at < end and short:
        raise InputError(
            path,
            f"{what}'s binary section has more than {E57_MAX_PACKETS} packets (E57 packets hold up to 64 kB each)",
        )
    return have


def _e57_packet_streams(
    path: str, reader: _E57Reader, at: int, size: int, streams: int, what: str
) -> tuple[int, ...]:
    """The bytestream lengths a data packet of ``size`` bytes at logical ``at`` declares (one per
    field, all inside the packet)."""
    count = struct.unpack("<H", reader.read(at + 4, 2, f"{what} data packet"))[0]
    lengths = struct.unpack(f"<{count}H", reader.read(at + 6, 2 * count, f"{what} data packet"))
    if count != streams or 6 + 2 * count + sum(lengths) > size:
        raise InputError(
            path,
            f"{what} has a corrupt data packet at logical byte {at} ({count} bytestreams of {sum(lengths)} bytes "
            f"in {size} bytes; {streams} fields declared)",
        )
    return lengths
