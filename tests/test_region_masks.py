"""High-resolution GT and region masks of generated scenes (lfsynth.synthesis.scene_regions):
against the scenes' analytic geometry, through a real Mitsuba render, HCI 2016 export and ``lfsynth
evaluate``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfsynth.core import regions
from lfsynth.core.raycast import RayCaster
from lfsynth.synthesis.scene.scripts import build_scene
from lfsynth.synthesis.scene_regions import highres_gt, region_data


def caster_gt(name: str, resolution=(64, 96)):
    scene = build_scene(name)
    camera = scene.camera.replace(grid=(3, 3), resolution=resolution)
    caster = RayCaster.from_scene(scene)
    gt = caster.view(camera, 1, 1, second_layer=False)
    gt["valid"] = np.isfinite(gt["depth"])
    return scene, camera, caster, gt


def test_highres_gt_samples_the_pixel_centres_exactly():
    """At scale 1 the high-resolution GT is the ray caster's GT; at scale 3 (odd) every third
    sample, from the middle one, lies on a low-resolution pixel centre."""
    scene, camera, caster, gt = caster_gt("pyramids")
    low = camera.disparity_from_depth(gt["depth"])
    one, labels = highres_gt(caster, camera, 1, 1, 1)
    assert np.allclose(one, low, atol=1e-5, equal_nan=True)
    assert np.array_equal(labels, gt["labels"])
    three, _ = highres_gt(caster, camera, 1, 1, 3)
    assert np.allclose(regions.downsampled(three, 3), low, atol=1e-5, equal_nan=True)


def test_comb_bars_are_as_wide_as_built_at_ten_times_the_resolution():
    """The occlusion comb's bars are 1, 1.5, 2, 3, … px wide at the scene's own 512 px: at 96 px
    and 10× they cover width·96/512·10 high-resolution columns, ±1."""
    scene, camera, caster, gt = caster_gt("occlusion_comb")
    _, labels = highres_gt(caster, camera, 1, 1, 10)
    names = {n: i for i, n in scene.label_names.items()}
    ratio = camera.focal_length_px / scene.camera.focal_length_px
    row = labels[labels.shape[0] // 2]
    for i, width in enumerate((1, 1.5, 2, 3, 4, 5, 6, 8, 10, 12)):
        assert abs(np.count_nonzero(row == names[f"bar_{i}"]) - width * ratio * 10) <= 1, f"bar_{i}"


def test_the_comb_is_read_by_the_toolkits_columns_as_built():
    """The benchmark toolkit takes backgammon's foreground from the high-resolution GT's column
    ⌊14·10⌋ = 140 (low-resolution x = 13.55) and the background from column 5120 − 11 = 5109
    (x = 510.45), in every row. At the scene's own 512 px the comb puts its foreground strip, at
    the bars' depth, over columns 0..23 and nothing but the backdrop right of column 470, so the
    columns read the bars' and the background's disparity."""
    scene = build_scene("occlusion_comb")
    camera = scene.camera
    assert camera.resolution == (512, 512)
    gt = RayCaster.from_scene(scene).view(camera, *camera.center_view, second_layer=False)
    d = camera.disparity_from_depth(gt["depth"])
    names = {n: i for i, n in scene.label_names.items()}
    bars = np.isin(gt["labels"], [i for n, i in names.items() if n.startswith("bar_")])
    assert (gt["labels"][:, :24] == names["foreground_strip"]).all()
    assert (gt["labels"][:, 470:] == names["backdrop"]).all()
    assert np.allclose(d[:, 13:15], np.median(d[bars]), atol=1e-4)
    assert np.allclose(d[:, 510:], np.median(d[gt["labels"] == names["backdrop"]]), atol=1e-4)


def test_comb_masks_fine_bars_thinning_and_fattening():
    scene, camera, caster, gt = caster_gt("occlusion_comb", (96, 96))
    data = region_data(caster, camera, (1, 1), gt, np.zeros((96, 96, 3), np.uint8), scene)
    assert data.stratified == "backgammon"
    d = data.highres["gt_disp"]
    fine = data.highres["mask_fine"] > 0
    _, labels = highres_gt(caster, camera, 1, 1, 10)
    names = {n: i for i, n in scene.label_names.items()}
    thin, wide = (
        labels == names["bar_0"],
        labels == names["bar_9"],
    )  # 1 px (0.19 at 96) and 12 px (2.25) wide
    assert fine[thin].mean() > 0.9 and fine[wide].mean() > 0.9  # both narrower than 3 px here
    assert not (fine & (labels == names["backdrop"])).any()
    # fore- and background of the fattening metric: the bars' and the backdrop's disparity
    assert data.foreground_disparity == pytest.approx(float(np.nanmax(d)), abs=1e-4)
    assert data.background_disparity == pytest.approx(float(np.nanmin(d)), abs=1e-4)
    fattening = data.highres["mask_foreground_fattening"] > 0
    assert not (fattening & (labels != names["backdrop"])).any() and fattening.any()
    # the discontinuity band follows the bars' edges: every bar edge column is in it
    edges = np.nonzero(np.diff((labels[480] != names["backdrop"]).astype(int)))[0]
    assert all(data.highres["mask_discontinuities"][480, e] for e in edges)


def test_pyramid_facets_are_planes_and_the_plane_behind_is_parallel():
    scene, camera, caster, gt = caster_gt("pyramids")
    data = region_data(caster, camera, (1, 1), gt, np.zeros((64, 96, 3), np.uint8), scene)
    planes = data.lowres["mask_planes"] > 0
    names = {n: i for i, n in scene.label_names.items()}
    pyramid = gt["labels"] == names["pyramids"]
    assert planes[pyramid].mean() > 0.3  # facets, away from the creases and rims
    assert (data.lowres["mask_pyramids"] > 0).sum() == pyramid.sum()
    # facet normals are constant: on the planes mask every normal is within 1° of its 5×5 window
    n = gt["normals"]
    ys, xs = np.nonzero(planes & pyramid)
    y, x = ys[len(ys) // 2], xs[len(xs) // 2]
    window = n[y - 2 : y + 3, x - 2 : x + 3].reshape(-1, 3)
    assert np.degrees(np.arccos(np.clip(window @ n[y, x], -1, 1))).max() < 1.0


def test_stripes_contrast_masks():
    scene, camera, caster, gt = caster_gt("stripes")
    data = region_data(caster, camera, (1, 1), gt, np.zeros((64, 96, 3), np.uint8), scene)
    names = {n: i for i, n in scene.label_names.items()}
    high = np.isin(gt["labels"], [names[f"stripes_{i}_2"] for i in range(3)])
    assert np.array_equal(data.lowres["mask_high_contrast"] > 0, high)
    assert (data.lowres["mask_low_contrast"] > 0).any()
    # an untextured image is low texture wherever there is a surface
    assert np.array_equal(data.lowres["mask_low_texture"] > 0, gt["valid"])


def test_rendered_dots_export_and_evaluate_with_the_benchmark_protocol(tmp_path):
    """A real Mitsuba render of the dots analogue: /benchmark written and valid, exported with
    the benchmark's file names and cfg keys, and ``lfsynth evaluate`` on the exported folder scores
    missed dots: none for the GT itself, all for an estimate without the dots."""
    from lfsynth.cli.main import main
    from lfsynth.core.lightfield import LightField
    from lfsynth.core.pfm import write_pfm
    from lfsynth.core.validate import validate
    from lfsynth.interop.hci2016 import read_cfg
    from lfsynth.synthesis.render.pipeline import RenderSettings, render_lightfield

    scene = build_scene("dots_noise")
    camera = scene.camera.replace(grid=(3, 3), resolution=(128, 192))
    h5 = render_lightfield(
        scene, str(tmp_path / "dots.h5"), RenderSettings(spp=1, linear="none"), camera
    )
    assert validate(h5) == []
    with LightField(h5) as lf:
        data = regions.read(lf)
        gt = lf.gt("disparity")
    assert data.stratified == "dots" and data.scale == 10
    assert set(np.unique(data.highres["mask_boxes"])) == {0, 1, 2, 3, 4, 5}
    assert set(np.unique(data.highres["mask_dots_by_size"])) == set(range(9))
    folder = tmp_path / "dots_hci"
    assert main(["export", h5, str(folder), "--format", "hci2016"]) == 0
    assert {
        "gt_disp_highres.pfm",
        "mask_boxes_highres.png",
        "mask_dots_by_size_highres.png",
        "mask_background_highres.png",
    } <= {p.name for p in folder.iterdir()}
    raw, values = read_cfg(folder / "parameters.cfg")
    assert values["depth_map_scale"] == 10.0 and raw["meta"]["stratified"] == "dots"
    for method, disparity in (("gt", gt), ("plane", np.full_like(gt, float(np.nanmin(gt))))):
        submission = tmp_path / method
        (submission / "disp_maps").mkdir(parents=True)
        write_pfm(submission / "disp_maps" / "dots_noise.pfm", disparity)
        out = tmp_path / f"report_{method}"
        assert (
            main(["evaluate", str(folder), "--predictions", str(submission), "-o", str(out)]) == 0
        )
        scores = json.loads((out / "metrics.json").read_text())["scenes"]["dots_hci"]["metrics"][
            "benchmark"
        ]
        assert scores["resolution"]["missed_dots_50_0400"] == "highres"
        assert scores["missed_dots_50_0400"] == (0.0 if method == "gt" else 100.0)
        assert "background_mse_100" in scores and (out / "dots_hci_regions.png").is_file()


def test_fine_masks_find_a_thin_pole_and_not_the_floor_at_the_image_edge():
    """A floor that runs out of the bottom of the frame (its disparity rising to the edge) and a
    pole 1.5 px wide standing on it: the pole is fine structure and the floor beside it its
    surrounding, but the floor's last rows are not (an opening cut off at the image edge
    flattens a slope there and used to mark a full-width line)."""
    from lfsynth import CameraGrid
    from lfsynth.synthesis.scene import Scene, materials, shapes, transform
    from lfsynth.synthesis.scene_regions import fine_masks

    camera = CameraGrid(grid=(3, 3), resolution=(48, 48), baseline_m=(0.05, 0.05))
    scene = Scene("floor_and_pole", camera=camera)
    scene.add(  # horizontal, 0.2 m below the cameras (OpenCV frame: y down), z 0.5 .. 20.5 m
        "floor",
        shapes.rectangle(20, 20),
        materials.Diffuse(),
        transform(translate=(0, 0.2, 10.5), rotate_deg=(90, 0, 0)),
    )
    pole_m = 1.5 * 2.0 / camera.focal_length_px  # 1.5 px wide at 2 m
    scene.add(
        "pole",
        shapes.rectangle(pole_m, 3.0),
        materials.Diffuse(),
        transform(translate=(0.1, 0.2 - 1.5, 2.0), rotate_deg=(180, 0, 0)),
    )
    caster = RayCaster.from_scene(scene)
    disparity, labels = highres_gt(caster, camera, 1, 1, 10)
    names = {n: i for i, n in scene.label_names.items()}
    floor = labels == names["floor"]
    # rising to the edge by 0.025 px a high-resolution row: 0.375 px over the opening's half width
    assert floor[-1].all() and np.nanmax(np.diff(disparity[-40:, 0])) > 0.02
    masks = fine_masks(disparity, 10)
    fine, around = masks["mask_fine"], masks["mask_fine_surrounding"]
    pole = labels == names["pole"]
    rows = np.flatnonzero(pole.any(axis=1))
    upper = pole & (np.arange(pole.shape[0]) < rows[0] + 0.75 * (rows[-1] - rows[0]))[:, None]
    assert fine[upper].mean() > 0.99  # its foot stands on the floor, less than 0.15 px before it
    assert not (fine & floor).any()
    assert around[floor].any() and not around[-30:].any()  # beside the pole, not along the edge


def test_low_texture_is_read_from_the_albedo_not_from_the_noisy_light():
    """A wall whose left half is plain grey and right half textured, lit from the right so that
    the plain half lies in the dark: in the 8-spp render the dark half's Monte Carlo noise and
    the light's falloff are all the "texture" there is; the albedo the masks are read from
    (``texture_view``, a real Mitsuba render) holds the paint alone, so the plain half is low
    texture and the textured half is not, whatever the light."""
    from lfsynth import CameraGrid
    from lfsynth.synthesis.render.mitsuba import MitsubaRenderer
    from lfsynth.synthesis.render.pipeline import texture_view
    from lfsynth.synthesis.scene import Scene, lights, materials, shapes, textures, transform
    from lfsynth.synthesis.scene_regions import low_texture_mask

    camera = CameraGrid(grid=(3, 3), resolution=(40, 48), baseline_m=(0.01, 0.01))
    scene = Scene("half_painted", camera=camera)
    for name, x, material in (
        ("plain", -1.0, materials.Diffuse((0.5, 0.5, 0.5))),
        ("painted", 1.0, materials.Diffuse(textures.noise(256, cells=24, seed=1))),
    ):
        scene.add(name, shapes.rectangle(2, 4), material, transform((x, 0, 3), (180, 0, 0)))
    scene.add_light(lights.PointLight((3.0, 0.0, 1.0), (20.0, 20.0, 20.0)))
    texture = texture_view(scene, camera, (1, 1))
    assert texture.shape == (40, 48, 3) and texture.dtype == np.uint8
    valid = np.ones((40, 48), bool)
    low = low_texture_mask(texture, valid)
    left, right = slice(3, 20), slice(28, 45)  # 4 px clear of the seam at column 24
    assert low[5:-5, left].all() and low[5:-5, right].mean() < 0.1
    render = MitsubaRenderer(scene, camera, spp=8).render_view(1, 1, 0)
    from lfsynth.core.color import srgb_from_linear

    lit = srgb_from_linear(render[..., :3])
    assert lit[..., left, :].mean() < lit[..., right, :].mean()  # the plain half is the dark one
    assert low_texture_mask(lit, valid)[5:-5, left].mean() < 0.5  # the noise reads as texture
