"""Ingest real captures (``lfsynth.capture``): gantry light fields (plenoptic raws to come).

:mod:`.rig` reads the rig manifest, :mod:`.calibrate` calibrates from ChArUco or chessboard
images, :mod:`.rectify` and :mod:`.gantry` estimate the stage orientation and rectify the views
into lfsynth HDF5 one at a time, :mod:`.simulate` renders synthetic captures with known truth.
"""
