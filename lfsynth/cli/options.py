"""Command-line options shared by several commands (``capture``, ``groundtruth``): one
definition of each flag's spelling, choices and defaults."""

from __future__ import annotations

import os

from lfsynth.groundtruth.scan_formats import Units

#: ``--units`` choices: what scan coordinates are in.
UNITS = [u.value for u in Units]
#: ``--method`` choices of the pose from picks.
POSE_METHODS = ["pycolmap", "opencv"]


def sibling(path: str, suffix: str) -> str:
    """``path`` with its extension replaced by ``suffix`` (an output written beside another)."""
    return os.path.splitext(path)[0] + suffix


def add_output(parser, help: str) -> None:
    """The required ``-o/--output``."""
    parser.add_argument("-o", "--output", required=True, help=help)


def add_overwrite(parser, help: str | None = None) -> None:
    """``--overwrite``: replace an existing output."""
    parser.add_argument("--overwrite", action="store_true", help=help)


def add_units(parser, help: str) -> None:
    """``--units`` (:data:`UNITS`, default m)."""
    parser.add_argument("--units", choices=UNITS, default="m", help=help)


def add_camera_render(parser, resolution: str) -> None:
    """``--grid``, ``--resolution`` (default ``resolution``), ``--spp`` and ``--seed`` of a
    simulator that renders its scene (read by :func:`lfsynth.cli.common.camera_from_args`)."""
    parser.add_argument("--grid", help="views VxH (default 5x5)")
    parser.add_argument("--resolution", help=f"image YxX (default {resolution})")
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
