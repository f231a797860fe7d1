"""Mitsuba 3 renders against the ray caster's ground truth (small renders)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from helpers_render import _psnr, opaque_scene, warp_to_centre

import lfsynth
from lfsynth import CameraGrid
from lfsynth.core.raycast import RayCaster
from lfsynth.core.validate import validate
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer
from lfsynth.synthesis.scene import Scene, lights, materials, shapes, textures, transform

FLIP = (180.0, 0.0, 0.0)
#: samples at the exact pixel centres: one unjittered stratum per pixel
PIXEL_CENTRES = {"type": "stratified", "jitter": False}


def test_position_aov_depth_equals_ray_caster_depth(render_camera):
    scene = opaque_scene(render_camera)
    caster = RayCaster.from_scene(scene)
    aov = MitsubaRenderer(
        scene,
        render_camera,
        spp=1,
        sampler=PIXEL_CENTRES,
        integrator={"type": "aov", "aovs": "pos:position"},
    )
    for v, h in [(0, 0), (1, 1), (2, 1)]:
        position = aov.render_view(v, h, 0)[..., :3].astype(np.float64)
        camera_from_world = np.linalg.inv(render_camera.world_from_camera(v, h))
        mitsuba_depth = (position @ camera_from_world[:3, :3].T + camera_from_world[:3, 3])[..., 2]
        gt = caster.view(render_camera, v, h)
        use = np.isfinite(gt["depth"]) & ~gt["edges"]
        assert use.mean() > 0.9
        rel = np.abs(mitsuba_depth[use] - gt["depth"][use]) / gt["depth"][use]
        assert rel.max() < 1e-4, rel.max()


@pytest.mark.parametrize("resolution", [(64, 128), (128, 64)])
@pytest.mark.parametrize("mode", ["loop", "batch"])
def test_non_square_views_in_both_modes_match_the_ray_caster(render_camera, resolution, mode):
    """Landscape and portrait views: the position AOV of each render mode is the ray caster's
    depth (the batch sensor's views resolve their field of view against their own size)."""
    camera = render_camera.replace(grid=(1, 3), resolution=resolution)
    scene = opaque_scene(camera)
    caster = RayCaster.from_scene(scene)
    aov = MitsubaRenderer(
        scene,
        camera,
        spp=1,
        sampler=PIXEL_CENTRES,
        integrator={"type": "aov", "aovs": "pos:position"},
    )
    views = [(0, 0), (0, 1), (0, 2)]
    images = (
        aov.render_batch(views, 0)
        if mode == "batch"
        else [aov.render_view(v, h, 0) for v, h in views]
    )
    for (v, h), image in zip(views, images):
        assert image.shape[:2] == resolution
        camera_from_world = np.linalg.inv(camera.world_from_camera(v, h))
        depth = (
            image[..., :3].astype(np.float64) @ camera_from_world[:3, :3].T
            + camera_from_world[:3, 3]
        )[..., 2]
        gt = caster.view(camera, v, h)
        use = np.isfinite(gt["depth"]) & ~gt["edges"]
        assert use.mean() > 0.8
        assert (np.abs(depth[use] - gt["depth"][use]) / gt["depth"][use]).max() < 1e-4


def test_batch_sensor_sees_the_same_geometry_as_the_loop(render_camera):
    scene = opaque_scene(render_camera)
    aov = MitsubaRenderer(
        scene,
        render_camera,
        spp=1,
        sampler=PIXEL_CENTRES,
        integrator={"type": "aov", "aovs": "pos:position"},
    )
    row = [(2, 0), (2, 1), (2, 2)]
    batch = aov.render_batch(row, 0)
    for (v, h), image in zip(row, batch):
        assert np.allclose(image, aov.render_view(v, h, 0), atol=1e-5)


def test_photo_consistency_of_images_and_ground_truth(tmp_path, render_camera):
    """Lambertian scene: every view warped onto the centre with the GT disparity matches it (PSNR >=
    35 dB)."""
    path = tmp_path / "lambert.h5"
    render_lightfield(
        opaque_scene(render_camera), str(path), RenderSettings(spp=256, linear="none")
    )
    with lfsynth.open(path) as lf:
        d = lf.gt("disparity")
        assert np.nanmin(d) < 0 < np.nanmax(d)  # both sides of the focus plane
        centre = lf.center
        for v, h in lf.camera.views():
            if (v, h) == lf.camera.center_view:
                continue
            warped, visible = warp_to_centre(lf, v, h)
            assert visible.mean() > 0.7
            assert _psnr(warped[visible], centre[visible]) >= 35.0, (v, h)
        # the wrong sign or no warp at all must fail: the test can tell (measured ~29 and ~33 dB)
        for sign in (-1.0, 0.0):
            warped, visible = warp_to_centre(lf, 0, 0, sign=sign)
            assert _psnr(warped[visible], centre[visible]) < 35.0


def test_mirror_appearance_is_base_plus_alpha_reflection():
    """Under a constant sky L a two-sided mirror shows (base + alpha) * L (also with a textured
    base)."""
    cam = CameraGrid(
        grid=(1, 1),
        resolution=(16, 16),
        baseline_m=(0.0, 0.0),
        focal_length_mm=50,
        sensor_size_mm=36,
    )
    values = []
    flat = textures.checker(8, 2, ((0.1, 0.1, 0.1), (0.1, 0.1, 0.1)))
    for alpha, base in ((1.0, 0.0), (0.6, 0.2), (0.3, 0.0), (0.0, 0.5), (0.5, flat)):
        scene = Scene("mirror", camera=cam)
        colour = base if isinstance(base, textures.Texture) else (base, base, base)
        base = 0.1 if isinstance(base, textures.Texture) else base
        scene.add(
            "mirror",
            shapes.rectangle(4, 4),
            materials.Mirror(alpha, colour),
            transform(translate=(0, 0, 1.0), rotate_deg=(180, 20, 0)),
        )
        scene.add_light(lights.ConstantEnvironment((0.5, 0.5, 0.5)))
        image = MitsubaRenderer(scene, cam, spp=64).render_view(0, 0, 0)
        values.append(float(image.mean()))
        assert image.mean() == pytest.approx((base + alpha) * 0.5, rel=0.02)
    assert values[0] > values[1] > values[2]  # brightness follows base + alpha


def test_same_seed_same_arrays_and_resume(tmp_path):
    scene = opaque_scene(
        CameraGrid(
            grid=(2, 2),
            resolution=(24, 32),
            baseline_m=(0.03, 0.03),
            focal_length_mm=40,
            sensor_size_mm=36,
            focus_distance_m=2.5,
        )
    )
    settings = RenderSettings(spp=4, seed=7)
    a, b, c = (str(tmp_path / n) for n in ("a.h5", "b.h5", "c.h5"))
    render_lightfield(scene, a, settings)
    render_lightfield(scene, b, settings)

    class Stop(Exception):
        pass

    count = [0]

    def stop_after_two(v, h):
        count[0] += 1
        if count[0] == 2:
            raise Stop

    with pytest.raises(Stop):
        render_lightfield(scene, c, settings, on_view=stop_after_two)
    assert not os.path.exists(c) and os.path.exists(c + ".partial")
    with h5py.File(c + ".partial", "r") as f:
        done = int(f["view_complete"][()].sum())
    assert 2 <= done < 4  # the views written before the stop (the next one may have been in flight)
    written = []
    render_lightfield(scene, c, settings, on_view=lambda v, h: written.append((v, h)))
    assert len(written) == 4 - done  # only the missing views were rendered
    other = str(tmp_path / "other.h5")
    render_lightfield(scene, other, RenderSettings(spp=4, seed=8))
    with (
        lfsynth.open(a) as fa,
        lfsynth.open(b) as fb,
        lfsynth.open(c) as fc,
        lfsynth.open(other) as fo,
    ):
        for f in (fb, fc):
            assert np.array_equal(fa.views(), f.views())
            assert np.array_equal(fa.file["views_linear"][()], f.file["views_linear"][()])
            for name in ("depth", "normals", "labels", "edges"):
                assert np.array_equal(fa.gt_all(name), f.gt_all(name), equal_nan=True)
            for name in (
                "spp",
                "noise_p99",
                "noise_median",
            ):  # written with each view: kept across the resume
                assert np.array_equal(fa.render_data(name), f.render_data(name))
        assert np.all(fc.render_data("spp") == 4) and np.all(fc.render_data("noise_p99") > 0)
        assert not np.array_equal(fa.file["views_linear"][()], fo.file["views_linear"][()])
        seeds = json.loads(fa.file["meta/render"][()])["view_seeds"]
        assert seeds == [[28, 29], [30, 31]]  # seed * V * H + v * H + h


def test_rendered_file_is_complete_and_described(tmp_path):
    cam = CameraGrid(
        grid=(2, 3),
        resolution=(20, 28),
        baseline_m=(0.02, 0.02),
        focal_length_mm=40,
        sensor_size_mm=36,
        focus_distance_m=2.0,
    )
    scene = Scene("layers", camera=cam)
    scene.add(
        "mirror",
        shapes.rectangle(0.5, 0.5),
        materials.Mirror(0.9),
        transform(translate=(-0.3, 0, 1.5), rotate_deg=(180, 25, 0)),
    )
    scene.add(
        "pane",
        shapes.rectangle(0.4, 0.4),
        materials.ThinGlass(tint=(0.9, 0.95, 1.0)),
        transform(translate=(0.3, 0, 1.4), rotate_deg=FLIP),
    )
    scene.add(
        "wall",
        shapes.rectangle(8, 8),
        materials.Diffuse(textures.checker(64, 8)),
        transform(translate=(0, 0, 2.5), rotate_deg=FLIP),
    )
    scene.add(
        "side",
        shapes.rectangle(8, 8),
        materials.Diffuse((0.6, 0.3, 0.2)),
        transform(translate=(-2.0, 0, 1.5), rotate_deg=(0, 90, 0)),
    )
    scene.add_light(lights.PointLight((0, -1, 0), (4, 4, 4)))
    scene.add_light(lights.ConstantEnvironment((0.2, 0.2, 0.2)))
    path = str(tmp_path / "layers.h5")
    render_lightfield(scene, path, RenderSettings(spp=4, linear="float32"))
    assert validate(path) == []
    with lfsynth.open(path) as lf:
        assert lf.layers == [0, 1]
        material = lf.gt("material")
        classes = lf.material_classes
        layer1 = lf.gt("valid", layer=1)
        assert layer1[material == classes.index("glass")].all()
        assert not layer1[material == classes.index("diffuse")].any()
        assert layer1[material == classes.index("mirror")].mean() > 0.5
        assert lf.label_names == {1: "mirror", 2: "pane", 3: "wall", 4: "side"}
        described = lf.meta("scene")
        assert [o["name"] for o in described["objects"]] == ["mirror", "pane", "wall", "side"]
        assert described["objects"][1]["material"]["type"] == "thinglass"
        render = lf.meta("render")
        assert render["settings"]["spp"] == 4 and render["renderer"]["variant"] in (
            "llvm_ad_rgb",
            "scalar_rgb",
        )
        assert lf.file["views_linear"].dtype == np.float32


def test_scalar_fallback_when_llvm_is_missing(tmp_path):
    code = "from lfsynth.synthesis.render.mitsuba import select_variant; print(select_variant())"
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=str(tmp_path / "missing-libLLVM.so"))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "scalar_rgb"
    assert "unavailable" in result.stderr and "scalar_rgb" in result.stderr


