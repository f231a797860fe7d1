"""The estimator registry, like the renderer registry (:mod:`lfsynth.synthesis.render.backends`):
``register_estimator(name)`` adds ``f(views, camera, **options) -> Estimate`` (see
:mod:`lfsynth.analysis.estimate`) under a CLI name, :func:`estimator` looks one up and
:func:`estimator_names` lists them, the built-in ones (:class:`Method`) first.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from enum import StrEnum


class Method(StrEnum):
    """The built-in estimators' names (``lfsynth estimate --method``)."""

    ST = "st"
    ST_REFOCUS = "st-refocus"
    DOUBLE = "double"
    STEREO = "stereo"


#: Methods that take a disparity search range (``--range``).
TAKES_RANGE = (Method.ST_REFOCUS, Method.STEREO)

_REGISTRY: dict[str, Callable] = {}


class _EstimatorTable(Mapping):
    """The registry as the mapping of lfsynth 0.1: read like a dict; an assignment still
    registers, with a DeprecationWarning (use :func:`register_estimator`)."""

    def __getitem__(self, name: str) -> Callable:
        return _REGISTRY[name]

    def __iter__(self):
        return iter(_REGISTRY)

    def __len__(self) -> int:
        return len(_REGISTRY)

    def __setitem__(self, name: str, fn: Callable) -> None:
        warnings.warn(
            "ESTIMATORS[name] = f is deprecated: use @register_estimator(name)",
            DeprecationWarning,
            stacklevel=2,
        )
        register_estimator(name)(fn)

    def __repr__(self) -> str:
        return f"ESTIMATORS({dict(_REGISTRY)!r})"


#: The registered estimators by name (``ESTIMATORS["st"](views, camera)``).
ESTIMATORS = _EstimatorTable()


def register_estimator(name: str) -> Callable[[Callable], Callable]:
    """Decorator: register ``f(views, camera, **options) -> Estimate`` as estimator ``name``."""

    def decorate(fn: Callable) -> Callable:
        _REGISTRY[str(name)] = fn
        return fn

    return decorate


def estimator_names() -> tuple[str, ...]:
    """Names of the registered estimators, the built-in ones first."""
    return tuple(_REGISTRY)


def estimator(name: str) -> Callable:
    """The registered estimator ``name``; ValueError naming the known ones otherwise."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown estimator {name!r}; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]
