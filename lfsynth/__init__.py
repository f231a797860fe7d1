"""lfsynth: light-field datasets with exact ground truth.

The core: :class:`CameraGrid` (camera-grid model), :func:`open` / :class:`LightField` (lazy HDF5
reader), :class:`LightFieldWriter` (atomic, resumable writer), :func:`validate`. Renderer
backends (bpy, Mitsuba) load lazily; importing lfsynth imports neither.
"""
__version__ = "0.1.0"

from .camera import CameraGrid
from .errors import InputError
from .lightfield import LightField, open
from .validate import validate
from .writer import LightFieldWriter

__all__ = ["CameraGrid", "InputError", "LightField", "LightFieldWriter", "open", "validate", "__version__"]
