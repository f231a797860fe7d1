"""The rig manifest of a gantry capture (TOML) and the image file of every grid position.

```toml
[grid]
rows = 9                      # V
cols = 9                      # H
step_mm = [10.0, 10.0]        # stage step (x right, y down), mm
order = "row-major"           # or "serpentine", "column-major": the order the images were taken in

[images]
pattern = "view_{index:03d}.png"   # {index} = capture order, 0-based; or {row}/{col}
# files = ["a.png", ...]           # or an explicit list in capture order
# positions_mm = [[x, y], ...]     # optional measured stage positions, capture order
# encoding = "linear"              # "srgb" or "linear"; default linear for raws (DNG, NEF,
                                   # CR2, ...)
                                   # and 16-bit images, srgb for 8-bit ones

[calibration]                      # optional: a saved calibration, or board images to compute one
# file = "calibration.json"
folder = "calibration"
board = "charuco:7x5:30:22:DICT_5X5_100"   # or "chessboard:9x6:25" (inner corners, square mm)
# distortion = "radial"            # OpenCV model: radial (k1 k2), rational (k1..k6 p1 p2),
                                   # thin-prism (rational + s1..s4)

[rectify]
# focus_m = 2.5                    # zero-disparity distance; default: the median scene disparity
# stage_from_camera = [[1,0,0],[0,1,0],[0,0,1]]   # a known orientation: skips its estimation

[stage_board]                      # optional, recommended: the calibration board photographed from
# views at stage positions [row, col, file]
views = [[0, 0, "board_0_0.png"], [0, 8, "board_0_8.png"], [8, 0, "board_8_0.png"]]
```
"""

from __future__ import annotations

import math
import os
import re
import string
import tomllib
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from lfsynth.capture.calibrate import DISTORTION_MODELS
from lfsynth.capture.photos import ENCODINGS
from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.core.jsontext import nesting


class CaptureOrder(StrEnum):
    """The order the images of a gantry capture were taken in."""

    ROW_MAJOR = "row-major"
    SERPENTINE = "serpentine"
    COLUMN_MAJOR = "column-major"


ORDERS = tuple(CaptureOrder)
#: Largest rig manifest read (bytes): a real one is a few kB, with an explicit file list < 1 MB.
MAX_MANIFEST_BYTES = 4 * 2**20
#: Fields a file pattern may use, and the format specs they may take (``03d``, ``4``, ``d``).
PATTERN_FIELDS = ("index", "row", "col")
_PATTERN_SPEC = re.compile(r"0?[0-9]{0,2}d?")
#: Longest file pattern (characters): one path.
MAX_PATTERN_CHARS = 4096


@dataclass
class Rig:
    """A parsed rig manifest; paths are absolute."""

    path: str
    rows: int
    cols: int
    step_m: tuple[float, float]
    order: str
    files: dict[tuple[int, int], str]  # (v, h) -> image path
    positions_m: dict[tuple[int, int], tuple[float, float]] | None = None
    calibration_file: str | None = None
    calibration_folder: str | None = None
    board: str | None = None
    focus_m: float | None = None
    stage_board: dict[tuple[int, int], str] | None = (
        None  # (v, h) -> board image at that stage position
    )
    stage_from_camera: list | None = (
        None  # a known 3x3 stage orientation (e.g. from an earlier ingest)
    )
    encoding: str | None = (
        None  # "srgb" | "linear" | None (from each file: capture.photos.default_encoding)
    )
    distortion: str = "radial"  # the calibration's model (capture.calibrate.DISTORTION_MODELS)
    extra: dict = field(default_factory=dict)


def grid_position(index: int, rows: int, cols: int, order: str) -> tuple[int, int]:
    """(v, h) of the ``index``-th image taken in ``order``."""
    if order == CaptureOrder.COLUMN_MAJOR:
        return index % rows, index // rows
    v, h = divmod(index, cols)
    if order == CaptureOrder.SERPENTINE and v % 2 == 1:
        h = cols - 1 - h
    return v, h


