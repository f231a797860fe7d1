"""Samples where the noise is: a view rendered in rounds, each round only over the pixels whose
measured noise is still above the target.

The first round renders every pixel ``plan.spp`` times (both halves). After each round the noise
map (:func:`lfsynth.synthesis.render.mc_noise.noise_map_dn`, per-pixel sample counts) predicts,
by the ``1 / sqrt(samples)`` law, how many samples each pixel needs; every pixel above the target
gets the difference in the next round (at least ``MIN_GROWTH``, at most ``MAX_GROWTH`` times what
it has, as in :mod:`lfsynth.synthesis.render.sampling`, never beyond ``plan.max_spp``), split
equally between the halves. The view is done when
:data:`~lfsynth.synthesis.render.mc_noise.TARGET_QUANTILE` of its pixels meet the target, as with
uniform rounds (:func:`lfsynth.synthesis.render.sampling.render_block`), so both stop by the same
rule and differ only in where the samples went. Without a target there is one round: ``plan.spp``
samples everywhere, both halves in one call.

A renderer with an adaptive sampler of its own (Cycles) is driven by the same measured noise
instead (:func:`render_threshold_rounds`): each round sets its threshold, and the samples of all
rounds are summed per pixel.

Where a pixel's next samples go depends on its earlier ones, so its mean is not exactly unbiased;
the noise map averages the variance over a window (7×7 px, 3 channels), so one unlucky sample
barely changes a pixel's share (docs/rendering.md, "Adaptive sampling").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lfsynth.synthesis.render.mc_noise import TARGET_QUANTILE, noise_map_dn
from lfsynth.synthesis.render.sampling import (
    MARGIN,
    MAX_GROWTH,
    MIN_GROWTH,
    SamplingPlan,
    ViewImage,
    apply_denoiser,
    pass_seed,
    view_image,
)

#: The most rounds a view takes (a safeguard: growth of at least MIN_GROWTH reaches 4096 spp from 2
#: in 35 rounds, and every round more than the one before).
MAX_ROUNDS = 40


def render_adaptive(
    render_sums: Callable[[np.ndarray, np.ndarray, int], np.ndarray],
    shape: tuple[int, int],
    plan: SamplingPlan,
    seed: int,
    denoiser: Callable | None = None,
    undenoised: np.ndarray | None = None,
    guides: dict | None = None,
) -> ViewImage:
    """Render one view to the plan, each round over the pixels still above the target.

    Args:
        render_sums: ``render_sums(pixels, counts, seed)``: for int [P] flat pixel indices and
            int [2, P] samples per half, float64 [2, P, 3] sums of their samples' linear radiance
            (:func:`lfsynth.synthesis.render.mitsuba_pixels.render_pixel_sums`).
        shape: the view's (Y, X) in px.
        seed: the view's seed; round ``r`` renders with ``pass_seed(seed, r, 0)``.
        denoiser, undenoised, guides: as in :func:`lfsynth.synthesis.render.sampling.render_block`
            for one view (``guides`` its ``{"albedo", "normal"}``).

    Returns:
        The view, with ``spp`` the most samples a pixel got, ``spp_mean`` their mean and
        ``spp_map`` uint32 [Y, X] every pixel's.
    """
    rows, cols = shape
    size = rows * cols
    sums = np.zeros((2, size, 3), np.float64)
    counts = np.zeros((2, size), np.int64)
    pixels = np.arange(size, dtype=np.int64)
    first_a = plan.spp // 2 if plan.spp >= 2 else plan.spp
    add = np.array([[first_a], [plan.spp - first_a]], np.int64).repeat(size, axis=1)
    noise = None
    rounds = 0
    while True:
        sums[:, pixels] += render_sums(pixels, add, pass_seed(seed, rounds, 0))
        counts[:, pixels] += add
        rounds += 1
        if counts[1].min() == 0:  # one sample: nothing to measure noise against
            break
        noise = _noise(sums, counts, shape, plan, denoiser, undenoised, guides)
        if plan.noise_target is None or rounds >= MAX_ROUNDS:
            break
        if float(np.quantile(noise, TARGET_QUANTILE)) <= plan.noise_target:
            break
        pixels, more = next_samples(plan, counts.sum(axis=0), noise.ravel())
        if pixels.size == 0:  # every noisy pixel is at max_spp
            break
        add = np.stack([more, more])
    total = counts.sum(axis=0)
    mean = {"color": (sums.sum(axis=0) / total[:, None]).reshape(rows, cols, 3).astype(np.float32)}
    mean.update(guides or {})
    return view_image(mean, None, total.reshape(shape), noise, rounds, plan, denoiser, undenoised)


def next_samples(
    plan: SamplingPlan, total: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The pixels of the next round and the samples each gets per half.

    Args:
        total: int [N] samples every pixel has (both halves).
        noise: float [N] every pixel's noise (DN).

    Returns:
        int [P] flat indices of the pixels above ``plan.noise_target`` with room below
        ``plan.max_spp``, and int [P] samples per half for each: the ``1 / sqrt(samples)`` law's
        prediction with :data:`MARGIN`, at least :data:`MIN_GROWTH` and at most :data:`MAX_GROWTH`
        times what it has, never beyond ``plan.max_spp``.
    """
    over = (noise > plan.noise_target) & (total + 2 <= plan.max_spp)
    pixels = np.flatnonzero(over)
    have = total[pixels].astype(np.float64)
    wanted = have * (noise[pixels] / plan.noise_target) ** 2 * MARGIN
    wanted = np.clip(wanted, np.ceil(have * MIN_GROWTH), have * MAX_GROWTH)
    wanted = np.minimum(np.ceil(wanted - 1e-9), plan.max_spp)  # 440.00000000000006 is 440
    more = np.maximum(np.ceil((wanted - have) / 2), 1).astype(np.int64)
    return pixels, np.minimum(more, (plan.max_spp - total[pixels]) // 2)


def _noise(
    sums: np.ndarray, counts: np.ndarray, shape, plan, denoiser, undenoised, guides
) -> np.ndarray:
    """float32 [Y, X] the noise map of the view as it stands (between its denoised halves when
    the plan denoises)."""
    halves = [
        (sums[i] / counts[i][:, None]).reshape(*shape, 3).astype(np.float32) for i in range(2)
    ]
    if plan.denoise:
        halves = [
            apply_denoiser({"color": half, **(guides or {})}, denoiser, undenoised)
            for half in halves
        ]
    return noise_map_dn(*halves, counts[0].reshape(shape), counts[1].reshape(shape))


#: Cycles' adaptive threshold of a first round, per DN of noise target. Cycles starts every round
#: afresh (its threshold judges that round's samples alone), so a second round repeats most of the
#: first's work: the first aims low. 48² views, target 2 DN: 0.004 per DN met it in one round
#: (1.4 DN, 482 spp mean on ``lambertian_small``), 0.008 took two (1.8 DN, 1039 spp mean).
THRESHOLD_PER_DN = 0.004

#: The most rounds of Cycles' own adaptive sampler a view takes.
MAX_THRESHOLD_ROUNDS = 6


def render_threshold_rounds(
    render_half: Callable[[float, int, int, int], dict],
    shape: tuple[int, int],
    plan: SamplingPlan,
    seed: int,
    denoiser: Callable | None = None,
    undenoised: np.ndarray | None = None,
) -> ViewImage:
    """Render one view to the plan with a renderer's own adaptive sampler (Cycles), driven by the
    same measured noise: each round renders both halves with the sampler's threshold, the
    samples of all rounds are summed per pixel, and the next round lowers the threshold by the
    ratio of target to measured noise, until the view meets the target as
    :func:`render_adaptive`'s do (or ``plan.max_spp`` or :data:`MAX_THRESHOLD_ROUNDS`).

    Args:
        render_half: ``render_half(threshold, samples, min_samples, seed)`` -> dict of ``color``
            [Y, X, 3], ``samples`` int [Y, X] (what each pixel got), ``depth`` and, with guides,
            ``albedo`` and ``normal`` (:meth:`BlenderRenderer.render_adaptive
            <lfsynth.synthesis.render.blender.BlenderRenderer.render_adaptive>`).
        shape: the view's (Y, X) in px.
        plan: its ``noise_target`` must be set.
    """
    if plan.noise_target is None:
        raise ValueError("threshold rounds need a noise target")
    sums: dict[str, np.ndarray] = {}
    counts = np.zeros((2, *shape), np.int64)
    threshold = plan.noise_target * THRESHOLD_PER_DN
    depth, noise, rounds = None, None, 0
    while rounds < MAX_THRESHOLD_ROUNDS:
        room = (plan.max_spp - int(counts.sum(axis=0).max())) // 2
        if room < 1:
            break
        least = min(room, max(plan.spp // 2, 1) if rounds == 0 else 1)
        for half in (0, 1):
            one = render_half(threshold, room, least, pass_seed(seed, rounds, half))
            weight = one["samples"][..., None].astype(np.float64)
            for key in ("color", "albedo", "normal"):
                if one.get(key) is not None:
                    total = sums.setdefault(key, np.zeros((2, *shape, 3)))
                    total[half] += np.asarray(one[key], np.float64) * weight
            counts[half] += one["samples"]
            depth = one.get("depth") if depth is None else depth
        rounds += 1
        halves = [
            {
                key: (total[i] / counts[i][..., None]).astype(np.float32)
                for key, total in sums.items()
            }
            for i in range(2)
        ]
        if plan.denoise:
            halves = [{"color": apply_denoiser(h, denoiser, undenoised)} for h in halves]
        noise = noise_map_dn(halves[0]["color"], halves[1]["color"], counts[0], counts[1])
        worst = float(np.quantile(noise, TARGET_QUANTILE))
        if worst <= plan.noise_target:
            break
        threshold *= plan.noise_target / worst / MARGIN
    total = counts.sum(axis=0)
    mean = {
        key: (both.sum(axis=0) / total[..., None]).astype(np.float32) for key, both in sums.items()
    }
    return view_image(mean, depth, total, noise, rounds, plan, denoiser, undenoised)
