"""An STL file, binary or ASCII, against what it declares (see :mod:`.scanheaders`)."""

from __future__ import annotations

import re
import struct

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.scan_bytes import (
    BLANK,
    NUMBER,
    LinePattern,
    check_points,
    file_head,
    file_size,
    line_chunks,
)

_STL_LINE = (
    rb"[ \t]*(?i:solid|endsolid)(?:[ \t].*)?"
    rb"|[ \t]*(?i:facet[ \t]+normal)[ \t]+"
    + NUMBER
    + rb"[ \t]+"
    + NUMBER
    + rb"[ \t]+"
    + NUMBER
    + rb"[ \t]*"
    rb"|[ \t]*(?i:vertex)[ \t]+" + NUMBER + rb"[ \t]+" + NUMBER + rb"[ \t]+" + NUMBER + rb"[ \t]*"
    rb"|[ \t]*(?i:outer[ \t]+loop|endloop|endfacet)[ \t]*"
    rb"|" + BLANK
)
_STL_FACET = re.compile(rb"^[ \t]*(?i:facet)[ \t]", re.M)
_STL_VERTEX = re.compile(rb"^[ \t]*(?i:vertex)[ \t]", re.M)
_STL_LINES = LinePattern(
    _STL_LINE,
    "an ASCII STL line (solid, facet normal N N N, outer loop, vertex X Y Z, endloop, endfacet, "
    "endsolid)",
)


def check_stl(path: str) -> int:
    """The number of triangles the STL file ``path`` holds, binary or ASCII.

    Binary when the file is exactly ``84 + 50 × count`` bytes (its header may start with
    ``solid`` too); ASCII when it is not, starts with ``solid`` and has a ``facet`` in its
    first KB (or is shorter than a binary header).

    Raises:
        InputError: a binary STL of the wrong size, a malformed ASCII STL, too many triangles.
    """
    size = file_size(path)
    head = file_head(path, 84)
    declared = struct.unpack("<I", head[80:84])[0] if len(head) == 84 else None
    if declared is not None and size == 84 + 50 * declared:
        check_points(path, 3 * declared, "triangle corners")
        return declared
    if head.lstrip()[:5].lower() == b"solid" and (
        declared is None or b"facet" in file_head(path, 1024).lower()
    ):
        return _check_stl_ascii(path)
    if declared is None:
        raise InputError(
            path,
            f"binary STL of {size} bytes is shorter than its 84-byte header (80 bytes and a "
            "uint32 triangle count expected)",
        )
    raise InputError(
        path,
        f"binary STL of {size} bytes declares {declared} triangles (84 + 50 x {declared} = "
        f"{84 + 50 * declared} bytes expected)",
    )


def _check_stl_ascii(path: str) -> int:
    facets = vertices = 0
    line_no = 1
    for chunk in line_chunks(path, 0, 1):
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
