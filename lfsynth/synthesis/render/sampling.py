"""How many samples a view gets: a fixed count, or as many as a noise target needs; and the rounds
over whole views, for renderers that cannot sample chosen pixels (batch mode, ``--sampler``,
Cycles without a target). Mitsuba's pixel path has rounds of its own
(:mod:`lfsynth.synthesis.render.adaptive`), on the same plan and rules.

Every view is rendered as two independent halves (each its own seeds), so that its noise is measured
(:mod:`lfsynth.synthesis.render.mc_noise`). A half's samples go to the renderer in as few calls as
it takes (``call_counts``: a fixed ``--spp 16`` is one Mitsuba call of 8 per half), or in perfect
squares (:func:`square_passes`) where its sampler stratifies in squares. With a noise target the
halves grow in rounds: after each round the measured noise predicts, by the ``1 / sqrt(samples)``
law of Monte Carlo estimates, how many samples the target needs, and the next round renders the
difference (at least 25% more, at most 16× as many, never beyond ``max_spp``). With denoising the
noise is that of the denoised image, measured between the two denoised halves; the view is the
denoised mean of both halves, with the albedo and normal guides rendered once per view, or averaged
alike where they come with every pass (:mod:`lfsynth.synthesis.render.denoise`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lfsynth.synthesis.render.mc_noise import NoiseFigures, noise_map_dn

#: Growth of the sample count per round: at least this factor (few tiny rounds) ...
MIN_GROWTH = 1.25
#: ... at most this one (a bad first estimate cannot overshoot by much).
MAX_GROWTH = 16.0
#: Rounds aim this much beyond the predicted count (the prediction is an estimate itself).
MARGIN = 1.1


@dataclass(frozen=True)
class SamplingPlan:
    """How many samples a view gets.

    Attributes:
        spp: the fixed sample count, or the first round's when ``noise_target`` is set (> 0).
        noise_target: 8-bit sRGB DN that :data:`~lfsynth.synthesis.render.mc_noise.TARGET_QUANTILE`
            of each view's pixels must stay under (> 0), or None for the fixed ``spp``.
        max_spp: the most samples a view gets while aiming at ``noise_target`` (>= ``spp``).
        denoise: OpenImageDenoise with albedo and normal guides on every view.
    """

    spp: int = 16
    noise_target: float | None = None
    max_spp: int = 4096
    denoise: bool = False

    def __post_init__(self):
        if int(self.spp) != self.spp or self.spp < 1:
            raise ValueError(f"spp must be a positive integer, got {self.spp}")
        if self.noise_target is not None:
            if not (math.isfinite(self.noise_target) and self.noise_target > 0):
                raise ValueError(
                    "the noise target must be a positive number of 8-bit DN, got "
                    f"{self.noise_target}"
                )
            if self.spp < 2:
                raise ValueError(
                    "a noise target needs at least 2 samples in the first round (one per half)"
                )
        if int(self.max_spp) != self.max_spp or self.max_spp < self.spp:
            raise ValueError(
                f"max spp ({self.max_spp}) must be an integer no smaller than the first round's "
                f"{self.spp} spp"
            )


@dataclass
class ViewImage:
    """One rendered view as the job receives it.

    Attributes:
        linear: float32 [Y, X, 3] linear radiance (denoised when the plan says so).
        depth: float32 [Y, X] the renderer's own depth (Cycles' Z pass) or None.
        spp: samples it got (both halves).
        noise: its noise figures (DN); NaN for a one-sample view.
        noise_map: float32 [Y, X] per-pixel noise (DN), or None for a one-sample view.
        rounds: render rounds it took.
        denoised: bool [Y, X] pixels the denoiser changed, or None without denoising.
        spp_mean: the mean samples per pixel (``spp`` where every pixel got as many).
        spp_map: uint32 [Y, X] samples every pixel got (adaptive sampling), or None where every
            pixel got ``spp``.
    """

    linear: np.ndarray
    depth: np.ndarray | None
    spp: int
    noise: NoiseFigures
    noise_map: np.ndarray | None
    rounds: int
    denoised: np.ndarray | None = None
    spp_mean: float | None = None
    spp_map: np.ndarray | None = None

    def __post_init__(self):
        if self.spp_mean is None:
            self.spp_mean = float(self.spp)


def pass_seed(seed: int, round_index: int, half: int, index: int = 0) -> int:
    """The seed of one render call: independent for every round, half and pass of a view's seed."""
    return int(np.random.SeedSequence([int(seed), round_index, half, index]).generate_state(1)[0])


