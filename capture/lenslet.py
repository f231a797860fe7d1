"""Deprecated module name (lfsynth 0.1): the lens lattice model is :mod:`lfsynth.capture.lattice`
(``LensletGrid`` is now :class:`~lfsynth.capture.lattice.LensLattice`). Kept for one release."""

from __future__ import annotations

import warnings

from lfsynth.capture.lattice import (  # noqa: F401 - the old names, re-exported
    SQRT3_2,
    LensLattice,
    LensletGrid,
    calibrate_white,
    micro_image_centres,
)

warnings.warn(
    "lfsynth.capture.lenslet is deprecated: use lfsynth.capture.lattice (LensLattice)",
    DeprecationWarning,
    stacklevel=2,
)
