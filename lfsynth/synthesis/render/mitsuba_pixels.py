"""Samples of chosen pixels of one view, both halves in one Mitsuba call.

``mitsuba.render`` renders every pixel of a film the same number of times. Adaptive sampling
(:mod:`lfsynth.synthesis.render.adaptive`) wants samples only where a view is still noisy, so this
module drives Mitsuba one level down, as ``mitsuba.render`` itself does: a wavefront of camera
rays for the chosen pixels — each pixel repeated once per sample, at a position inside it drawn
by the sampler — through the sensor's ``sample_ray_differential`` and the scene's integrator's
``sample``, and the radiance summed per pixel here. With the one-pixel box filter of
:func:`lfsynth.synthesis.render.mitsuba.film_dict` that is exactly what the film would hold: every
sample lands, with weight 1, in the pixel it was taken in (tested against ``mitsuba.render``).

Both halves of a view (:mod:`lfsynth.synthesis.render.mc_noise`) travel in the same launch with
their own samples, so a view costs one kernel launch a round rather than one per half and pass.
Each pixel's samples come in sets (:data:`SETS`): 16 of Mitsuba's ``multijitter`` sampler, the
rest ``independent``, as measured by ``benchmarks/render.py --samplers``.
"""

from __future__ import annotations

import numpy as np

#: The most samples (rays) one kernel launch traces on a CPU; larger rounds are split (memory:
#: Dr.Jit keeps a path's state per lane, about 0.2 kB). A multiple of every set size.
MAX_LANES = 1 << 22

#: The same on a GPU (``cuda_*`` variants), where a launch has a fixed cost of its own.
MAX_LANES_GPU = 1 << 25

#: The sample sets a pixel's samples of a round come in, largest first: (samples, Mitsuba sampler).
#: ``multijitter`` in sets of 16 (a 4×2×2 grid, exact) has about half the noise of
#: ``independent`` and no bias measured above 0.02% on any scene class; Mitsuba's stratifying
#: samplers in smaller sets, and ``stratified`` and ``ldsampler`` in any, were biased by up to 2%
#: (docs/rendering.md, "Samplers"). The rest of a count is ``independent``.
SETS = ((16, "multijitter"), (1, "independent"))


def launches(counts: np.ndarray, max_lanes: int = MAX_LANES):
    """The samples of a round as launches: every (half, pixel) entry's count split into sets of
    :data:`SETS` (largest first: 37 = 2·16 + 5·1), one launch per set size, each set's samples
    consecutive (Mitsuba's stratifying samplers treat ``k`` consecutive lanes as one pixel's
    ``k`` samples), at most ``max_lanes`` a launch.

    Args:
        counts: int [2, P] samples each pixel gets in each half (>= 0).
        max_lanes: a multiple of every set size.

    Yields:
        ``(k, sampler, targets)``: samples per set, the Mitsuba sampler of the launch, and int64
        [n·k], for every sample the index ``half * P + i`` of its half and pixel in the round's
        list (half a first) where its radiance is summed, each set's k samples in a row.
    """
    left = np.asarray(counts, np.int64).ravel().copy()
    for k, sampler in SETS:
        sets = left // k
        left -= sets * k
        entries = np.repeat(np.arange(left.size, dtype=np.int64), sets)
        per_launch = max_lanes // k
        for start in range(0, entries.size, per_launch):
            yield k, sampler, np.repeat(entries[start : start + per_launch], k)


def render_pixel_sums(
    mi, scene, sensor, pixels: np.ndarray, counts: np.ndarray, seed: int, max_lanes: int = MAX_LANES
) -> np.ndarray:
    """Sums of linear radiance over the samples of chosen pixels, per half.

    Args:
        mi: the ``mitsuba`` module, its variant set.
        scene: the ``mitsuba.Scene`` (its integrator renders).
        sensor: the loaded ``mitsuba.Sensor`` of the view (its film gives the pixel grid).
        pixels: int [P] flat pixel indices ``y * X + x`` of the view.
        counts: int [2, P] samples each pixel gets in half a and in half b.
        seed: this round's seed (each launch of a split round derives its own).
        max_lanes: the most samples a launch traces.

    Returns:
        float64 [2, P, 3]: per half, per pixel, the sum of its samples' RGB radiance.
    """
    import drjit as dr

    width, height = (int(n) for n in sensor.film().size())
    pixels = np.asarray(pixels, np.int64)
    out = np.zeros((2 * len(pixels), 3), np.float64)
    integrator = scene.integrator()
    for launch, (k, name, part) in enumerate(launches(counts, max_lanes)):
        flat = pixels[part % len(pixels)]
        sampler = mi.load_dict({"type": name, "sample_count": k})
        sampler.set_samples_per_wavefront(k)  # lanes k at a time are one pixel's set
        sampler.seed(_launch_seed(seed, launch), int(part.size))
        x = mi.Float(np.ascontiguousarray(flat % width, np.float32))
        y = mi.Float(np.ascontiguousarray(flat // width, np.float32))
        jitter = sampler.next_2d()
        position = mi.Point2f((x + jitter.x) / width, (y + jitter.y) / height)
        ray, weight = sensor.sample_ray_differential(
            0.0, sampler.next_1d(), position, sampler.next_2d()
        )
        radiance, _, _ = integrator.sample(scene, sampler, ray, sensor.get_medium(), True)
        radiance = weight * radiance
        dr.eval(radiance)
        rgb = np.stack([np.asarray(radiance[c], np.float64) for c in range(3)], axis=-1)
        rgb = np.nan_to_num(rgb, nan=0.0, posinf=0.0, neginf=0.0)
        for c in range(3):
            out[:, c] += np.bincount(part, weights=rgb[:, c], minlength=out.shape[0])
        del sampler, ray, radiance
    return out.reshape(2, len(pixels), 3)


def _launch_seed(seed: int, launch: int) -> int:
    """A 32-bit seed of one launch of a round: independent for every launch of a round's seed."""
    return int(np.random.SeedSequence([int(seed), int(launch)]).generate_state(1)[0])
