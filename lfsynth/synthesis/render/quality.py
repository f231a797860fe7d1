"""One quality knob: ``--quality draft|benchmark``, the sampling settings each stands for.

``benchmark`` is defined by the estimators, not by a noise figure: a light field is at benchmark
quality when the ``st``, ``stereo`` and ``double`` metrics (MSE×100 and BadPix0.07, layer 0, all
pixels of full views) move by less than :data:`STABLE_CHANGE` (relative) when its samples are
quadrupled, measured by ``benchmarks/quality.py`` (docs/rendering.md, "One quality knob").
The preset renders every view with adaptive sampling
(:mod:`lfsynth.synthesis.render.adaptive`) to 0.5 DN, and it does not meet that definition yet for
the structure tensor: its BadPix0.07 moves by 25% from 2 to 1 DN on ``default`` and by 24% from
0.5 to 0.25 DN on ``lambertian_small`` (``stereo``'s by 9% and 0.5%). Neither the denoiser nor the
cross-view mean is part of it: both keep the metrics off the converged reference's by more than
10% (the denoiser's bias, the cross-view mean's interpolation blur).

``draft`` is a quick look: a fixed few samples, denoised. Its light fields say so
(``/meta/render`` ``settings.quality``, ``lfsynth info``); they are not meant for estimator
tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Quality(StrEnum):
    """The named qualities (``RenderSettings.quality``, ``--quality``)."""

    DRAFT = "draft"
    BENCHMARK = "benchmark"


#: Relative change of every estimator metric, when the samples are quadrupled, under which a light
#: field is at benchmark quality.
STABLE_CHANGE = 0.05


@dataclass(frozen=True)
class QualityPreset:
    """The sampling settings of a named quality (fields as in
    :class:`~lfsynth.synthesis.render.pipeline.RenderSettings`)."""

    spp: int
    noise_target: float | None
    max_spp: int
    denoise: bool
    cross_view: bool = False

    def settings(self) -> dict:
        """The preset as keywords of ``RenderSettings``."""
        return {
            "spp": self.spp,
            "noise_target": self.noise_target,
            "max_spp": self.max_spp,
            "denoise": self.denoise,
            "cross_view": self.cross_view,
        }

    def differs(self, **given) -> list[str]:
        """The names of the ``given`` settings (keywords of :meth:`settings`) that differ from
        the preset's."""
        return [name for name, value in given.items() if value != getattr(self, name)]


#: What each quality renders. Benchmark: 16 samples a pixel first, then rounds over the pixels
#: above 0.5 DN (8-bit sRGB, 99% of each view's pixels) up to 16384 samples; draft: 8 samples,
#: denoised.
PRESETS = {
    Quality.DRAFT: QualityPreset(spp=8, noise_target=None, max_spp=4096, denoise=True),
    Quality.BENCHMARK: QualityPreset(spp=16, noise_target=0.5, max_spp=16384, denoise=False),
}


def preset(quality: str) -> QualityPreset:
    """The preset of ``quality`` (``draft`` or ``benchmark``); ValueError naming both otherwise."""
    if quality not in tuple(Quality):
        raise ValueError(f"quality must be one of {', '.join(Quality)}, got {quality!r}")
    return PRESETS[Quality(quality)]
