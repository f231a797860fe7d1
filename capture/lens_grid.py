"""Deprecated module name (lfsynth 0.1): the lattice fit on a raw is
:mod:`lfsynth.capture.ring_fold`, the lattice points :func:`lfsynth.capture.lattice.lattice_points`.
Kept for one release."""

from __future__ import annotations

import warnings

from lfsynth.capture.lattice import lattice_points  # noqa: F401 - the old names, re-exported
from lfsynth.capture.ring_fold import (  # noqa: F401
    MAX_FOLDED_LENSES,
    MIN_TILE_LENSES,
    GridFit,
    edge_energy,
    fit_lattice,
    fold,
    ring_offset,
    ring_template,
)

warnings.warn(
    "lfsynth.capture.lens_grid is deprecated: use lfsynth.capture.ring_fold (fit_lattice) and "
    "lfsynth.capture.lattice (lattice_points)",
    DeprecationWarning,
    stacklevel=2,
)
