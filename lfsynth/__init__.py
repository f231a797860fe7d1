"""lfsynth: light-field datasets with exact ground truth.

The core: :class:`CameraGrid` (camera-grid model), :func:`open` / :class:`LightField` (lazy HDF5
reader), :class:`LightFieldWriter` (atomic, resumable writer), :func:`validate`. Renderer
backends (bpy, Mitsuba) load lazily; importing lfsynth imports neither.
"""

from lfsynth import _renamed  # noqa: F401 - installs the deprecated module aliases
from lfsynth.core import __version__
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField, open
from lfsynth.core.validate import validate
from lfsynth.core.writer import LightFieldWriter

__all__ = [
    "CameraGrid",
    "InputError",
    "LightField",
    "LightFieldWriter",
    "open",
    "validate",
    "__version__",
]
