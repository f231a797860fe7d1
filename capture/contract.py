"""The capture contract and the decoder registry.

A capture decoder turns what a real camera wrote into an lfsynth light field: its ``name``
(``gantry``, ``lytro``, ``raytrix``), the ``inputs`` it takes (paths, in order), and
``write(out, *inputs, overwrite=False, on_view=None, **options) -> (path, provenance)``, which
decodes the inputs and writes the light field ``out`` through a
:class:`lfsynth.core.job.LightFieldJob` (resumable; provenance in ``/meta/provenance``). The
built-in decoders wrap the ingest functions the command line calls (:func:`.gantry.ingest`,
:func:`.lytro.ingest_lytro`, :func:`.raytrix.ingest_raytrix`), so either way gives the same
file.

Using a decoder::

    path, provenance = decoder("lytro").write("out.h5", "raw.lfp", "white.lfp", views=9)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from lfsynth.capture.gantry import ingest
from lfsynth.capture.lytro import ingest_lytro
from lfsynth.capture.raytrix import ingest_raytrix


@runtime_checkable
class CaptureDecoder(Protocol):
    """What every capture decoder offers (see the module docstring)."""

    name: str
    inputs: tuple[str, ...]

    def write(
        self, out: str, *inputs: str, overwrite: bool = False, on_view=None, **options
    ) -> tuple[str, dict]: ...


@dataclass(frozen=True)
class IngestDecoder:
    """A decoder made of an ingest function ``ingest(*inputs, out, ...)``: the inputs first (as
    many as ``inputs`` names, optional ones last), then the output path, then keywords.

    Attributes:
        name: the decoder's name (the ``lfsynth capture`` action).
        inputs: names of the input paths, in the order ``write`` takes them.
        ingest: the ingest function.
        optional_inputs: names of the inputs given by keyword (e.g. Lytro's dark frame).
        summary: one line on what it decodes.
    """

    name: str
    inputs: tuple[str, ...]
    ingest: Callable[..., tuple[str, dict]]
    optional_inputs: tuple[str, ...] = ()
    summary: str = ""

    def write(
        self, out: str, *inputs: str, overwrite: bool = False, on_view=None, **options
    ) -> tuple[str, dict]:
        """Decode ``inputs`` into the light field ``out``; returns (path, provenance)."""
        if len(inputs) != len(self.inputs):
            raise TypeError(
                f"the {self.name} decoder takes {len(self.inputs)} input(s) "
                f"({', '.join(self.inputs)}), got {len(inputs)}"
            )
        return self.ingest(*inputs, out, overwrite=overwrite, on_view=on_view, **options)


_REGISTRY: dict[str, CaptureDecoder] = {}


def register_decoder(decoder: CaptureDecoder) -> CaptureDecoder:
    """Register ``decoder`` under its name (a later one of the same name replaces it)."""
    _REGISTRY[decoder.name] = decoder
    return decoder


register_decoder(
    IngestDecoder(
        "gantry",
        ("rig",),
        ingest,
        ("calibration",),
        "a camera on a translation stage: rig manifest, photos, calibration",
    )
)
register_decoder(
    IngestDecoder(
        "lytro",
        ("raw", "white"),
        ingest_lytro,
        ("dark_path",),
        "a lenslet (plenoptic 1.0) raw and its white image",
    )
)
register_decoder(
    IngestDecoder(
        "raytrix",
        ("raw", "calibration"),
        ingest_raytrix,
        ("white_path",),
        "a focused plenoptic (2.0) raw and its RayCalibData calibration",
    )
)


def decoder_names() -> tuple[str, ...]:
    """Names of the registered decoders, the built-in ones first."""
    return tuple(_REGISTRY)


def decoder(name: str) -> CaptureDecoder:
    """The registered decoder ``name``; ValueError naming the known ones otherwise."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown capture decoder {name!r}; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]
