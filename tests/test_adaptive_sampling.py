"""Adaptive sampling: samples of chosen pixels, and rounds that go where the noise is.

References: Mitsuba's own ``mitsuba.render`` (the pixel path must give what its film gives), the
difference between two independent renders (the noise the images really have, against the noise
maps the job reports), and the ``1 / sqrt(samples)`` law worked by hand.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import uniform_filter
from scipy.stats import spearmanr

import lfsynth
from lfsynth.core.color import srgb_encoded
from lfsynth.core.validate import validate
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.adaptive import next_samples, render_adaptive
from lfsynth.synthesis.render.mc_noise import WINDOW, noise_map_dn
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer, sensor_dict
from lfsynth.synthesis.render.sampling import SamplingPlan, render_block
from lfsynth.synthesis.scene.scripts import build_scene


def _dn(linear: np.ndarray) -> np.ndarray:
    return srgb_encoded(linear).astype(np.float64) * 255.0


def _renderer(name: str, resolution=(32, 32)) -> MitsubaRenderer:
    scene = build_scene(name)
    return MitsubaRenderer(scene, scene.camera.replace(grid=(1, 1), resolution=resolution))


def _adaptive(renderer: MitsubaRenderer, plan: SamplingPlan, seed: int):
    return render_adaptive(
        lambda pixels, counts, s: renderer.render_pixel_sums((0, 0), pixels, counts, s),
        renderer.camera.resolution,
        plan,
        seed,
    )


def test_pixel_samples_give_what_mitsubas_own_film_gives():
    """``default`` (glossy, mirror, glass, texture): 2×256 samples a pixel through the pixel path
    against 2×512 of ``mitsuba.render`` with the independent sampler. The images agree within the
    noise both measure (a half-pixel shift or a lost weight would show at every edge) pixel by
    pixel, and in mean brightness to 0.2%."""
    renderer = _renderer("default")
    sensor = sensor_dict(renderer.camera, 0, 0, 512, "independent")
    theirs = [renderer._render(sensor, 512, seed)[..., :3] for seed in (5, 6)]
    reference = (theirs[0] + theirs[1]) / 2
    size = 32 * 32
    counts = np.full((2, size), 256)
    sums = renderer.render_pixel_sums((0, 0), np.arange(size), counts, 11)
    halves = (sums / 256).reshape(2, 32, 32, 3).astype(np.float32)
    ours = halves.mean(axis=0)
    assert ours.mean() == pytest.approx(reference.mean(), rel=2e-3)
    expected = np.sqrt(
        noise_map_dn(halves[0], halves[1], 256, 256).astype(np.float64) ** 2
        + noise_map_dn(theirs[0], theirs[1], 512, 512).astype(np.float64) ** 2
    )
    measured = np.sqrt(uniform_filter(np.mean((_dn(ours) - _dn(reference)) ** 2, -1), WINDOW))
    assert np.median(measured) == pytest.approx(np.median(expected), rel=0.25)
    assert np.quantile(measured / expected, 0.99) < 2.0


def test_next_round_follows_the_root_law_within_its_bounds():
    """By hand: 100 samples at twice the target need 100 × 2² × 1.1 = 440, so 170 more per half;
    a pixel just over the target gets at least 25% more (13 a half); one far over at most 16× (10
    samples: 75 a half); none passes max_spp (100 and 900 samples: 450 and 50 a half; 999: none);
    pixels at the target get none."""
    plan = SamplingPlan(spp=8, noise_target=1.0, max_spp=1000)
    total = np.array([100, 100, 100, 100, 999, 900, 10])
    noise = np.array([2.0, 1.01, 50.0, 1.0, 3.0, 9.0, 50.0])
    pixels, more = next_samples(plan, total, noise)
    assert pixels.tolist() == [0, 1, 2, 5, 6]
    assert more.tolist() == [170, 13, 450, 50, 75]


def test_adaptive_rounds_put_the_samples_where_the_noise_is():
    """``mirror_plane``, no denoiser, 4 DN target: the target is met, the samples per pixel follow
    a uniform render's noise map, and a uniform render to the same target (same rule; whole views,
    Mitsuba's independent sampler) spends more samples."""
    renderer = _renderer("mirror_plane")
    plan = SamplingPlan(spp=8, noise_target=4.0, max_spp=4096)
    adaptive = _adaptive(renderer, plan, 3)
    assert adaptive.noise.p99 <= 4.0 and adaptive.rounds > 1
    counts = adaptive.spp_map
    assert counts.min() >= 8 and counts.max() >= 4 * counts.min()
    assert adaptive.spp == counts.max() and adaptive.spp_mean == pytest.approx(counts.mean())
    same_sampler = MitsubaRenderer(
        build_scene("mirror_plane"), renderer.camera, sampler="independent"
    )
    (uniform,) = render_block(
        lambda spp, seed: same_sampler.render_pass([(0, 0)], spp, seed), plan, seed=3
    )
    assert uniform.noise.p99 <= 4.0
    rho = spearmanr(counts.ravel(), uniform.noise_map.ravel()).statistic
    assert rho > 0.6, rho
    assert adaptive.spp_mean < 0.85 * uniform.spp, (adaptive.spp_mean, uniform.spp)


