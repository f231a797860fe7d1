"""Plain folders of views, and Lytro ESLF images (interleaved sub-aperture views), as lfsynth
light fields.

**Folders.** One image per view, its grid row and column in the file name. The common layouts
are detected (:data:`LAYOUTS`): ``R_C.png`` as HCI 2013 releases ship their views,
``NNNN_RR_CC.png`` as decoded Lytro sets are published; ``--pattern`` names another with the
fields ``{row}``, ``{col}`` and ``{index}`` (any other text literal, e.g.
``'view_{row}-{col}.tif'``). Indices may start anywhere
(0- or 1-based, or a subset such as a 7×7 crop of a 17×17 archive starting at row 5): the
grid runs from the smallest row and column found, row → ``v`` (down), column → ``h`` (right), as
lfsynth's camera grid; ``first`` states the index the full grid starts at (recorded, and checked:
no index may lie below it). Gaps, duplicates and mixed sizes are one-line errors; the
intrinsics and the baseline are not in the files and are taken from options, with a warning.

**ESLF.** The Stanford Lytro archive publishes each light field as one PNG whose ``n × n``
blocks interleave the views: pixel ``(y, x)`` belongs to view ``(y mod n, x mod n)`` at
``(y div n, x div n)``, ``n = 14`` for its Illum sets. ``central`` keeps the central ``k × k`` views
(the outer ones are vignetted dark).
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lfsynth.core import limits
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.images import image_header, read_image, to_uint8
from lfsynth.core.job import LightFieldJob
from lfsynth.core.paths import check_links
from lfsynth.core.schema import GZIP_LEVEL

#: Layouts detected in a folder, in this order: name, file-name pattern. (Stanford archive
#: folders, ``out_{row}_{col}_{y}_{x}_.png``, have their own importer, which reads the positions.)
LAYOUTS = (
    ("index_row_col", "{index}_{row}_{col}.{ext}"),
    ("row_col", "{row}_{col}.{ext}"),
)
#: The camera options a folder or ESLF import takes on trust (recorded in its provenance).
ASSUMED = ("focal_length_mm", "sensor_size_mm", "focus_distance_m", "baseline_mm")
IMAGE_EXTENSIONS = ("png", "tif", "tiff", "jpg", "jpeg", "bmp")
#: A number in a file name (an optional sign, digits, an optional fraction and exponent).
NUMBER = r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?"


def pattern_regex(pattern: str) -> re.Pattern:
    """The regular expression of a file-name pattern with ``{row}``, ``{col}``, ``{index}``
    (digits), ``{y}``, ``{x}`` (numbers) and ``{ext}`` (an image extension); other text is literal.

    Raises:
        InputError: a pattern without ``{row}`` and ``{col}``, or with an unknown field.
    """
    fields = re.findall(r"\{(\w*)\}", pattern)
    unknown = sorted(set(fields) - {"row", "col", "index", "y", "x", "ext"})
    if unknown:
        raise InputError(
            "--pattern",
            f"{pattern!r}: unknown field(s) {', '.join('{' + f + '}' for f in unknown)} (row, "
            "col, index, y, x, ext)",
        )
    if "row" not in fields or "col" not in fields or len(fields) != len(set(fields)):
        raise InputError("--pattern", f"{pattern!r}: a pattern names {{row}} and {{col}} once each")
    out = ""
    for literal, field in re.findall(r"([^{]*)(?:\{(\w*)\})?", pattern):
        out += re.escape(literal)
        if field in ("row", "col", "index"):
            out += rf"(?P<{field}>\d+)"
        elif field in ("y", "x"):
            out += rf"(?P<{field}>{NUMBER})"
        elif field == "ext":
            out += r"(?P<ext>" + "|".join(IMAGE_EXTENSIONS) + ")"
    return re.compile(f"^{out}$", re.I)


def scan(folder: str | os.PathLike, pattern: str) -> dict[tuple[int, int], Path]:
    """``{(row, col): path}`` of the files in ``folder`` named by ``pattern`` (indices as named).

    Raises:
        InputError: no folder, or two files for one grid position.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "no such folder")
    regex = pattern_regex(pattern)
    found: dict[tuple[int, int], Path] = {}
    for path in sorted(folder.iterdir()):
        m = regex.match(path.name)
        if not m or path.is_dir():
            continue
        key = (int(m.group("row")), int(m.group("col")))
        if key in found:
            raise InputError(
                path, f"second image for row {key[0]}, column {key[1]} (also {found[key].name})"
            )
        found[key] = path
    return found


