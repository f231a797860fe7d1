"""The format registry, like the renderer registry (:mod:`lfsynth.synthesis.render.backends`):
``register_importer(name)`` adds ``import_<format>(src, out_path, **options) -> str`` and
``register_exporter(name)`` adds ``export_<format>(lf, dst, **options) -> str``; :func:`importer`
and :func:`exporter` look one up, :func:`importer_names` and :func:`exporter_names` list them,
the built-in ones (:class:`Format`, registered by :mod:`lfsynth.interop.detect`) first.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum


class Format(StrEnum):
    """The built-in formats' names (``lfsynth import/export --format``)."""

    HCI2016 = "hci2016"
    HCI2013 = "hci2013"
    STANFORD = "stanford"
    FOLDER = "folder"
    ESLF = "eslf"


_IMPORTERS: dict[str, Callable] = {}
_EXPORTERS: dict[str, Callable] = {}


def _register(registry: dict[str, Callable], name: str) -> Callable[[Callable], Callable]:
    def decorate(fn: Callable) -> Callable:
        registry[str(name)] = fn
        return fn

    return decorate


def register_importer(name: str) -> Callable[[Callable], Callable]:
    """Decorator: register ``f(src, out_path, **options) -> str`` as the importer of ``name``."""
    return _register(_IMPORTERS, name)


def register_exporter(name: str) -> Callable[[Callable], Callable]:
    """Decorator: register ``f(lf, dst, **options) -> str`` as the exporter of ``name``."""
    return _register(_EXPORTERS, name)


def importer_names() -> tuple[str, ...]:
    """Formats that ``lfsynth import`` reads, the built-in ones first."""
    return tuple(_IMPORTERS)


def exporter_names() -> tuple[str, ...]:
    """Formats that ``lfsynth export`` writes, the built-in ones first."""
    return tuple(_EXPORTERS)


def importer(name: str) -> Callable:
    """The importer of format ``name``; ValueError naming the known ones otherwise."""
    if name not in _IMPORTERS:
        raise ValueError(f"unknown format {name!r}; known: {', '.join(_IMPORTERS)}")
    return _IMPORTERS[name]


def exporter(name: str) -> Callable:
    """The exporter of format ``name``; ValueError naming the known ones otherwise."""
    if name not in _EXPORTERS:
        raise ValueError(f"unknown format {name!r}; known: {', '.join(_EXPORTERS)}")
    return _EXPORTERS[name]


def imported_provenance(lf, fmt: str) -> dict:
    """The ``provenance`` metadata of the opened light field ``lf`` when it was imported from
    format ``fmt`` (what that importer recorded, for an exporter to write back), else ``{}``."""
    provenance = lf.meta("provenance")
    return provenance if provenance.get("format") == fmt else {}
