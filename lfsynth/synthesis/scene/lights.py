"""Lights without geometry: point, directional, constant and image environments.

Area lights are ordinary scene objects with an :class:`~lfsynth.synthesis.scene.materials.Emitter`
material (see :meth:`Scene.add_area_light`), so the ground truth sees them as surfaces.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lfsynth.synthesis.scene.materials import _color
from lfsynth.synthesis.scene.textures import Texture


@dataclass(frozen=True, eq=False)
class PointLight:
    """An isotropic point light at ``position`` (m) of radiant ``intensity`` (W/sr per channel)."""

    position: tuple[float, float, float]
    intensity: tuple[float, float, float] = (10.0, 10.0, 10.0)

    def __post_init__(self):
        object.__setattr__(self, "intensity", _color("intensity", self.intensity, upper=None))


@dataclass(frozen=True, eq=False)
class DirectionalLight:
    """A distant light shining along ``direction`` (world frame) with ``irradiance`` (W/m² per
    channel)."""

    direction: tuple[float, float, float]
    irradiance: tuple[float, float, float] = (3.0, 3.0, 3.0)

    def __post_init__(self):
        if not np.linalg.norm(self.direction) > 0:
            raise ValueError("directional light: direction must be non-zero")
        object.__setattr__(self, "irradiance", _color("irradiance", self.irradiance, upper=None))


@dataclass(frozen=True, eq=False)
class ConstantEnvironment:
    """Uniform light from every direction with ``radiance`` (W/(m²·sr) per channel)."""

    radiance: tuple[float, float, float] = (0.5, 0.5, 0.5)

    def __post_init__(self):
        object.__setattr__(self, "radiance", _color("radiance", self.radiance, upper=None))


@dataclass(frozen=True, eq=False)
class ImageEnvironment:
    """An equirectangular environment image, scaled by ``scale``; ``world_from_env`` orients it
    (the image's up axis is the environment frame's +y, as in Mitsuba's ``envmap``)."""

    texture: Texture
    scale: float = 1.0
    world_from_env: np.ndarray = field(default_factory=lambda: np.eye(4))


def describe(light) -> dict:
    """JSON description of a light."""
    out = {"type": type(light).__name__}
    for name, value in vars(light).items():
        out[name] = value.describe() if isinstance(value, Texture) else np.asarray(value).tolist()
    return out
