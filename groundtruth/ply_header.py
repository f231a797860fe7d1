"""The header of a PLY file (Greg Turk's format), parsed and checked: elements, properties,
counts within the limit, Open3D's vertex properties in their order (see :mod:`.scanheaders`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.groundtruth.scan_bytes import (
    MAX_HEADER_BYTES,
    file_head,
    header_count,
    header_line_end,
)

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
                    3 * PLY_TYPES[prop.type] if is_face_list(self, prop) else 0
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
    head = file_head(path, MAX_HEADER_BYTES + 1)
    if not re.match(rb"ply\r?\n", head):
        raise InputError(path, "not a PLY file (it does not start with a 'ply' line)")
    offset, fmt, elements, number = 0, None, [], 0
    while True:
        end = header_line_end(head, offset)
        if end < 0:
            raise InputError(
                path,
                f"PLY header has no end_header line in its first {MAX_HEADER_BYTES // 1024} KB "
                "(truncated or not a PLY file)",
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
                f"PLY header line {number}: unknown keyword {words[0][:20]!r} (format, element, "
                "property, comment, end_header expected)",
            )
    if fmt is None:
        raise InputError(
            path,
            "PLY header has no format line (ascii, binary_little_endian or binary_big_endian "
            "expected)",
        )
    header = PlyHeader(fmt, tuple(elements), offset, number)
    _check_ply_elements(path, header)
    return header


def _ply_format(path: str, words: list[str], number: int) -> str:
    if len(words) != 3 or words[1] not in PLY_FORMATS:
        raise InputError(
            path,
            f"PLY header line {number}: format {' '.join(words[1:])[:40]!r} "
            f"({', '.join(PLY_FORMATS)} expected)",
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
        header_count(path, words[2], f"PLY header line {number}: element {words[1][:20]!r} count"),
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
                f"PLY declares {element.count} {element.name[:20]} records, more than the limit "
                f"of {limit}",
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
                "PLY face element has no 'vertex_indices' list ('property list uchar int "
                "vertex_indices' expected)",
            )


def _check_vertex_properties(path: str, vertex: PlyElement) -> None:
    order = [p.name for p in vertex.properties]
    read = {name for triple in VERTEX_TRIPLES.values() for name in triple}
    for prop in vertex.properties:
        if prop.name in read and (prop.count_type is not None or order.count(prop.name) > 1):
            raise InputError(
                path,
                f"PLY vertex property {prop.name!r} is a list or declared twice (one scalar "
                "property expected)",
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
                f"PLY vertex properties {', '.join(present)} are out of order (declared as "
                f"{' '.join(n for n in order if n in triple)}; {' '.join(triple)} expected)",
            )


def vertex_attributes(header: PlyHeader) -> frozenset[str]:
    """Which of ``normals`` and ``colors`` the vertices of ``header`` have all three
    properties of (Open3D fills the others from uninitialised memory)."""
    vertex = next(e for e in header.elements if e.name == "vertex")
    names = {p.name for p in vertex.properties}
    return frozenset(
        k for k, triple in VERTEX_TRIPLES.items() if k != "points" and set(triple) <= names
    )


def is_face_list(element: PlyElement, prop: PlyProperty) -> bool:
    """True for the list of vertex indices of a face."""
    return element.name == "face" and prop.name in FACE_INDEX_LISTS and prop.count_type is not None


def check_list_length(
    path: str, element: PlyElement, prop: PlyProperty, length: int, index: int, where: str = ""
) -> None:
    """InputError for a negative list length, or fewer than 3 indices of a face."""
    minimum = 3 if is_face_list(element, prop) else 0
    if length < minimum:
        raise InputError(
            path,
            f"{element.name[:20]} {index}{where} has a '{prop.name[:20]}' list of {length} (at "
            f"least {minimum} expected)",
        )


def check_indices(path: str, indices, vertices: int, index: int, where: str = "") -> None:
    """InputError unless the vertex ``indices`` of face ``index`` lie in [0, vertices)."""
    for i in indices:
        if not 0 <= i < vertices or i != int(i):
            raise InputError(
                path,
                f"face {index}{where} refers to vertex {i} (indices 0 to {vertices - 1} of the "
                f"{vertices} vertices expected)",
            )


def records_text(header: PlyHeader) -> str:
    return " + ".join(f"{e.count} {e.name[:20]}" for e in header.elements) + " records"