def load_rig(path: str | os.PathLike) -> Rig:
    """Parse and check a rig manifest; InputError naming the file and the problem.

    The grid (``rows × cols`` within :data:`lfsynth.core.limits.MAX_VIEWS`) is checked before any
    list of files is built; every image named must exist (InputError naming the missing image).
    """
    path = os.path.abspath(os.fspath(path))
    doc = _read_toml(path)
    base = Path(path).parent
    grid, images = _table(doc, "grid", path), _table(doc, "images", path)
    rows, cols = _count(grid, "rows", path), _count(grid, "cols", path)
    limits.check_grid(path, rows, cols)
    step = _steps(grid.get("step_mm"), path)
    order = grid.get("order", "row-major")
    if not isinstance(order, str) or order not in ORDERS:
        raise InputError(path, f"unknown order {order!r}; known: {', '.join(ORDERS)}")
    n = rows * cols
    names = _image_names(images, rows, cols, order, path)
    files = {}
    for i, name in enumerate(names):
        full = _resolve(base, name, path, "[images] file")
        if not os.path.isfile(full):
            raise InputError(full, "image missing")
        files[grid_position(i, rows, cols, order)] = full
    if len(set(files.values())) != n:
        raise InputError(path, "the same image file is listed for two grid positions")
    calibration = _table(doc, "calibration", path, required=False)
    rectify = _table(doc, "rectify", path, required=False)
    calib_file, calib_folder, board = (
        _text(calibration, key, path, "calibration") for key in ("file", "folder", "board")
    )
    encoding = _text(images, "encoding", path, "images")
    if encoding is not None and encoding not in ENCODINGS:
        raise InputError(
            path, f"[images] encoding {encoding!r}: expected one of {', '.join(ENCODINGS)}"
        )
    distortion = _text(calibration, "distortion", path, "calibration") or "radial"
    if distortion not in DISTORTION_MODELS:
        raise InputError(
            path,
            f"[calibration] distortion {distortion!r}: expected one of "
            f"{', '.join(DISTORTION_MODELS)}",
        )
    return Rig(
        path=path,
        rows=rows,
        cols=cols,
        step_m=step,
        order=order,
        files=files,
        positions_m=_positions(images, rows, cols, order, path),
        calibration_file=_resolve(base, calib_file, path, "[calibration] file")
        if calib_file
        else None,
        calibration_folder=_resolve(base, calib_folder, path, "[calibration] folder")
        if calib_folder
        else None,
        board=board,
        focus_m=_focus(rectify.get("focus_m"), path),
        stage_board=_stage_board(doc, base, rows, cols, path),
        stage_from_camera=_rotation(rectify.get("stage_from_camera"), path),
        encoding=encoding,
        distortion=distortion,
    )


