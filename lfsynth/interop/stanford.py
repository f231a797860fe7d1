"""Stanford Light Field Archive rectified folders, both directions.

One image per view named ``out_RR_CC_<y>_<x>_.png``: grid row ``RR`` and column ``CC`` (0-based in
the archive; a crop that starts elsewhere, e.g. rows and columns 5-11, imports as its own grid)
and the camera position on the gantry (``y``, ``x``, in the archive's units, taken as mm
here). The archive gives no intrinsics; the importer takes them as options and records that
they were assumed. The baseline is the median spacing of the positions.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.images import read_image, to_uint8, write_image
from lfsynth.core.job import LightFieldJob
from lfsynth.core.lightfield import LightField
from lfsynth.core.outputs import atomic_output
from lfsynth.core.paths import check_links
from lfsynth.core.schema import GZIP_LEVEL
from lfsynth.interop.folder import NUMBER, check_sizes, grid_of
from lfsynth.interop.formats import Format, imported_provenance

#: A Stanford archive view's file name: row, column, y, x, extension.
NAME = re.compile(rf"^out_(\d+)_(\d+)_({NUMBER})_({NUMBER})_?\.(png|jpe?g|tiff?)$", re.I)


def scan_folder(folder: str | os.PathLike) -> dict[tuple[int, int], tuple[Path, float, float]]:
    """``{(row, col): (path, y, x)}`` of the Stanford-named images in ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "no such folder")
    check_links(folder, "Stanford folder")
    found = {}
    for path in sorted(folder.iterdir()):
        m = NAME.match(path.name)
        if m:
            key = (int(m.group(1)), int(m.group(2)))
            if key in found:
                raise InputError(
                    path, f"second image for grid position {key} (also {found[key][0].name})"
                )
            found[key] = (path, float(m.group(3)), float(m.group(4)))
    return found


