"""Text scans that declare no counts: XYZ, PTS and OBJ lines checked to be numbers (``v``/``f``
statements for OBJ), their points bounded; OBJ material references kept inside the folder.
"""

from __future__ import annotations

import os
import re

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.scan_bytes import (
    BLANK,
    COMMENT,
    MAX_LINE_BYTES,
    NUMBER,
    LinePattern,
    check_points,
    columns_pattern,
    line_chunks,
    scan_lines,
)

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
    good = columns_pattern(columns) + rb"|" + COMMENT + rb"|" + BLANK
    if suffix == ".pts":
        good += rb"|[ \t]*+\+?\d++[ \t]*+"
    names = "x y z" + {6: (" r g b" if suffix == ".xyzrgb" else " nx ny nz")}.get(columns, "")
    pattern = LinePattern(good, f"{columns} or more numbers ({names} ...)")
    points = scan_lines(path, 0, pattern, _TWO_TOKENS if suffix == ".pts" else _DATA_LINE)
    check_points(path, points)
    return points


_OBJ_REF = rb"-?\d+(?:/-?\d*(?:/-?\d+)?)?"
_OBJ_LINE = (
    rb"[ \t]*v[ \t]+" + NUMBER + rb"(?:[ \t]+(?:" + NUMBER + rb")){2,6}[ \t]*(?:#.*)?"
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
    rb"^[ \t]*(?:map_\w+|bump|disp|decal|refl)[ \t]+(?:-\w+(?:[ \t]+[-+.\w]+)*?[ \t]+)*?([^\s]+)[ "
    rb"\t]*\r?$",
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
                f"{where} names {text[:80]!r} outside the scan's folder; lfsynth reads no file a "
                "scan points to outside its folder",
            )
        return target

    for chunk in line_chunks(path, 0, 1):
        for match in _OBJ_MTLLIB.finditer(chunk):
            for name in match.group(1).split():
                mtl = inside(name, "mtllib")
                if os.path.isfile(mtl) and os.path.getsize(mtl) <= MAX_LINE_BYTES * 64:
                    with open(mtl, "rb") as fh:
                        for texture in _MTL_MAP.finditer(fh.read()):
                            inside(texture.group(1), f"material file {os.path.basename(mtl)}")
