"""Ingest real captures (``lfsynth.capture``): gantry light fields and plenoptic raws.

Gantry ingest is in progress (the capture issue): the rig manifest (:mod:`.rig`), board
calibration (:mod:`.calibrate`), stage-rotation estimation and rectification (:mod:`.rectify`),
the streaming ingest (:mod:`.gantry`) and synthetic captures with known truth (:mod:`.simulate`)
exist; the CLI commands, the accuracy targets on synthetic captures and the benchmark do not yet.
"""
