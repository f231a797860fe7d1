"""Ingest real captures (``lfsynth.capture``): gantry light fields and plenoptic raws."""
