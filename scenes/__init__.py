"""Scene scripts (``lfsynth.scenes``): one ``build(**params) -> Scene`` per module, procedural
assets only."""
