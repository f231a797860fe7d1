"""PTS scans (Leica, text): ``x y z [intensity] [r g b]`` lines, read and written; see
:mod:`.scan_formats`.
"""

from __future__ import annotations

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.groundtruth import text_scans
from lfsynth.groundtruth.scan_model import (
    BYTES_PER_POINT,
    Scan,
    check_coordinates,
)


def read_pts(path: str) -> Scan:
    """A PTS point cloud with intensity and colours (columns ``x y z``, ``x y z i``,
    ``x y z r g b`` or ``x y z i r g b``); count lines are skipped.

    Raises:
        InputError: see :func:`.text_scans.check_text_cloud`; lines of 5 or more than 7 columns,
            or of different column counts; non-finite or huge coordinates
            (:func:`.scans.check_coordinates`), non-finite intensity or colours.
    """
    declared = text_scans.check_text_cloud(path, ".pts")
    limits.check_memory(path, BYTES_PER_POINT * declared, "reading the scan")
    with open(path, "rb") as fh:
        lines = [
            line for line in fh if len(line.split()) > 1 and not line.lstrip().startswith(b"#")
        ]
    widths = {len(line.split()) for line in lines}
    if len(widths) != 1 or next(iter(widths)) not in (3, 4, 6, 7):
        raise InputError(
            path,
            "PTS lines must all hold 3, 4, 6 or 7 numbers (x y z [intensity] [r g b]), found "
            f"{sorted(widths)}",
        )
    values = np.loadtxt(lines, dtype=np.float64, ndmin=2)
    check_coordinates(path, values[:, :3])
    if not np.all(np.isfinite(values[:, 3:])):
        raise InputError(path, "PTS holds non-finite intensity or colour values")
    width = values.shape[1]
    intensity = colors = None
    if width in (4, 7):
        raw = values[:, 3]
        intensity = (
            (raw if raw.min() >= 0 and raw.max() <= 1 else (raw + 2048) / 4095)
            .clip(0, 1)
            .astype(np.float32)
        )
    if width >= 6:
        colors = np.clip(values[:, width - 3 :] / 255.0, 0, 1).astype(np.float32)
    return Scan(values[:, :3].copy(), None, colors, path=path, intensity=intensity)


def write_pts(path: str, scan: Scan) -> str:
    """Write a PTS file: the point count, then ``x y z intensity r g b`` (Leica's intensity
    range −2048 … 2047 and 8-bit colours), columns left out where the scan has none."""
    columns = [scan.points]
    if scan.intensity is not None:
        columns.append(np.round(scan.intensity * 4095 - 2048)[:, None])
    if scan.colors is not None:
        columns.append(np.round(scan.colors * 255))
    with open(path, "w") as fh:
        fh.write(f"{len(scan.points)}\n")
        np.savetxt(fh, np.hstack(columns), fmt="%.6f")
    return path
