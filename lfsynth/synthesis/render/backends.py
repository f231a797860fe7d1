"""The renderer contract and the backend registry.

A backend is a module that registers a factory with :func:`register_backend`: its name, the
dataclass of its own options (what only that renderer understands, e.g. Mitsuba's variant), and
what it can do (:class:`Capabilities`). The job (:mod:`lfsynth.synthesis.render.pipeline`) only
speaks :class:`Renderer`: one pass of ``spp`` samples over some views, with the denoiser's guides
and the renderer's own depth where the backend has them. Converting the neutral scene is each
backend's business, done per material and light class by ``functools.singledispatch`` functions, so
that a new material class fails loudly (``TypeError``) in every backend that lacks it (tested for
all).

Registering a backend::

    @register_backend(
        "mybackend",
        options=MyOptions,
        capabilities=Capabilities(batch=False, guides=True, depth_pass=False),
    )
    def make(scene, camera, settings):
        return MyRenderer(scene, camera, settings.options, guides=settings.denoise)
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from lfsynth.core.camera import CameraGrid

#: The modules that hold the built-in backends (imported on first use; they load their renderer
#: library only when a renderer is made).
BUILTIN_MODULES = ("lfsynth.synthesis.render.mitsuba", "lfsynth.synthesis.render.blender")


@dataclass(frozen=True)
class Capabilities:
    """What a backend can do.

    Attributes:
        batch: renders several views in one call (``render_pass`` with a row of views).
        guides: delivers the denoiser's albedo and normal guides (with every pass, or from
            ``render_guides``).
        depth_pass: delivers its own planar depth (compared with the ground truth).
        specular_guides: its guides see through mirrors and glass (the albedo and normal of what
            they show); without, the denoiser leaves mirror and glass pixels alone.
    """

    batch: bool = False
    guides: bool = False
    depth_pass: bool = False
    specular_guides: bool = False


@runtime_checkable
class Renderer(Protocol):
    """What the render job needs of a backend's renderer.

    ``render_pass(views, spp, seed)`` renders ``spp`` samples of every view in ``views`` (list of
    ``(v, h)``; one unless the backend can batch) and returns a dict per view: ``color`` float32
    [Y, X, 3] linear radiance; ``albedo``, ``normal`` [Y, X, 3] where a backend made with guides
    delivers them with every pass (Cycles); ``depth`` [Y, X] planar z (m) when the backend has a
    depth pass. A backend whose guides cost a render of their own offers
    ``render_guides(views, seed)`` instead (Mitsuba), called once per view. Renderers are context
    managers (``close`` frees what they hold: temporary files, the renderer's scene).
    """

    name: str
    camera: CameraGrid

    def render_pass(
        self, views: Sequence[tuple[int, int]], spp: int, seed: int
    ) -> list[dict[str, np.ndarray]]: ...

    def versions(self) -> dict: ...

    def close(self) -> None: ...

    def __enter__(self) -> Renderer: ...

    def __exit__(self, *exc) -> None: ...


@dataclass(frozen=True)
class Backend:
    """A registered backend: its factory ``make(scene, camera, settings) -> Renderer``, the
    dataclass of its options, and its capabilities."""

    name: str
    make: Callable[..., Renderer]
    options: type
    capabilities: Capabilities


_REGISTRY: dict[str, Backend] = {}


def register_backend(name: str, *, options: type, capabilities: Capabilities) -> Callable:
    """Decorator: register ``make(scene, camera, settings)`` as the factory of backend ``name``."""

    def decorate(make: Callable[..., Renderer]) -> Callable[..., Renderer]:
        _REGISTRY[name] = Backend(name, make, options, capabilities)
        return make

    return decorate


def _load_builtin() -> None:
    for module in BUILTIN_MODULES:
        importlib.import_module(module)


def backend_names() -> tuple[str, ...]:
    """Names of the registered backends, the built-in ones first."""
    _load_builtin()
    return tuple(_REGISTRY)


def backend(name: str) -> Backend:
    """The registered backend ``name``; ValueError naming the known ones otherwise."""
    _load_builtin()
    if name not in _REGISTRY:
        raise ValueError(f"unknown backend {name!r}; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]
