"""Renderers: the neutral scene through Mitsuba 3 or Blender/Cycles into lfsynth HDF5.

Backends import their renderer lazily; importing this package loads neither Mitsuba nor bpy.
"""

from lfsynth._renamed import moved_child
from lfsynth.synthesis.render.pipeline import BACKENDS, RenderSettings, render_lightfield, view_seed

__all__ = ["BACKENDS", "RenderSettings", "render_lightfield", "view_seed"]


def __getattr__(name: str):
    """Children of this package's lfsynth 0.1 name that moved (deprecated aliases)."""
    return moved_child(__name__, name)