def _read_toml(path: str) -> dict:
    """The TOML document of a manifest of at most :data:`MAX_MANIFEST_BYTES`, nested at most
    :data:`lfsynth.core.limits.MAX_NESTING` levels (checked before parsing)."""
    raw = limits.read_bounded(path, MAX_MANIFEST_BYTES, "rig manifest")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(path, "malformed TOML (not UTF-8 text)") from None
    if nesting(text) > limits.MAX_NESTING:
        raise InputError(path, f"malformed TOML (nested deeper than {limits.MAX_NESTING} levels)")
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise InputError(
            path, f"malformed TOML ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None


def _table(doc: dict, name: str, path: str, required: bool = True) -> dict:
    """The ``[name]`` table of the manifest ({} when optional and absent)."""
    if name not in doc and not required:
        return {}
    if name not in doc:
        raise InputError(path, f"malformed manifest: missing [{name}]")
    if not isinstance(doc[name], dict):
        raise InputError(
            path,
            f"malformed manifest: {name} = {repr(doc[name])[:40]} is not a table ([{name}] "
            "expected)",
        )
    return doc[name]


def _toml_number(value) -> bool:
    """A TOML number (int or float, not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _count(grid: dict, key: str, path: str) -> int:
    """A positive integer of [grid] (an integer-valued float is accepted)."""
    value = grid.get(key)
    if not (
        _toml_number(value) and math.isfinite(value) and float(value).is_integer() and value >= 1
    ):
        raise InputError(path, f"[grid] {key} is {value!r} (a positive integer expected)")
    return int(value)


def _steps(value, path: str) -> tuple[float, float]:
    """(x, y) stage step in m from ``step_mm``: two finite positive numbers."""
    if not (
        isinstance(value, list)
        and len(value) == 2
        and all(_toml_number(v) and math.isfinite(v) and v > 0 for v in value)
    ):
        raise InputError(
            path, f"[grid] step_mm is {value!r} (two finite positive numbers, mm, expected)"
        )
    return value[0] / 1000.0, value[1] / 1000.0


def _image_names(images: dict, rows: int, cols: int, order: str, path: str) -> list[str]:
    """The image file names in capture order, from ``files`` or ``pattern`` (one per view)."""
    n = rows * cols
    if "files" in images:
        names = images["files"]
        if not isinstance(names, list) or not all(isinstance(name, str) for name in names):
            raise InputError(path, "[images] files must be a list of file names")
    elif "pattern" in images:
        pattern = images["pattern"]
        _check_pattern(pattern, path)
        names = []
        for i in range(n):
            v, h = grid_position(i, rows, cols, order)
            names.append(pattern.format(index=i, row=v, col=h))
    else:
        raise InputError(path, "[images] needs pattern or files")
    if len(names) != n:
        raise InputError(path, f"{len(names)} image files listed for a {rows}x{cols} grid")
    return names


def _check_pattern(pattern, path: str) -> None:
    """InputError unless ``pattern`` is a str.format template of {index}, {row} and {col} only,
    with plain integer specs (``03d``: at most 99 wide, no attribute or item access)."""
    if not isinstance(pattern, str):
        raise InputError(
            path, f"[images] pattern is {repr(pattern)[:40]} (a file name template string expected)"
        )
    if len(pattern) > MAX_PATTERN_CHARS:
        raise InputError(
            path,
            f"[images] pattern of {len(pattern)} characters is too long (at most "
            f"{MAX_PATTERN_CHARS}, a path, expected)",
        )
    try:
        fields = [
            (name, spec, conversion)
            for _, name, spec, conversion in string.Formatter().parse(pattern)
            if name is not None
        ]
    except ValueError as exc:
        raise InputError(path, f"bad file pattern {pattern!r} ({exc})") from None
    for name, spec, conversion in fields:
        if (
            name not in PATTERN_FIELDS
            or conversion is not None
            or not _PATTERN_SPEC.fullmatch(spec or "")
        ):
            raise InputError(
                path,
                f"bad file pattern {pattern!r}: "
                f"{{{name}{'!' + conversion if conversion else ''}{':' + spec if spec else ''}}} "
                f"(fields {{index}}, {{row}}, {{col}} with an integer format such as :03d "
                "expected)",
            )


def _resolve(base: Path, name: str, path: str, what: str) -> str:
    """The absolute path of ``name`` relative to the manifest's folder."""
    try:
        return str((base / name).resolve())
    except (ValueError, OSError, RuntimeError) as exc:
        raise InputError(path, f"{what} {name[:60]!r} is not a usable path ({exc})") from None


def _text(table: dict, key: str, path: str, where: str) -> str | None:
    """An optional string of a table."""
    value = table.get(key)
    if value is not None and not isinstance(value, str):
        raise InputError(path, f"[{where}] {key} is {value!r} (a string expected)")
    return value


def _positions(images: dict, rows: int, cols: int, order: str, path: str) -> dict | None:
    """Measured stage positions (m) by (v, h) from ``positions_mm`` (capture order), or None."""
    if "positions_mm" not in images:
        return None
    n = rows * cols
    raw = images["positions_mm"]
    if not (
        isinstance(raw, list)
        and all(isinstance(p, list) and all(_toml_number(x) for x in p) for p in raw)
    ):
        raise InputError(path, f"positions_mm must be {n} pairs of numbers (mm)")
    raw = (
        np.asarray(raw, dtype=float)
        if raw and len({len(p) for p in raw}) == 1
        else np.zeros((len(raw), 0))
    )
    if raw.shape != (n, 2):
        raise InputError(path, f"positions_mm must be {n} pairs, got shape {raw.shape}")
    if not np.isfinite(raw).all():
        raise InputError(path, "positions_mm holds a non-finite number (finite mm expected)")
    rounded = {tuple(np.round(p, 3)) for p in raw}
    if len(rounded) != n:
        raise InputError(path, "duplicate stage positions in positions_mm")
    return {
        grid_position(i, rows, cols, order): (raw[i, 0] / 1000.0, raw[i, 1] / 1000.0)
        for i in range(n)
    }


def _focus(value, path: str) -> float | None:
    """``[rectify] focus_m``: a positive distance (inf: focus at infinity), or None."""
    if value is None:
        return None
    if not (_toml_number(value) and value > 0):
        raise InputError(
            path, f"[rectify] focus_m is {value!r} (a positive distance in m expected)"
        )
    return float(value)


def _rotation(value, path: str) -> list | None:
    """``[rectify] stage_from_camera``: a 3x3 rotation matrix, or None."""
    if value is None:
        return None
    ok = (
        isinstance(value, list)
        and len(value) == 3
        and all(
            isinstance(r, list) and len(r) == 3 and all(_toml_number(x) for x in r) for r in value
        )
    )
    rotation = np.asarray(value, dtype=float) if ok else None
    if (
        rotation is None
        or not np.isfinite(rotation).all()
        or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
    ):
        raise InputError(path, "[rectify] stage_from_camera must be a 3x3 rotation matrix")
    return value


def _stage_board(doc: dict, base: Path, rows: int, cols: int, path: str) -> dict | None:
    """``[stage_board] views`` as {(v, h): board image path}, or None; every image must exist."""
    if "stage_board" not in doc:
        return None
    views = _table(doc, "stage_board", path).get("views")
    entry = "[stage_board] views must be [[row, col, file], ...]"
    if not isinstance(views, list) or len(views) > rows * cols:
        raise InputError(path, f"{entry} (at most one per grid position)")
    stage_board = {}
    for item in views:
        if not (
            isinstance(item, list)
            and len(item) == 3
            and all(isinstance(x, int) and not isinstance(x, bool) for x in item[:2])
            and isinstance(item[2], str)
        ):
            raise InputError(path, f"{entry}, got {item!r}"[:200])
        v, h, name = item
        if not (0 <= v < rows and 0 <= h < cols):
            raise InputError(
                path, f"[stage_board] position ({v}, {h}) is outside the {rows}x{cols} grid"
            )
        stage_board[(v, h)] = _resolve(base, name, path, "[stage_board] file")
    for full in stage_board.values():
        if not os.path.isfile(full):
            raise InputError(full, "stage board image missing")
    return stage_board