def square_passes(n: int) -> list[int]:
    """``n`` samples as render calls of perfect-square counts (a stratified sampler per call):
    equal squares where at most 4 of them make ``n`` (8 = 4 + 4, 32 = 16 + 16), else the largest
    squares first (6 = 4 + 1 + 1)."""
    for k in range(math.isqrt(n), 0, -1):
        if n % (k * k) == 0 and n // (k * k) <= 4:
            return [k * k] * (n // (k * k))
    out = []
    while n:
        out.append(math.isqrt(n) ** 2)
        n -= out[-1]
    return out


class _Half:
    """Running sums of one half's passes, per view of a block."""

    def __init__(self):
        self.n = 0
        self.sums: list[dict[str, np.ndarray]] = []

    def add(self, passes: Sequence[dict], spp: int) -> None:
        if not self.sums:
            self.sums = [
                {
                    k: np.asarray(p[k], np.float64) * spp
                    for k in ("color", "albedo", "normal")
                    if p.get(k) is not None
                }
                for p in passes
            ]
        else:
            for total, p in zip(self.sums, passes):
                for k in total:
                    total[k] += np.asarray(p[k], np.float64) * spp
        self.n += spp

    def mean(self, i: int, key: str = "color") -> np.ndarray:
        return (self.sums[i][key] / self.n).astype(np.float32)


def render_block(
    render_pass: Callable[[int, int], Sequence[dict]],
    plan: SamplingPlan,
    seed: int,
    denoiser: Callable | None = None,
    undenoised: Sequence[np.ndarray | None] | None = None,
    guides: Sequence[dict] | None = None,
    call_counts: Callable[[int], list[int]] = square_passes,
) -> list[ViewImage]:
    """Render a block of views (one, or a batch row) to the plan.

    Args:
        render_pass: ``render_pass(spp, seed)`` renders every view of the block once and returns a
            dict per view: ``color`` float [Y, X, 3] linear, and optionally ``depth`` [Y, X],
            ``albedo`` and ``normal`` [Y, X, 3] (the denoiser's guides).
        seed: the block's seed; each call gets :func:`pass_seed` of it.
        denoiser: ``denoiser(color, albedo, normal) -> color``, used when ``plan.denoise``.
        undenoised: per view, bool [Y, X] pixels that keep the plain mean of their samples when
            denoising (mirrors and glass: the denoiser's guides do not see what they show), or None.
        guides: per view ``{"albedo", "normal"}`` rendered once for the whole block (both halves
            and the result are denoised with them); None = the means of the passes' own guides.
        call_counts: ``call_counts(spp) -> [spp, ...]``, a half's samples of a round as render
            calls (the renderer's, e.g. one call where its sampler takes any count).

    Returns:
        A :class:`ViewImage` per view; the block stops when its noisiest view meets the target.
    """
    halves = [_Half(), _Half()]
    depths: list = []
    spp_a = plan.spp // 2 if plan.spp >= 2 else plan.spp
    spp_b = plan.spp - spp_a
    rounds = 0
    while True:
        for half, spp in ((0, spp_a), (1, spp_b)):
            for index, count in enumerate(call_counts(spp) if spp else []):
                passes = render_pass(count, pass_seed(seed, rounds, half, index))
                if not depths:
                    depths = [p.get("depth") for p in passes]
                halves[half].add(passes, count)
        rounds += 1
        count = len(halves[0].sums)
        if halves[1].n == 0:  # one sample: nothing to measure noise against
            maps = [None] * count
            break
        keep = list(undenoised) if undenoised is not None else [None] * count
        pairs = [
            (
                _finished(halves[0], i, plan, denoiser, keep[i], guides),
                _finished(halves[1], i, plan, denoiser, keep[i], guides),
            )
            for i in range(count)
        ]
        maps = [noise_map_dn(a, b, halves[0].n, halves[1].n) for a, b in pairs]
        total = halves[0].n + halves[1].n
        if plan.noise_target is None or total >= plan.max_spp:
            break
        worst = max(NoiseFigures.of(m).p99 for m in maps)
        if worst <= plan.noise_target:
            break
        spp_a, spp_b = next_round(plan, total, worst)
    return _assembled(halves, depths, maps, rounds, plan, denoiser, undenoised, guides)


def next_round(plan: SamplingPlan, total: int, worst: float) -> tuple[int, int]:
    """The samples of each half in the next round, after ``total`` samples left the noisiest
    view at ``worst`` DN: the ``1 / sqrt(samples)`` law's prediction (with :data:`MARGIN`), at
    least :data:`MIN_GROWTH` and at most :data:`MAX_GROWTH` times ``total`` in all, never beyond
    ``plan.max_spp``."""
    wanted = total * (worst / plan.noise_target) ** 2 * MARGIN
    target_total = min(
        plan.max_spp,
        max(math.ceil(total * MIN_GROWTH), min(math.ceil(wanted), int(total * MAX_GROWTH))),
    )
    # one stratified call per half and round: the same perfect square for both halves,
    # rounded up to the wanted count but never beyond max_spp
    extra, room = target_total - total, plan.max_spp - total
    side = math.isqrt(max(extra, 2) // 2)
    side += 2 * side * side < extra
    while side > 1 and 2 * side * side > room:
        side -= 1
    spp_a = spp_b = side * side
    if 2 * spp_a > room:  # one sample left below max_spp
        spp_a, spp_b = room, 0
    return spp_a, spp_b


def _assembled(
    halves: list[_Half], depths: list, maps: list, rounds: int, plan, denoiser, undenoised, guides
) -> list[ViewImage]:
    """The :class:`ViewImage` of every view of a block: the mean of both halves (denoised when
    the plan says so) with its noise figures."""
    total = halves[0].n + halves[1].n
    keep = list(undenoised) if undenoised is not None else [None] * len(halves[0].sums)
    out = []
    for i in range(len(halves[0].sums)):
        both = {
            k: (
                (halves[0].sums[i][k] + (halves[1].sums[i][k] if halves[1].n else 0.0)) / total
            ).astype(np.float32)
            for k in halves[0].sums[i]
        }
        both.update(guides[i] if guides else {})
        out.append(view_image(both, depths[i], total, maps[i], rounds, plan, denoiser, keep[i]))
    return out


def view_image(
    mean: dict, depth, total, noise, rounds: int, plan: SamplingPlan, denoiser, undenoised
) -> ViewImage:
    """The :class:`ViewImage` of a finished view (whole-view rounds and
    :mod:`lfsynth.synthesis.render.adaptive`'s alike).

    Args:
        mean: ``color`` float32 [Y, X, 3], the mean of the view's samples, and any guides.
        depth: the renderer's depth [Y, X] or None.
        total: the samples every pixel got: one int, or int [Y, X] per pixel.
        noise: float32 [Y, X] its noise map, or None (one sample).
        undenoised: bool [Y, X] pixels that keep the plain mean when denoising, or None.

    Returns:
        ``mean`` denoised when the plan says so, with its noise figures and samples (``spp_map``
        only for per-pixel counts).
    """
    linear = apply_denoiser(mean, denoiser, undenoised) if plan.denoise else mean["color"]
    denoised = None
    if plan.denoise:
        denoised = (
            np.ones(linear.shape[:2], bool) if undenoised is None else ~np.asarray(undenoised, bool)
        )
    return ViewImage(
        linear=linear,
        depth=depth,
        spp=int(np.max(total)),
        noise=NoiseFigures.of(noise) if noise is not None else NoiseFigures.unknown(),
        noise_map=noise,
        rounds=rounds,
        denoised=denoised,
        spp_mean=float(np.mean(total)),
        spp_map=np.asarray(total, np.uint32) if np.ndim(total) else None,
    )


def _finished(half: _Half, i: int, plan: SamplingPlan, denoiser, keep, guides) -> np.ndarray:
    """View ``i`` of one half as it would be delivered (denoised when the plan says so)."""
    if not plan.denoise:
        return half.mean(i)
    return apply_denoiser(
        {**{k: half.mean(i, k) for k in half.sums[i]}, **(guides[i] if guides else {})},
        denoiser,
        keep,
    )


def apply_denoiser(images: dict, denoiser, keep: np.ndarray | None) -> np.ndarray:
    """float32 [Y, X, 3]: ``denoiser`` on ``images["color"]`` with its ``albedo`` and ``normal``
    guides, the plain color kept where ``keep`` (bool [Y, X]) is set."""
    if denoiser is None:
        raise ValueError("the plan denoises but no denoiser was given")
    out = denoiser(images["color"], images.get("albedo"), images.get("normal"))
    if keep is not None:
        out = np.where(keep[..., None], images["color"], out)
    return out