def detect_layout(folder: str | os.PathLike) -> tuple[str, str]:
    """The first of :data:`LAYOUTS` that names at least one file of ``folder``: (name, pattern).

    Raises:
        InputError: none does.
    """
    for name, pattern in LAYOUTS:
        if scan(folder, pattern):
            return name, pattern
    shown = ", ".join(p.replace("{ext}", "png") for _, p in LAYOUTS)
    raise InputError(
        folder, f"no view images named in a known layout ({shown}); name yours with --pattern"
    )


def grid_of(
    folder, found: dict[tuple[int, int], Path], first: int | None = None
) -> tuple[int, int, int, int]:
    """(first row, first column, rows, columns) of the views found: the full rectangle from the
    smallest to the largest index.

    Raises:
        InputError: an index below ``first``, or a view of the rectangle missing.
    """
    rows = sorted({r for r, _ in found})
    cols = sorted({c for _, c in found})
    r0, c0 = rows[0], cols[0]
    if first is not None and min(r0, c0) < first:
        raise InputError(folder, f"row/column index {min(r0, c0)} lies below --first {first}")
    V, H = rows[-1] - r0 + 1, cols[-1] - c0 + 1
    limits.check_grid(folder, V, H, "grid of the file names")
    if len(found) < V * H:
        missing = [
            (r, c) for r in range(r0, r0 + V) for c in range(c0, c0 + H) if (r, c) not in found
        ]
        raise InputError(
            folder,
            f"{len(missing)} of {V * H} views of the {V}x{H} grid (rows {r0}-{r0 + V - 1}, "
            f"columns {c0}-{c0 + H - 1}) missing, e.g. row {missing[0][0]}, column {missing[0][1]}",
        )
    return r0, c0, V, H


def check_sizes(found: dict) -> tuple[int, int, int]:
    """The (Y, X, C) every view's header declares (nothing decoded).

    Raises:
        InputError: naming the first view of another size or channel count.
    """
    paths = [found[k] for k in sorted(found)]
    expected = image_header(paths[0])
    limits.check_pixels(paths[0], expected[0], expected[1], "view")
    limits.check_total_pixels(
        paths[0].parent, len(paths) * expected[0] * expected[1], len(paths), "views"
    )  # all alike, or refused below
    for path in paths[1:]:
        this = image_header(path)
        if this != expected:
            raise InputError(
                path,
                f"is {size_text(*this[:2])} with {this[2]} channel(s), {paths[0].name} is "
                f"{size_text(*expected[:2])} with {expected[2]}",
            )
    return expected


def _camera(
    folder, grid, resolution, focal_length_mm, sensor_size_mm, focus_distance_m, baseline_mm
) -> CameraGrid:
    warnings.warn(
        f"{folder}: the views carry no intrinsics or baseline; assuming {focal_length_mm:g} mm on "
        f"a {sensor_size_mm:g} mm sensor, a {baseline_mm:g} mm baseline, zero disparity at "
        f"{focus_distance_m:g} m"
    )
    try:
        return CameraGrid(
            grid=grid,
            resolution=resolution,
            baseline_m=(baseline_mm * 1e-3, baseline_mm * 1e-3),
            focal_length_mm=focal_length_mm,
            sensor_size_mm=sensor_size_mm,
            focus_distance_m=focus_distance_m,
        )
    except ValueError as exc:
        raise InputError(folder, str(exc)) from None


