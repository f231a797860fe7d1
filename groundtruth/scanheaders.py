"""What a scan file declares, checked before Open3D reads it (PLY, STL, PCD, OBJ and XYZ text).

Open3D (and RPly inside it) trusts a file's header: a PLY claiming 2e9 vertices makes it
allocate 48 GB, and a truncated or header-only file comes back with its missing points filled
from uninitialised memory. So every scan is checked here first, from the public format
definitions, without decoding its data:

* **PLY** (Greg Turk's format): the header (``ply``, ``format ascii|binary_little_endian|
  binary_big_endian 1.0``, ``element NAME COUNT``, ``property TYPE NAME``, ``property list CTYPE
  ITYPE NAME``, ``end_header``; at most :data:`MAX_HEADER_BYTES`) is parsed; counts above
  :data:`lfsynth.core.limits.MAX_SCAN_POINTS` are refused; a binary file must hold at least the
  bytes its records need (a list: its length, plus 3 indices for a face), an ASCII file one line of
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

* **E57** (ASTM E2807): the header, the XML section (streamed, nested at most
  :data:`lfsynth.core.limits.MAX_NESTING` deep, no DOCTYPE) and each scan's declared records
  against the bytes of its binary section.

Every problem is an :class:`lfsynth.core.errors.InputError` naming the file, in one line.

The checks live in one module per format, all re-exported here: :mod:`.scan_bytes` (bounded
reads, text lines, declared counts), :mod:`.ply_header` and :mod:`.ply_data`, :mod:`.stl_file`,
:mod:`.pcd_header`, :mod:`.text_scans` (XYZ, PTS, OBJ) and :mod:`.e57_header`.
"""

from __future__ import annotations

from lfsynth.groundtruth.e57_header import (
    E57_MAX_PACKETS,
    E57_NAMESPACE,
    E57_PAGE_BYTES,
    E57_PAGE_DATA,
    E57_POINTS_PATH,
    E57_XML_CHUNK,
    E57Points,
    check_e57_records,
    check_e57_xml,
)
from lfsynth.groundtruth.pcd_header import (
    MAX_PCD_VALUES,
    PcdHeader,
    check_pcd,
    read_pcd_header,
)
from lfsynth.groundtruth.ply_data import (
    check_ply,
)
from lfsynth.groundtruth.ply_header import (
    FACE_INDEX_LISTS,
    PLY_FORMATS,
    PLY_INTEGER_TYPES,
    PLY_TYPES,
    VERTEX_TRIPLES,
    PlyElement,
    PlyHeader,
    PlyProperty,
    check_indices,
    check_list_length,
    is_face_list,
    read_ply_header,
    records_text,
    vertex_attributes,
)
from lfsynth.groundtruth.scan_bytes import (
    BLANK,
    CHUNK_BYTES,
    COMMENT,
    MAX_HEADER_BYTES,
    MAX_LINE_BYTES,
    NUMBER,
    NUMBERS,
    LinePattern,
    check_fits,
    check_points,
    columns_pattern,
    file_head,
    file_size,
    header_count,
    header_line_end,
    line_chunks,
    line_excerpt,
    nonblank_lines,
    open_binary,
    scan_lines,
)
from lfsynth.groundtruth.stl_file import (
    check_stl,
)
from lfsynth.groundtruth.text_scans import (
    TEXT_COLUMNS,
    check_obj,
    check_obj_references,
    check_text_cloud,
)

__all__ = [
    "BLANK",
    "CHUNK_BYTES",
    "COMMENT",
    "LinePattern",
    "MAX_HEADER_BYTES",
    "MAX_LINE_BYTES",
    "NUMBER",
    "NUMBERS",
    "check_fits",
    "check_points",
    "columns_pattern",
    "file_head",
    "file_size",
    "header_count",
    "header_line_end",
    "line_chunks",
    "line_excerpt",
    "nonblank_lines",
    "open_binary",
    "scan_lines",
    "FACE_INDEX_LISTS",
    "PLY_FORMATS",
    "PLY_INTEGER_TYPES",
    "PLY_TYPES",
    "PlyElement",
    "PlyHeader",
    "PlyProperty",
    "VERTEX_TRIPLES",
    "check_indices",
    "check_list_length",
    "is_face_list",
    "read_ply_header",
    "records_text",
    "vertex_attributes",
    "check_ply",
    "check_stl",
    "MAX_PCD_VALUES",
    "PcdHeader",
    "check_pcd",
    "read_pcd_header",
    "TEXT_COLUMNS",
    "check_obj",
    "check_obj_references",
    "check_text_cloud",
    "E57Points",
    "E57_MAX_PACKETS",
    "E57_NAMESPACE",
    "E57_PAGE_BYTES",
    "E57_PAGE_DATA",
    "E57_POINTS_PATH",
    "E57_XML_CHUNK",
    "check_e57_records",
    "check_e57_xml",
]
