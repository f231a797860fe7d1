"""Ingest real captures (``lfsynth.capture``): gantry light fields and plenoptic raws.

:mod:`.rig` reads the rig manifest, :mod:`.calibrate` calibrates from ChArUco or chessboard
images, :mod:`.rectify` and :mod:`.gantry` estimate the stage orientation and rectify the views
into lfsynth HDF5 one at a time, :mod:`.simulate` renders synthetic captures with known truth.
Plenoptic 1.0: :mod:`.lfp` reads Lytro containers and packed raws, :mod:`.lenslet` models and
calibrates hexagonal lenslet grids, :mod:`.lytro` decodes raws into light fields,
:mod:`.simulate_lytro` synthesises raws with known truth. Plenoptic 2.0: :mod:`.raytrix` reads
Raytrix-style calibrations and renders all-in-focus views, :mod:`.simulate_raytrix` synthesises
focused plenoptic raws.
"""