def test_reported_noise_is_the_noise_two_adaptive_renders_show():
    """Two adaptive renders with independent seeds differ by their noise alone: the measured
    difference matches the noise maps they report (median within 20%)."""
    renderer = _renderer("mirror_plane")
    plan = SamplingPlan(spp=8, noise_target=4.0, max_spp=4096)
    a, b = (_adaptive(renderer, plan, seed) for seed in (21, 22))
    measured = np.sqrt(uniform_filter(np.mean((_dn(a.linear) - _dn(b.linear)) ** 2, -1), WINDOW))
    expected = np.sqrt(a.noise_map.astype(np.float64) ** 2 + b.noise_map**2)
    assert np.median(measured) == pytest.approx(np.median(expected), rel=0.2)


def test_a_render_job_records_every_pixels_samples(tmp_path):
    """``--noise-map`` stores the samples of every pixel next to its noise; ``/render/spp`` is the
    most a pixel got, ``spp_mean`` their mean; validate accepts the file."""
    scene = build_scene("mirror_plane")
    camera = scene.camera.replace(grid=(1, 2), resolution=(24, 24))
    settings = RenderSettings(spp=8, noise_target=5.0, noise_map=True, linear="none")
    path = render_lightfield(scene, str(tmp_path / "a.h5"), settings, camera)
    assert validate(path) == []
    with lfsynth.open(path) as lf:
        counts = np.asarray(lf.render_data("spp_map")[()])
        assert counts.shape == (1, 2, 24, 24) and counts.dtype == np.uint32
        assert np.array_equal(lf.render_data("spp"), counts.max(axis=(2, 3)))
        np.testing.assert_allclose(lf.render_data("spp_mean"), counts.mean(axis=(2, 3)), rtol=1e-6)
        assert np.all(lf.render_data("noise_p99") <= 5.0)
        assert counts.min() < counts.max()


def test_launches_hold_every_sample_once_in_sets():
    """Counts split into sets of 16 (multijitter) and singles (independent), launches of at most
    32 samples: every (half, pixel) entry gets exactly its count, each launch in runs of k
    consecutive samples of one entry (one stratified set), also for a count of 0."""
    from lfsynth.synthesis.render.mitsuba_pixels import launches

    counts = np.array([[3, 0, 37], [1, 170, 0]])
    parts = list(launches(counts, max_lanes=32))
    assert all(part.size <= 32 and part.size % k == 0 for k, _, part in parts)
    for k, sampler, part in parts:
        runs = part.reshape(-1, k)
        assert (k, sampler) in ((16, "multijitter"), (1, "independent"))
        assert np.all(runs == runs[:, :1])
    lanes = np.concatenate([part for _, _, part in parts])
    assert np.array_equal(np.bincount(lanes, minlength=6), counts.ravel())
    assert list(launches(np.zeros((2, 0), int))) == []


def test_the_sampler_option_renders_whole_views_and_blender_refuses_it(tmp_path, capsys):
    """``--sampler`` is recorded and gives every pixel the same samples; the blender backend has
    no Mitsuba sampler and says so in one line."""
    from lfsynth.cli.main import main

    out = tmp_path / "s.h5"
    args = ["render", "lambertian_small", "-o", str(out), "--grid", "1x1", "--resolution", "16x16"]
    assert main([*args, "--spp", "4", "--sampler", "stratified", "--highres-scale", "0"]) == 0
    with lfsynth.open(out) as lf:
        assert lf.meta("render")["settings"]["options"]["sampler"] == "stratified"
        assert lf.image_quality()["spp"] == [4, 4] and lf.image_quality()["spp_mean"] == 4
    capsys.readouterr()
    code = main(
        [
            *args[:3],
            str(tmp_path / "b.h5"),
            *args[4:],
            "--backend",
            "blender",
            "--sampler",
            "independent",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "--sampler" in err[0] and "blender" in err[0]


def test_cycles_adaptive_sampler_is_driven_to_the_measured_target(tmp_path):
    """Blender: Cycles' own adaptive sampler, its threshold set from the target and lowered by the
    measured noise, meets the target; its sample-count pass becomes ``/render/spp_map``, and the
    samples differ from pixel to pixel; a second render with another seed differs from the first
    by the noise the maps report (median within 25%)."""
    scene = build_scene("mirror_plane")
    camera = scene.camera.replace(grid=(1, 1), resolution=(32, 32))
    images = []
    for seed in (0, 1):
        settings = RenderSettings(
            backend="blender",
            spp=8,
            noise_target=3.0,
            max_spp=2048,
            noise_map=True,
            seed=seed,
            linear="float32",
            highres_scale=0,
        )
        path = render_lightfield(scene, str(tmp_path / f"c{seed}.h5"), settings, camera)
        assert validate(path) == []
        with lfsynth.open(path) as lf:
            counts = np.asarray(lf.render_data("spp_map", 0, 0))
            assert lf.render_data("noise_p99")[0, 0] <= 3.0
            assert lf.render_data("spp")[0, 0] == counts.max() and counts.min() < counts.max()
            images.append(
                (np.asarray(lf.view_linear(0, 0), np.float32), lf.render_data("noise_map", 0, 0))
            )
    (a, map_a), (b, map_b) = images
    measured = np.sqrt(uniform_filter(np.mean((_dn(a) - _dn(b)) ** 2, -1), WINDOW))
    expected = np.sqrt(np.asarray(map_a, np.float64) ** 2 + np.asarray(map_b, np.float64) ** 2)
    assert np.median(measured) == pytest.approx(np.median(expected), rel=0.25)
