"""Renderer-neutral materials. Colours are linear RGB in [0, 1] or a :class:`Texture`.

``roughness`` everywhere is the GGX ``alpha`` (Mitsuba's convention; Blender's "Roughness"
slider is ``sqrt(alpha)``). Each material has a ``material_class`` (a name of
:data:`lfsynth.core.schema.MATERIAL_CLASSES`) that ``/gt/material`` records and the ray caster uses:
``mirror`` hits get a reflected second layer, ``glass`` hits a transmitted one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from lfsynth.synthesis.scene.textures import Texture

Color = "tuple[float, float, float] | Texture"


def _color(name: str, value, upper: float | None = 1.0):
    if isinstance(value, Texture):
        if upper is not None and value.max > upper + 1e-6:
            raise ValueError(f"{name}: texture values must be <= {upper}, max is {value.max:.3g}")
        return value
    rgb = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,))
    if not np.all(np.isfinite(rgb)) or rgb.min() < 0 or (upper is not None and rgb.max() > upper):
        bound = f"[0, {upper:g}]" if upper is not None else ">= 0"
        raise ValueError(f"{name} must be an RGB triple in {bound}, got {value}")
    return tuple(float(c) for c in rgb)


def _max(value) -> float:
    return value.max if isinstance(value, Texture) else max(value)


def _unit(name: str, value: float, lo: float = 0.0, hi: float = 1.0) -> float:
    value = float(value)
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}], got {value}")
    return value


def _ior(value: float, relative: bool = False) -> float:
    """A finite index of refraction >= 1, or with ``relative`` any finite one > 0 (the index
    relative to the air around the object: below 1 for a medium less dense than that)."""
    value = float(value)
    if relative and not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"ior must be a finite number > 0, got {value}")
    if not relative and not (math.isfinite(value) and value >= 1.0):
        raise ValueError(f"ior must be >= 1, got {value}")
    return value


class _Material:
    material_class = "none"

    def describe(self) -> dict:
        """JSON description: ``type`` and every parameter (textures by how they were made)."""
        out = {"type": type(self).__name__.lower(), "class": self.material_class}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = value.describe() if isinstance(value, Texture) else value
        return out


@dataclass(frozen=True, eq=False)
class Diffuse(_Material):
    """Lambertian reflector with albedo ``color``."""

    color: Color = (0.5, 0.5, 0.5)
    material_class = "diffuse"

    def __post_init__(self):
        object.__setattr__(self, "color", _color("color", self.color))


@dataclass(frozen=True, eq=False)
class Glossy(_Material):
    """Plastic: a diffuse base ``color`` under a dielectric coat of ``ior`` and ``roughness`` (0 =
    smooth)."""

    color: Color = (0.5, 0.5, 0.5)
    roughness: float = 0.1
    ior: float = 1.5
    material_class = "glossy"

    def __post_init__(self):
        object.__setattr__(self, "color", _color("color", self.color))
        object.__setattr__(self, "roughness", _unit("roughness", self.roughness))
        object.__setattr__(self, "ior", _ior(self.ior))


@dataclass(frozen=True, eq=False)
class Mirror(_Material):
    """A smooth mirror seen as ``base + alpha * reflection`` (the two-layer appearance model).

    ``alpha`` in [0, 1] is the reflectivity, ``base`` the diffuse colour of the surface itself;
    energy conservation needs ``max(base) + alpha <= 1``.
    """

    alpha: float = 1.0
    base: Color = (0.0, 0.0, 0.0)
    material_class = "mirror"

    def __post_init__(self):
        object.__setattr__(self, "alpha", _unit("alpha", self.alpha))
        object.__setattr__(self, "base", _color("base", self.base))
        if _max(self.base) + self.alpha > 1.0 + 1e-9:
            raise ValueError(
                f"mirror: max(base) + alpha must be <= 1, got {_max(self.base):.3g} + "
                f"{self.alpha:.3g}"
            )


@dataclass(frozen=True, eq=False)
class RoughConductor(_Material):
    """A rough metal with reflectance ``color`` and GGX ``roughness`` (> 0)."""

    color: Color = (0.9, 0.9, 0.9)
    roughness: float = 0.2
    material_class = "glossy"

    def __post_init__(self):
        object.__setattr__(self, "color", _color("color", self.color))
        object.__setattr__(self, "roughness", _unit("roughness", self.roughness))
        if self.roughness == 0:
            raise ValueError("rough conductor: roughness must be > 0 (use Mirror for a smooth one)")


@dataclass(frozen=True, eq=False)
class Glass(_Material):
    """Thick, smooth glass (a closed mesh) with index of refraction ``ior`` > 0 relative to the air
    around it (below 1 it acts like a bubble: a diverging lens)."""

    ior: float = 1.5
    material_class = "glass"

    def __post_init__(self):
        object.__setattr__(self, "ior", _ior(self.ior, relative=True))


@dataclass(frozen=True, eq=False)
class ThinGlass(_Material):
    """A thin glass pane (one sheet) of ``ior``; ``tint`` scales its transmission (a texture for
    dirt)."""

    ior: float = 1.5
    tint: Color = (1.0, 1.0, 1.0)
    material_class = "glass"

    def __post_init__(self):
        object.__setattr__(self, "ior", _ior(self.ior))
        object.__setattr__(self, "tint", _color("tint", self.tint))


@dataclass(frozen=True, eq=False)
class Emitter(_Material):
    """A light-emitting surface of linear ``radiance`` (W/(m²·sr) per channel) that reflects
    nothing."""

    radiance: tuple[float, float, float] = (10.0, 10.0, 10.0)
    material_class = "emitter"

    def __post_init__(self):
        object.__setattr__(self, "radiance", _color("radiance", self.radiance, upper=None))


MATERIALS = {
    cls.__name__.lower(): cls
    for cls in (Diffuse, Glossy, Mirror, RoughConductor, Glass, ThinGlass, Emitter)
}


def make_material(kind: str, **params) -> _Material:
    """A material by type name (``diffuse``, ``glossy``, ``mirror``, ``roughconductor``, ``glass``,
    ``thinglass``, ``emitter``); unknown types or parameters raise ValueError naming the known
    ones."""
    cls = MATERIALS.get(kind.lower())
    if cls is None:
        raise ValueError(f"unknown material {kind!r}; known: {', '.join(MATERIALS)}")
    known = [f.name for f in fields(cls)]
    unknown = [k for k in params if k not in known]
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {unknown} for material {kind!r}; known: {', '.join(known)}"
        )
    return cls(**params)


def optics_of(material) -> tuple[str, float]:
    """``(optics, ior)`` of a scene material (:data:`lfsynth.core.raycast.OPTICS`)."""
    if isinstance(material, Mirror):
        return "mirror", 1.0
    if isinstance(material, Glass):
        return "thick", float(material.ior)
    if isinstance(material, ThinGlass):
        return "thin", float(material.ior)
    return "opaque", 1.0
