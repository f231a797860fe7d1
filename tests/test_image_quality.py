"""Measured noise, noise targets and denoising: checked against what the images themselves show.

References here are not lfsynth's own numbers: Gaussian noise of a known sigma (an analytic case),
the error against a render with hundreds of times the samples (Monte Carlo truth), and the
``1 / sqrt(samples)`` law of Monte Carlo estimates.
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

import lfsynth
from lfsynth.cli.main import main
from lfsynth.core.color import srgb_encoded
from lfsynth.core.validate import validate
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.mc_noise import WINDOW, NoiseFigures, noise_map_dn
from lfsynth.synthesis.render.mitsuba import MitsubaOptions, MitsubaRenderer
from lfsynth.synthesis.render.sampling import SamplingPlan, render_block
from lfsynth.synthesis.scene.scripts import build_scene


def _small(name: str, grid=(2, 2), resolution=(32, 32)):
    scene = build_scene(name)
    return scene, scene.camera.replace(grid=grid, resolution=resolution)


def _dn(linear: np.ndarray) -> np.ndarray:
    return srgb_encoded(linear).astype(np.float64) * 255.0


def test_noise_map_recovers_the_sigma_of_gaussian_noise():
    """Analytic: two halves of mid grey with Gaussian noise of known sigma (linear); the map must
    give sigma × the sRGB slope × 255 / sqrt(2) for the mean of two equal halves."""
    rng = np.random.default_rng(0)
    grey, sigma = 0.2, 0.004
    a = grey + rng.normal(0, sigma, (96, 96, 3))
    b = grey + rng.normal(0, sigma, (96, 96, 3))
    slope = 1.055 / 2.4 * grey ** (1 / 2.4 - 1) * 255.0  # d(sRGB DN) / d(linear) at the grey
    expected = sigma * slope / np.sqrt(2.0)
    noise = noise_map_dn(a, b, 8, 8)
    assert np.median(noise) == pytest.approx(expected, rel=0.05)
    # unequal halves: 4 and 12 samples of per-sample sigma s give halves of s/2 and s/sqrt(12)
    s = 0.01
    a = grey + rng.normal(0, s / 2, (96, 96, 3))
    b = grey + rng.normal(0, s / np.sqrt(12), (96, 96, 3))
    assert np.median(noise_map_dn(a, b, 4, 12)) == pytest.approx(s / 4 * slope, rel=0.05)


def test_noise_estimate_matches_the_error_against_a_converged_render():
    """Monte Carlo truth: the noise measured between two 8-spp halves equals the RMS difference of
    their 16-spp mean from a 4096-spp render of the same view (median and 99th percentile)."""
    scene, camera = _small("lambertian_small", (1, 1), (48, 48))
    renderer = MitsubaRenderer(scene, camera)
    reference = _dn(renderer.render_pass([(0, 0)], 4096, 99)[0]["color"])
    a = renderer.render_pass([(0, 0)], 8, 1)[0]["color"]
    b = renderer.render_pass([(0, 0)], 8, 2)[0]["color"]
    estimate = noise_map_dn(a, b, 8, 8)
    from scipy.ndimage import uniform_filter

    error = np.sqrt(uniform_filter(np.mean((_dn((a + b) / 2) - reference) ** 2, axis=-1), WINDOW))
    assert np.median(estimate) == pytest.approx(np.median(error), rel=0.15)
    assert np.quantile(estimate, 0.99) == pytest.approx(np.quantile(error, 0.99), rel=0.25)
    assert np.median(estimate) > 1.0  # 16 spp is noisy: the comparison is not between zeros


def test_noise_falls_at_least_as_one_over_root_spp(tmp_path):
    """16× the samples: with Mitsuba's independent sampler (``--sampler independent``) the
    measured noise falls by the Monte Carlo rate of 4× (within 15%); with the default stratified
    calls by at least that (a little faster) and by less than 6×."""
    scene, camera = _small("lambertian_small", (1, 2))
    figures = {}
    for sampler in ("independent", None):
        for spp in (16, 256):
            path = render_lightfield(
                scene,
                str(tmp_path / f"{spp}{sampler}.h5"),
                RenderSettings(spp=spp, linear="none", options=MitsubaOptions(sampler=sampler)),
                camera,
            )
            with lfsynth.open(path) as lf:
                assert np.all(lf.render_data("spp") == spp)
                figures[spp, sampler] = lf.render_data("noise_median")
    ratio = figures[16, "independent"] / figures[256, "independent"]
    assert np.all(np.abs(ratio / 4.0 - 1) < 0.15), ratio
    ratio = figures[16, None] / figures[256, None]
    assert np.all(ratio > 4.0 * 0.9) and np.all(ratio < 6.0), ratio


def test_noise_target_is_met_and_recorded(tmp_path, capsys):
    scene, camera = _small("lambertian_small")
    target = 3.0
    path = render_lightfield(
        scene,
        str(tmp_path / "t.h5"),
        RenderSettings(spp=8, noise_target=target, max_spp=2048, linear="none"),
        camera,
    )
    assert validate(path) == []
    with lfsynth.open(path) as lf:
        spp, p99 = lf.render_data("spp"), lf.render_data("noise_p99")
        quality = lf.image_quality()
    assert np.all(p99 <= target) and np.all(spp > 8) and np.all(spp < 2048)
    assert quality["views_over_target"] == 0 and quality["noise_target_dn"] == target
    # the first round's 8 spp would have been far over the target: the views needed more
    fixed = render_lightfield(
        scene, str(tmp_path / "f.h5"), RenderSettings(spp=8, linear="none"), camera
    )
    with lfsynth.open(fixed) as lf:
        assert np.all(lf.render_data("noise_p99") > 2 * target)
    assert main(["info", path]) == 0
    assert "target 3 met" in capsys.readouterr().out
    assert main(["validate", path]) == 0
    assert "image quality:" in capsys.readouterr().out


def test_max_spp_caps_the_samples_and_validate_flags_an_early_stop(tmp_path):
    scene, camera = _small("lambertian_small", (1, 2))
    path = render_lightfield(
        scene,
        str(tmp_path / "c.h5"),
        RenderSettings(spp=8, noise_target=0.01, max_spp=40, linear="none"),
        camera,
    )
    assert validate(path) == []  # over the target, but at max_spp: a valid file
    with lfsynth.open(path) as lf:
        assert np.all(lf.render_data("spp") == 40)
        assert lf.image_quality()["views_over_target"] == 2
    tampered = tmp_path / "tampered.h5"
    shutil.copy(path, tampered)
    with h5py.File(tampered, "r+") as f:
        f["render/spp"][0, 1] = 16
    assert any("stopped at 16 spp" in p for p in validate(tampered))


def test_sampling_rounds_keep_the_halves_balanced():
    """The block renders two halves of near-equal samples and predicts the rounds by 1/sqrt(n)."""
    rng = np.random.default_rng(1)
    calls = []

    def render_pass(spp, seed):  # a pixel of radiance 0.2 with per-sample sigma 0.05
        calls.append(spp)
        return [{"color": 0.2 + rng.normal(0, 0.05 / np.sqrt(spp), (24, 24, 3))}]

    (image,) = render_block(
        render_pass, SamplingPlan(spp=8, noise_target=0.5, max_spp=100000), seed=0
    )
    halves = np.array(calls).reshape(-1, 2).sum(axis=0)
    assert abs(halves[0] - halves[1]) <= 1 and image.spp == halves.sum()
    assert image.noise.p99 <= 0.5 and image.rounds <= 4
    slope = 1.055 / 2.4 * 0.2 ** (1 / 2.4 - 1) * 255.0
    needed = (0.05 * slope / 0.5) ** 2  # samples for a per-pixel sigma of 0.5 DN
    assert needed < image.spp < 3 * needed
    for max_spp in (41, 100, 2048):  # rounds of perfect squares never pass max_spp
        (capped,) = render_block(
            render_pass, SamplingPlan(spp=8, noise_target=0.01, max_spp=max_spp), seed=0
        )
        assert capped.spp == max_spp


def test_denoising_moves_views_towards_the_converged_render_also_in_mirrors(tmp_path):
    """Against a 4096-spp render: the denoised 16-spp view is closer than the plain one, on the
    diffuse pixels and on the mirror (whose guides show what it reflects)."""
    scene, camera = _small("mirror_plane", (1, 1), (48, 48))
    reference = _dn(MitsubaRenderer(scene, camera).render_pass([(0, 0)], 4096, 7)[0]["color"])
    errors = {}
    for denoise in (False, True):
        path = render_lightfield(
            scene,
            str(tmp_path / f"{denoise}.h5"),
            RenderSettings(spp=16, denoise=denoise, linear="float32"),
            camera,
        )
        assert validate(path) == []
        with lfsynth.open(path) as lf:
            linear = np.asarray(lf.view_linear(0, 0), np.float32)
            errors[denoise] = np.sqrt(np.mean((_dn(linear) - reference) ** 2, axis=-1))
            if denoise:
                assert lf.render_data("denoised", 0, 0).all()
                material = lf.gt("material", 0, 0)
                classes = lf.material_classes
    mirror = material == classes.index("mirror")
    diffuse = material == classes.index("diffuse")
    assert mirror.sum() > 50 and diffuse.sum() > 50
    for region in (mirror, diffuse):
        assert errors[True][region].mean() < 0.8 * errors[False][region].mean()


def test_mitsuba_guides_show_what_mirrors_and_glass_show():
    """At a mirror the guide albedo is base + alpha × the albedo it reflects, not the mirror's own
    dark base; through a pane, the albedo of what lies behind (both checked against Cycles'
    denoising albedo, which passes through specular surfaces too)."""
    from lfsynth.core.raycast import RayCaster
    from lfsynth.synthesis.render.blender import BlenderRenderer

    scene, camera = _small("default", (1, 1), (48, 48))
    (mitsuba,) = MitsubaRenderer(scene, camera, guides=True).render_guides([(0, 0)], 1, spp=64)
    (cycles,) = BlenderRenderer(scene, camera, guides=True).render_pass([(0, 0)], 64, 1)
    material = RayCaster.from_scene(scene).view(camera, 0, 0)["material"]
    classes = list(scene.material_classes)
    for name in ("mirror", "glass"):
        region = material == classes.index(name)
        assert region.sum() > 20
        ours, theirs = mitsuba["albedo"][region].mean(), cycles["albedo"][region].mean()
        assert ours > 0.2 and abs(ours / theirs - 1) < 0.25, (name, ours, theirs)


def test_undenoised_pixels_keep_the_plain_mean():
    """A backend without see-through guides: the pixels handed as ``undenoised`` are the mean."""
    rng = np.random.default_rng(3)
    keep = np.zeros((16, 16), bool)
    keep[4:8, 4:8] = True
    (image,) = render_block(
        lambda spp, seed: [{"color": 0.3 + rng.normal(0, 0.05, (16, 16, 3)).astype(np.float32)}],
        SamplingPlan(spp=2, denoise=True),
        0,
        denoiser=lambda c, a, n: np.zeros_like(c),
        undenoised=[keep],
    )
    assert np.all(image.linear[~keep] == 0) and np.all(image.linear[keep] > 0.1)
    assert np.array_equal(image.denoised, ~keep)


def test_blender_passes_carry_denoising_guides(render_camera):
    from lfsynth.synthesis.render.blender import BlenderRenderer

    scene, camera = _small("lambertian_small", (1, 1), (24, 32))
    (one,) = BlenderRenderer(scene, camera, guides=True).render_pass([(0, 0)], 4, 3)
    assert set(one) == {"color", "depth", "albedo", "normal"}
    assert one["albedo"].shape == (24, 32, 3) and 0.05 < one["albedo"].mean() < 1.0
    lengths = np.linalg.norm(one["normal"], axis=-1)
    assert np.median(lengths) == pytest.approx(1.0, abs=0.05)


def test_blender_render_with_a_noise_target(tmp_path):
    scene, camera = _small("lambertian_small", (1, 2), (24, 32))
    path = render_lightfield(
        scene,
        str(tmp_path / "b.h5"),
        RenderSettings(
            backend="blender", spp=4, noise_target=2.0, max_spp=512, denoise=True, linear="none"
        ),
        camera,
    )
    assert validate(path) == []
    with lfsynth.open(path) as lf:  # 4 spp measured 4.6-5.5 DN
        assert np.all(lf.render_data("noise_p99") <= 2.0) and np.all(lf.render_data("spp") > 4)


def test_figures_of_a_one_sample_view_are_unknown():
    (image,) = render_block(
        lambda spp, seed: [{"color": np.full((8, 8, 3), 0.5)}], SamplingPlan(spp=1), seed=0
    )
    assert image.spp == 1 and image.noise_map is None and np.isnan(image.noise.p99)
    assert np.isnan(NoiseFigures.unknown().median)


def test_every_backend_converts_every_material_and_light_class():
    """The singledispatch conversions: each registered backend has a function for each class of
    lfsynth.synthesis.scene.materials and .lights (a new class without one fails here, not in a
    render)."""
    import inspect

    from lfsynth.synthesis.render import blender, mitsuba
    from lfsynth.synthesis.render.backends import Renderer, backend, backend_names
    from lfsynth.synthesis.scene import lights, materials

    material_classes = [
        c
        for _, c in inspect.getmembers(materials, inspect.isclass)
        if issubclass(c, materials._Material) and c is not materials._Material
    ]
    light_classes = [
        c
        for _, c in inspect.getmembers(lights, inspect.isclass)
        if c.__module__ == lights.__name__ and not c.__name__.startswith("_")
    ]
    assert len(material_classes) >= 7 and len(light_classes) >= 4
    conversions = {
        "mitsuba": (mitsuba.bsdf_dict, mitsuba.light_dict),
        "blender": (blender.shader, blender.add_light),
    }
    assert set(backend_names()) == set(conversions)
    for name, (for_material, for_light) in conversions.items():
        for cls in material_classes:
            assert for_material.dispatch(cls) is not for_material.dispatch(object), (name, cls)
        for cls in light_classes:
            assert for_light.dispatch(cls) is not for_light.dispatch(object), (name, cls)
        assert dataclasses_fields(backend(name).options)  # every backend has an options dataclass
    with pytest.raises(TypeError, match="no Mitsuba BSDF for material str"):
        mitsuba.bsdf_dict("gold")
    with pytest.raises(ValueError, match="unknown backend 'povray'; known: mitsuba, blender"):
        backend("povray")
    scene, camera = _small("lambertian_small", (1, 1), (8, 8))
    with MitsubaRenderer(scene, camera) as renderer:
        assert isinstance(renderer, Renderer)


def dataclasses_fields(cls):
    import dataclasses

    return dataclasses.fields(cls)


def test_backend_options_are_checked():
    from lfsynth.synthesis.render.blender import BlenderOptions
    from lfsynth.synthesis.render.mitsuba import MitsubaOptions

    assert RenderSettings().options == MitsubaOptions()
    assert RenderSettings(backend="blender").options == BlenderOptions()
    with pytest.raises(
        ValueError, match="the blender backend takes BlenderOptions, got MitsubaOptions"
    ):
        RenderSettings(backend="blender", options=MitsubaOptions())
    with pytest.raises(ValueError, match="mode must be loop or batch"):
        MitsubaOptions(mode="row")
    assert RenderSettings(options=MitsubaOptions(mode="batch")).batch
