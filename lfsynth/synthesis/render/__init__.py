"""Renderers: the neutral scene through Mitsuba 3 or Blender/Cycles into lfsynth HDF5.

Backends import their renderer lazily; importing this package loads neither Mitsuba nor bpy.
"""

from lfsynth.synthesis.render.pipeline import BACKENDS, RenderSettings, render_lightfield, view_seed

__all__ = ["BACKENDS", "RenderSettings", "render_lightfield", "view_seed"]