def import_folder(
    src: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    pattern: str | None = None,
    first: int | None = None,
    focal_length_mm: float = 50.0,
    sensor_size_mm: float = 36.0,
    focus_distance_m: float = float("inf"),
    baseline_mm: float = 1.0,
    overwrite: bool = False,
    compression: int = GZIP_LEVEL,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Import a folder of view images (see the module docstring) into an lfsynth light field.

    Args:
        pattern: the file-name pattern; default the first of :data:`LAYOUTS` that names a file.
        first: the index the full grid starts at (0 or 1), if known; checked and recorded.
    """
    folder = Path(src)
    job = LightFieldJob(out_path, inputs=[folder], overwrite=overwrite, command="import folder")
    if folder.is_dir():
        check_links(folder, "folder of views")
    layout, pattern = ("pattern", pattern) if pattern else detect_layout(folder)
    found = scan(folder, pattern)
    if not found:
        raise InputError(folder, f"no images named {pattern!r}")
    r0, c0, V, H = grid_of(folder, found, first)
    Y, X, C = check_sizes(found)
    camera = _camera(
        folder, (V, H), (Y, X), focal_length_mm, sensor_size_mm, focus_distance_m, baseline_mm
    )
    meta = {
        "provenance": {
            "format": "folder",
            "source": str(folder.resolve()),
            "layout": layout,
            "pattern": pattern,
            "first_row": r0,
            "first_col": c0,
            "grid_starts_at": first,
            "subset": first is not None and (r0, c0) != (first, first),
            "assumed": list(ASSUMED),
        }
    }
    with job.writer(
        camera,
        channels=min(C, 3) if C != 1 else 1,
        source="folder",
        scene=folder.name,
        meta=meta,
        compression=compression,
    ) as writer:
        for v, h in writer.pending():
            path = found[(r0 + v, c0 + h)]
            image = read_image(path)
            if image.shape != (Y, X, C):
                raise InputError(
                    path,
                    f"decodes to {size_text(*image.shape[:2])} with {image.shape[2]} channel(s), "
                    f"not {size_text(Y, X)} with {C}",
                )
            writer.write_view(v, h, to_uint8(image[..., :3] if C == 4 else image, path))
            if on_view:
                on_view(v, h)
    return job.out


def import_eslf(
    src: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    views: int = 14,
    central: int | None = None,
    focal_length_mm: float = 50.0,
    sensor_size_mm: float = 36.0,
    focus_distance_m: float = float("inf"),
    baseline_mm: float = 0.1,
    overwrite: bool = False,
    compression: int = GZIP_LEVEL,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Import a Lytro ESLF image (``views × views`` interleaved views, see the module docstring).

    Args:
        views: views per axis interleaved in the image (14 in the Stanford Lytro archive).
        central: keep the central ``central × central`` views (default all).
    """
    path = Path(src)
    job = LightFieldJob(out_path, inputs=[path], overwrite=overwrite, command="import eslf")
    if not (isinstance(views, int) and views >= 1):
        raise InputError("--views", f"{views}: a positive number of views per axis")
    keep = views if central is None else central
    if not (isinstance(keep, int) and 1 <= keep <= views and (views - keep) % 2 == 0):
        raise InputError(
            "--central",
            f"{keep}: between 1 and {views}, with as many views dropped on each side ({views} - "
            "central even)",
        )
    height, width, channels = image_header(path)
    if height % views or width % views:
        raise InputError(
            path,
            f"is {size_text(height, width)}, not a multiple of {views} views per axis (--views)",
        )
    limits.check_grid(path, keep, keep, "views")
    image = read_image(path)
    Y, X = height // views, width // views
    skip = (views - keep) // 2
    camera = _camera(
        path, (keep, keep), (Y, X), focal_length_mm, sensor_size_mm, focus_distance_m, baseline_mm
    )
    meta = {
        "provenance": {
            "format": "eslf",
            "source": str(path.resolve()),
            "views_interleaved": views,
            "central": keep,
            "assumed": list(ASSUMED),
        }
    }
    C = 1 if channels == 1 else 3
    with job.writer(
        camera, channels=C, source="eslf", scene=path.stem, meta=meta, compression=compression
    ) as writer:
        for v, h in writer.pending():
            view = image[skip + v :: views, skip + h :: views][:Y, :X, :C]
            writer.write_view(v, h, to_uint8(np.ascontiguousarray(view), path))
            if on_view:
                on_view(v, h)
    return job.out
