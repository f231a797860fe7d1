"""The core layer: the light-field file format and what every other layer stands on.

The camera-grid model (:mod:`~lfsynth.core.camera`), the HDF5 format (reader
:mod:`~lfsynth.core.lightfield`, writer :mod:`~lfsynth.core.writer`, :mod:`~lfsynth.core.validate`,
names in :mod:`~lfsynth.core.schema`), bounds on inputs (:mod:`~lfsynth.core.limits`), the output
policy (:mod:`~lfsynth.core.outputs`, :mod:`~lfsynth.core.h5write`, :mod:`~lfsynth.core.job`),
errors, JSON text, paths and signals, the PFM/PNG codecs, benchmark regions, triangle meshes and
the ground-truth ray caster with its specular paths. It imports nothing else of lfsynth
(docs/layers.md).
"""

__version__ = "0.1.0"
