"""Terrestrial laser scanner exports: E57, PTX and PTS, with every station's pose, intensity and
colour; and the units a scan is written in.

A multi-station file gives one :class:`~.scans.Scan` per station, in the file's common frame
(each station's pose applied), each with its scanner's position as ``origin`` so that normals
and per-point uncertainty can refer to the scanner that saw the point.

Formats:

- **E57** (ASTM E2807), read and written with pye57 (libE57Format), after lfsynth's own checks
  of its header, XML nesting and declared point counts (:mod:`.scanheaders`): every ``data3D``
  scan with its pose (unit rotation quaternion w, x, y, z and translation: file frame from scan
  frame), Cartesian or spherical coordinates, ``intensity`` (scaled by the scan's intensity
  limits) and ``colorRed/Green/Blue`` (by its colour limits, else its prototype's integer
  bounds, else 0–255), read into float64. Invalid points are dropped.
- **PTX** (Leica, text): per station ``cols``, ``rows``, the scanner's registered position, its
  three axes (a rigid pose, related to the matrix by one user coordinate system for the whole
  file), a 4×4 matrix written transposed (the last line is the translation), then
  ``rows × cols`` lines ``x y z intensity [r g b]`` in the scanner frame, intensity in [0, 1],
  colours 0–255; a missing return is ``0 0 0`` (dropped). Stations follow one another.
- **PTS** (Leica, text): an optional point-count line, then ``x y z [intensity] [r g b]`` lines;
  intensity as written by scanners (−2048 … 2047, mapped to [0, 1]) or already in [0, 1].

The readers and writers live in :mod:`.e57_scans`, :mod:`.ptx_scans` and :mod:`.pts_scans`;
their names are re-exported here.
"""

from __future__ import annotations

import os
from dataclasses import replace
from enum import StrEnum

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.e57_scans import E57_EXTRA_FIELDS, read_e57, write_e57
from lfsynth.groundtruth.open3d_scans import read_open3d_scan
from lfsynth.groundtruth.pts_scans import read_pts, write_pts
from lfsynth.groundtruth.ptx_scans import (
    PTX_FRAME_TOLERANCE,
    PTX_MIN_LINE_BYTES,
    read_ptx,
    write_ptx,
)
from lfsynth.groundtruth.scan_model import (
    SCANNER_EXPORTS,
    Scan,
    ScanSuffix,
    check_scan_file,
)

#: Names defined here and those re-exported from the modules that hold them.
__all__ = [
    "E57_EXTRA_FIELDS",
    "PTX_FRAME_TOLERANCE",
    "PTX_MIN_LINE_BYTES",
    "Scan",
    "read_e57",
    "read_open3d_scan",
    "read_pts",
    "read_ptx",
    "write_e57",
    "write_pts",
    "write_ptx",
    "Units",
    "metres_per_unit",
    "scaled",
    "load_scans",
    "UNITS",
]


class Units(StrEnum):
    """What a scan's coordinates are in (``--units``)."""

    M = "m"
    MM = "mm"
    CM = "cm"
    IN = "in"

    @property
    def metres(self) -> float:
        """Metres per unit."""
        return UNITS[self]


#: Metres per unit of ``--units``.
UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254}


def metres_per_unit(units: str) -> float:
    """Metres per unit (``m``, ``mm``, ``cm``, ``in``: a :class:`Units`).

    Raises:
        InputError: an unknown unit.
    """
    if units not in UNITS:
        raise InputError("--units", f"unknown unit {units!r} (one of {', '.join(UNITS)})")
    return UNITS[units]


def scaled(scan: Scan, factor: float) -> Scan:
    """The scan with positions (and its scanner's origin) multiplied by ``factor``."""
    if factor == 1.0:
        return scan
    return replace(
        scan,
        points=scan.points * factor,
        origin=None if scan.origin is None else scan.origin * factor,
    )


def load_scans(path: str | os.PathLike, role: str = "object", units: str = "m") -> list[Scan]:
    """The scans of one file in metres: one per station for E57 and PTX, else the one scan
    :func:`.scans.load_scan` reads (``units``: what the file's coordinates are in).

    Raises:
        InputError: see the readers; an unknown unit.
    """
    factor = metres_per_unit(units)
    path, suffix, role = check_scan_file(path, role)
    if suffix not in SCANNER_EXPORTS:
        return [scaled(read_open3d_scan(path, suffix, role), factor)]
    if suffix == ScanSuffix.E57:
        scans = read_e57(path)
    elif suffix == ScanSuffix.PTX:
        scans = read_ptx(path)
    else:
        scans = [read_pts(path)]
    return [scaled(replace(scan, role=role), factor) for scan in scans]
