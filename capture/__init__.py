"""Ingest real captures (``lfsynth.capture``): gantry light fields and plenoptic raws.

Every decoder follows one contract (:mod:`.contract`: ``decoder(name).write(out, *inputs)``).
Gantry: :mod:`.rig` reads the rig manifest, :mod:`.photos` the photos, :mod:`.calibrate`
calibrates from ChArUco or chessboard images, :mod:`.rectify` and :mod:`.gantry` estimate the
stage orientation and rectify the views into lfsynth HDF5 one at a time. Micro-lens arrays:
:mod:`.lattice` is the one lens lattice model (hexagonal or square, fitted to a white image),
:mod:`.ring_fold` re-fits a lattice on a raw. Plenoptic 1.0: :mod:`.lfp` reads Lytro containers
and packed raws, :mod:`.lytro_raw` lenslet raws and their metadata, :mod:`.bayer` demosaics,
:mod:`.lytro` decodes raws into light fields. Plenoptic 2.0: :mod:`.raytrix_calibration` reads
Raytrix calibrations, :mod:`.raytrix_depth` measures each lens's virtual depth,
:mod:`.raytrix_focus` makes all-in-focus views, :mod:`.raytrix` ingests raws. :mod:`.store`
writes a decoded capture. Simulated captures with known truth are :mod:`lfsynth.simulation`.
"""
