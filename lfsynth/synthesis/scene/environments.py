"""Named image-based lighting: the CC0 HDR environments that the bpy wheel ships.

Blender's wheel carries eight equirectangular HDRIs of 1024×512 px
(``datafiles/studiolights/world``: city, courtyard, forest, interior, night, studio, sunrise,
sunset; CC0, made by Greg Zaal from Poly Haven originals, as the folder's ``license.txt`` says).
:func:`environment` turns one into an :class:`~lfsynth.synthesis.scene.lights.ImageEnvironment`
standing upright in lfsynth's z-up world: the image's up axis (the environment frame's +y) along
world +z, the image's centre column looking along world +y at rotation 0, turned about +z by
``rotation_deg`` (counter-clockwise seen from above). Both backends orient it identically (tested
against each other).
"""

from __future__ import annotations

import importlib.util
import math
import os

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.synthesis.scene.lights import ImageEnvironment
from lfsynth.synthesis.scene.textures import Texture


def environment_dir() -> str:
    """The folder of the bundled environments inside the installed bpy wheel (bpy not imported)."""
    import glob

    spec = importlib.util.find_spec("bpy")  # once bpy is imported: its scripts/modules package
    starts = (
        list(spec.submodule_search_locations or [])
        + ([os.path.dirname(spec.origin)] if spec and spec.origin else [])
        if spec
        else []
    )
    for start in starts:
        folder = os.path.abspath(start)
        for _ in range(5):  # .../bpy, or .../bpy/5.0/scripts/modules/bpy: up to the wheel's root
            found = sorted(
                glob.glob(os.path.join(folder, "*", "datafiles", "studiolights", "world"))
            )
            if found:
                return found[-1]
            folder = os.path.dirname(folder)
    raise InputError(
        "--environment",
        "the bpy wheel's studio lights (datafiles/studiolights/world) are not installed",
    )


def environment_names() -> list[str]:
    """Names of the bundled environments, sorted."""
    return sorted(f[:-4] for f in os.listdir(environment_dir()) if f.endswith(".exr"))


def parse_environment(text: str) -> tuple[str, float]:
    """``NAME`` or ``NAME:ROTATION_DEG`` -> (name, rotation in degrees); InputError otherwise."""
    name, _, rotation = text.partition(":")
    if name not in environment_names():
        raise InputError(
            "--environment",
            f"{name!r}: no such environment; known: {', '.join(environment_names())}",
        )
    try:
        degrees = float(rotation) if rotation else 0.0
    except ValueError:
        raise InputError(
            "--environment", f"{text!r}: the rotation after ':' is a number of degrees"
        ) from None
    if not math.isfinite(degrees):
        raise InputError("--environment", f"{text!r}: the rotation must be finite")
    return name, degrees


def world_from_env(rotation_deg: float = 0.0) -> np.ndarray:
    """float64 [4, 4]: the environment frame (y up, Mitsuba's ``envmap``) upright in the z-up world,
    turned by ``rotation_deg`` about world +z."""
    # env y (up) -> world z; env +z (the image's centre column) -> world +y; env x -> world -x
    upright = np.array([[-1.0, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    a = math.radians(rotation_deg)
    turn = np.array(
        [
            [math.cos(a), -math.sin(a), 0, 0],
            [math.sin(a), math.cos(a), 0, 0],
            [0, 0, 1, 0],
            [0, 0, 0, 1],
        ]
    )
    return turn @ upright


def read_exr_rgb(path: str) -> np.ndarray:
    """float32 [Y, X, 3] linear RGB of an EXR file (first part), its size checked before
    decoding."""
    import OpenEXR

    with OpenEXR.File(path, header_only=True) as f:
        lo, hi = f.parts[0].header["dataWindow"]
        width, height = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
    limits.check_pixels(path, height, width)
    with OpenEXR.File(path) as f:
        channels = f.parts[0].channels
        if "RGB" in channels:
            rgb = np.asarray(channels["RGB"].pixels, np.float32)
        else:
            rgb = np.stack([np.asarray(channels[c].pixels, np.float32) for c in "RGB"], axis=-1)
    return np.ascontiguousarray(rgb[..., :3])


def environment(name: str, rotation_deg: float = 0.0, scale: float = 1.0) -> ImageEnvironment:
    """The bundled environment ``name`` as an image environment (radiance × ``scale``)."""
    if name not in environment_names():
        raise ValueError(f"no environment {name!r}; known: {', '.join(environment_names())}")
    data = np.maximum(read_exr_rgb(os.path.join(environment_dir(), f"{name}.exr")), 0.0)
    texture = Texture(data, {"kind": "environment", "name": name})
    return ImageEnvironment(texture, float(scale), world_from_env(rotation_deg))
