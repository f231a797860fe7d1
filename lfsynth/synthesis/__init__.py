"""The synthesis layer: scenes, their renders and their ground truth.

The renderer-neutral scene model (:mod:`~lfsynth.synthesis.scene`), the two renderers
(:mod:`~lfsynth.synthesis.render`), the region masks of a generated scene
(:mod:`~lfsynth.synthesis.scene_regions`) and datasets of random scenes
(:mod:`~lfsynth.synthesis.dataset`); the scene library is :mod:`lfsynth.scenes`. It imports the
core and, to write the field's formats, the ingest layer's interop (docs/layers.md).
"""