def import_stanford(
    src: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    focal_length_mm: float = 50.0,
    sensor_size_mm: float = 36.0,
    focus_distance_m: float = float("inf"),
    position_unit_m: float = 1e-3,
    overwrite: bool = False,
    compression: int = GZIP_LEVEL,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Import a Stanford archive folder into an lfsynth light field at ``out_path``.

    The focal length and sensor size are not in the archive (defaults: 50 mm on a 36 mm sensor);
    positions are multiplied by ``position_unit_m`` to get metres.
    """
    folder = Path(src)
    job = LightFieldJob(out_path, inputs=[folder], overwrite=overwrite, command="import stanford")
    found = scan_folder(folder)
    if not found:
        raise InputError(folder, "no images named out_RR_CC_<y>_<x>_.png")
    # indices may start anywhere: a crop of the archive's grid (e.g. rows 5-11) is a grid of its own
    paths = {key: value[0] for key, value in found.items()}
    r0, c0, V, H = grid_of(folder, paths)
    found = {(r - r0, c - c0): value for (r, c), value in found.items()}
    ys = np.array([[found[(r, c)][1] for c in range(H)] for r in range(V)])
    xs = np.array([[found[(r, c)][2] for c in range(H)] for r in range(V)])
    bx, by = grid_spacing(folder, xs, ys)
    bx, by = bx * position_unit_m, by * position_unit_m
    first_path = found[(0, 0)][0]
    check_sizes(paths)  # every view's header before anything is written
    first = read_image(first_path)
    warnings.warn(
        f"{folder}: the Stanford archive has no intrinsics; assuming {focal_length_mm} mm on a "
        f"{sensor_size_mm} mm sensor"
    )
    camera = CameraGrid(
        grid=(V, H),
        resolution=first.shape[:2],
        baseline_m=(bx, by),
        focal_length_mm=focal_length_mm,
        sensor_size_mm=sensor_size_mm,
        focus_distance_m=focus_distance_m,
    )
    meta = {
        "provenance": {
            "format": "stanford",
            "source": str(folder.resolve()),
            "positions_yx": np.stack([ys, xs], axis=-1).tolist(),
            "first_row": r0,
            "first_col": c0,
            "position_unit_m": position_unit_m,
            "assumed": ["focal_length_mm", "sensor_size_mm", "focus_distance_m"],
        }
    }
    channels = first.shape[2]
    with job.writer(
        camera,
        channels=channels,
        source="stanford",
        scene=folder.name,
        meta=meta,
        compression=compression,
    ) as writer:
        for v, h in writer.pending():
            path = found[(v, h)][0]
            image = first if (v, h) == (0, 0) else read_image(path)
            if image.shape != first.shape:
                raise InputError(
                    path,
                    f"is {size_text(*image.shape[:2])} with {image.shape[2]} channel(s), "
                    f"{first_path.name} is {size_text(*first.shape[:2])} with {channels}",
                )
            writer.write_view(v, h, to_uint8(image, path))
            if on_view:
                on_view(v, h)
    return job.out


def grid_spacing(folder, xs: np.ndarray, ys: np.ndarray, rtol: float = 0.25) -> tuple[float, float]:
    """``(bx, by)``: the median step of the positions along the grid (archive units), checked
    to agree with the grid the file names give.

    ``xs``, ``ys``: float64 [V, H] positions of the views from the file names. Along a row the
    x position must change by a step of one sign, and y may not change by more than ``rtol``
    steps (the same along a column, with the axes swapped); every step must lie within ``rtol``
    of the median. A one-row or one-column grid takes the spacing of its one axis for both.

    Raises:
        InputError: positions that do not change along the grid, or contradict it.
    """
    V, H = xs.shape
    steps = {}
    for axis, along, across, name in ((1, xs, ys, "x"), (0, ys, xs, "y")):
        if xs.shape[axis] < 2:
            continue
        step = np.diff(along, axis=axis)
        drift = np.diff(across, axis=axis)
        median = float(np.median(np.abs(step)))
        direction = "row" if axis == 1 else "column"
        if median == 0:
            raise InputError(
                folder,
                f"camera {name} positions in the file names do not change along a grid {direction}",
            )
        if not (np.all(step > 0) or np.all(step < 0)):
            raise InputError(
                folder,
                f"camera {name} positions in the file names do not grow steadily along every grid "
                f"{direction} (they contradict the row/column numbers)",
            )
        if np.any(np.abs(np.abs(step) - median) > rtol * median) or np.any(
            np.abs(drift) > rtol * median
        ):
            raise InputError(
                folder,
                "camera positions in the file names do not lie on a regular grid along the "
                f"{direction}s (steps {np.abs(step).min():g}..{np.abs(step).max():g}, drift up to "
                f"{np.abs(drift).max():g}, median step {median:g})",
            )
        steps[name] = median
    bx, by = steps.get("x", 0.0), steps.get("y", 0.0)
    return bx or by, by or bx


def export_stanford(
    lf: LightField,
    dst: str | os.PathLike,
    *,
    overwrite: bool = False,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Write a Stanford-style folder: ``out_RR_CC_<y>_<x>_.png`` per view (positions in mm)."""
    prov = imported_provenance(lf, Format.STANFORD)
    positions = np.asarray(prov["positions_yx"]) if prov else None
    unit = float(prov.get("position_unit_m", 1e-3))
    with atomic_output(dst, overwrite=overwrite, kind="stanford", inputs=[lf.path]) as tmp:
        _write_views(lf, tmp, positions, unit, on_view)
    return os.fspath(dst)


def _write_views(lf: LightField, tmp: Path, positions, unit: float, on_view) -> None:
    camera = lf.camera
    cv, ch = camera.center
    for v, h in camera.views():
        if positions is not None:
            y, x = positions[v, h]
        else:
            y = (v - cv) * camera.baseline_m[1] / unit
            x = (h - ch) * camera.baseline_m[0] / unit
        write_image(tmp / f"out_{v:02d}_{h:02d}_{y:.6f}_{x:.6f}_.png", lf.view(v, h))
        if on_view:
            on_view(v, h)