def test_fixed_sample_counts_render_exactly_and_without_the_stratified_bias():
    """A fixed count's calls hold exactly its samples, each ``multijitter`` call at a count the
    plugin keeps (it rounds others up: 512 to 528), and 16 spp renders (a call of 8
    ``multijitter`` a half) agree in brightness with 2048 ``independent`` samples, where the
    stratified calls of 4 that lfsynth 0.1 made are off by more than 1% (docs/rendering.md)."""
    import mitsuba as mi

    from lfsynth.synthesis.render.mitsuba import multijitter_count, pass_sampler, sensor_dict
    from lfsynth.synthesis.render.sampling import SamplingPlan, render_block, square_passes
    from lfsynth.synthesis.scene.scripts import build_scene

    scene = build_scene("default")
    camera = scene.camera.replace(resolution=(64, 64))
    renderer = MitsubaRenderer(scene, camera)
    for spp in [*range(1, 70), 128, 512, 1000]:
        calls = renderer.call_counts(spp)
        assert sum(calls) == spp, (spp, calls)
        for count in calls:
            if pass_sampler(count) == "multijitter":
                assert multijitter_count(count) == count
                sampler = mi.load_dict({"type": "multijitter", "sample_count": count})
                assert sampler.sample_count() == count
    assert renderer.call_counts(16) == [16] and pass_sampler(16) == "multijitter"
    view = camera.center_view

    def brightness(call_counts) -> float:
        images = [
            render_block(
                lambda spp, seed: renderer.render_pass([view], spp, seed),
                SamplingPlan(spp=16),
                seed,
                call_counts=call_counts,
            )[0].linear
            for seed in range(48)
        ]
        return float(np.mean(images))

    reference = np.mean(
        renderer._render(sensor_dict(camera, *view, 2048, "independent"), 2048, 7)[..., :3]
    )
    assert abs(brightness(renderer.call_counts) / reference - 1) < 0.005
    assert abs(brightness(square_passes) / reference - 1) > 0.01
