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

[calibration]                      # optional: a saved calibration, or board images to compute one
# file = "calibration.json"
folder = "calibration"
board = "charuco:7x5:30:22:DICT_5X5_100"   # or "chessboard:9x6:25" (inner corners, square mm)

[rectify]
# focus_m = 2.5                    # zero-disparity distance; default: the median scene disparity
# stage_from_camera = [[1,0,0],[0,1,0],[0,0,1]]   # a known orientation: skips its estimation

[stage_board]                      # optional, recommended: the calibration board photographed from
views = [[0, 0, "board_0_0.png"], [0, 8, "board_0_8.png"], [8, 0, "board_8_0.png"]]  # stage positions
```
"""
from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lfsynth.errors import InputError

ORDERS = ("row-major", "serpentine", "column-major")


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
    stage_board: dict[tuple[int, int], str] | None = None  # (v, h) -> board image at that stage position
    stage_from_camera: list | None = None  # a known 3x3 stage orientation (e.g. from an earlier ingest)
    extra: dict = field(default_factory=dict)


def grid_position(index: int, rows: int, cols: int, order: str) -> tuple[int, int]:
    """(v, h) of the ``index``-th image taken in ``order``."""
    if order == "column-major":
        return index % rows, index // rows
    v, h = divmod(index, cols)
    if order == "serpentine" and v % 2 == 1:
        h = cols - 1 - h
    return v, h


def load_rig(path: str | os.PathLike) -> Rig:
    """Parse and check a rig manifest; InputError naming the file and the problem."""
    path = os.path.abspath(os.fspath(path))
    if not os.path.isfile(path):
        raise InputError(path, "rig manifest not found")
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, f"malformed TOML ({exc})") from None
    base = Path(path).parent
    try:
        grid = doc["grid"]
        rows, cols = int(grid["rows"]), int(grid["cols"])
        step = [float(s) / 1000.0 for s in grid["step_mm"]]
        order = grid.get("order", "row-major")
        images = doc["images"]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"malformed manifest: missing or bad {exc}") from None
    if rows < 1 or cols < 1 or len(step) != 2 or min(step) <= 0:
        raise InputError(path, f"grid needs rows, cols >= 1 and two positive step_mm, got {rows}x{cols}, {grid.get('step_mm')}")
    if order not in ORDERS:
        raise InputError(path, f"unknown order {order!r}; known: {', '.join(ORDERS)}")
    n = rows * cols
    if "files" in images:
        names = [str(f) for f in images["files"]]
    elif "pattern" in images:
        pattern = str(images["pattern"])
        names = []
        for i in range(n):
            v, h = grid_position(i, rows, cols, order)
            try:
                names.append(pattern.format(index=i, row=v, col=h))
            except (KeyError, IndexError, ValueError) as exc:
                raise InputError(path, f"bad file pattern {pattern!r} ({exc})") from None
    else:
        raise InputError(path, "[images] needs pattern or files")
    if len(names) != n:
        raise InputError(path, f"{len(names)} image files listed for a {rows}x{cols} grid")
    files = {}
    for i, name in enumerate(names):
        full = str((base / name).resolve())
        if not os.path.isfile(full):
            raise InputError(full, "image missing")
        files[grid_position(i, rows, cols, order)] = full
    if len(set(files.values())) != n:
        raise InputError(path, "the same image file is listed for two grid positions")
    positions = None
    if "positions_mm" in images:
        raw = np.asarray(images["positions_mm"], dtype=float)
        if raw.shape != (n, 2):
            raise InputError(path, f"positions_mm must be {n} pairs, got shape {raw.shape}")
        rounded = {tuple(np.round(p, 3)) for p in raw}
        if len(rounded) != n:
            raise InputError(path, "duplicate stage positions in positions_mm")
        positions = {grid_position(i, rows, cols, order): (raw[i, 0] / 1000.0, raw[i, 1] / 1000.0) for i in range(n)}
    calibration = doc.get("calibration", {})
    calib_file = calibration.get("file")
    calib_folder = calibration.get("folder")
    focus = doc.get("rectify", {}).get("focus_m")
    known = doc.get("rectify", {}).get("stage_from_camera")
    if known is not None:
        rotation = np.asarray(known, dtype=float)
        if rotation.shape != (3, 3) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6):
            raise InputError(path, "[rectify] stage_from_camera must be a 3x3 rotation matrix")
    stage_board = None
    if "stage_board" in doc:
        try:
            stage_board = {(int(v), int(h)): str((base / name).resolve()) for v, h, name in doc["stage_board"]["views"]}
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(path, f"[stage_board] views must be [[row, col, file], ...] ({exc})") from None
        for (v, h), full in stage_board.items():
            if not (0 <= v < rows and 0 <= h < cols):
                raise InputError(path, f"[stage_board] position ({v}, {h}) is outside the {rows}x{cols} grid")
            if not os.path.isfile(full):
                raise InputError(full, "stage board image missing")
    return Rig(
        path=path, rows=rows, cols=cols, step_m=(step[0], step[1]), order=order, files=files, positions_m=positions,
        calibration_file=str((base / calib_file).resolve()) if calib_file else None,
        calibration_folder=str((base / calib_folder).resolve()) if calib_folder else None,
        board=calibration.get("board"), focus_m=float(focus) if focus is not None else None, stage_board=stage_board,
        stage_from_camera=known,
    )
