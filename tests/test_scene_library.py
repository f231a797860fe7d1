"""Every bundled scene renders at tiny size into a valid light field with its promised GT."""

from __future__ import annotations

import numpy as np
import pytest

import lfsynth
from lfsynth.analysis.metrics import evaluate
from lfsynth.core import regions
from lfsynth.core.validate import validate
from lfsynth.interop import export_lightfield
from lfsynth.interop.hci2016 import read_cfg
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene, load_module, scene_index, scene_path

SCENES = sorted(scene_index())
NEEDS_LAYER1 = {"default", "glass_pane", "glass_thick", "mirror_plane", "mirror_curved", "mixed"}
#: The library's analogues of the benchmark's stratified scenes, and the masks their metrics need.
STRATIFIED = {
    "occlusion_comb": ("backgammon", {"mask_foreground_fattening", "mask_foreground_thinning"}),
    "dots_noise": ("dots", {"mask_background", "mask_boxes", "mask_dots_by_size"}),
    "pyramids": ("pyramids", {"mask_pyramids", "mask_plane"}),
    "stripes": ("stripes", {"mask_low_texture", "mask_high_contrast", "mask_low_contrast"}),
}
GENERIC_MASKS = {
    "mask_planes",
    "mask_smooth_surfaces",
    "mask_discontinuities",
    "mask_fine",
    "mask_fine_surrounding",
    "mask_low_texture",
}
#: Keys of the benchmark's parameters.cfg that the toolkit reads.
CFG_KEYS = {
    "focal_length_mm",
    "image_resolution_x_px",
    "image_resolution_y_px",
    "sensor_size_mm",
    "fstop",
    "num_cams_x",
    "num_cams_y",
    "baseline_mm",
    "focus_distance_m",
    "center_cam_x_m",
    "center_cam_y_m",
    "center_cam_z_m",
    "center_cam_rx_rad",
    "center_cam_ry_rad",
    "center_cam_rz_rad",
    "disp_min",
    "disp_max",
    "frustum_disp_min",
    "frustum_disp_max",
    "depth_map_scale",
}


def test_library_is_complete():
    categories = [c for c, _ in scene_index().values()]
    assert len(SCENES) >= 15
    for category in ("stratified", "lambertian", "non-lambertian", "segmentation"):
        assert category in categories
    for name in SCENES:
        doc = load_module(scene_path(name)).__doc__
        assert doc and "GT" in doc, f"{name}: the docstring must say which GT the scene provides"


@pytest.mark.parametrize("name", SCENES)
def test_scene_renders_and_validates(tmp_path, name):
    scene = build_scene(name)
    camera = scene.camera.replace(grid=(3, 3), resolution=(24, 24))
    path = str(tmp_path / f"{name}.h5")
    render_lightfield(scene, path, RenderSettings(spp=1, linear="none"), camera)
    assert validate(path) == []
    with lfsynth.open(path) as lf:
        assert lf.category == scene.category
        assert np.isfinite(lf.gt("depth")).mean() > 0.95  # a backdrop behind everything
        labels = set(np.unique(lf.gt_all("labels")).tolist())
        assert len(labels) >= 2
        if name in NEEDS_LAYER1:
            assert lf.gt_all("valid", layer=1).any(), "mirror or glass in view gives a layer 1"
        # the benchmark's evaluation data: 10x GT, the region masks, the stratified scene's own
        data = regions.read(lf)
        kind, own = STRATIFIED.get(name, ("", set()))
        assert data.highres["gt_disp"].shape == (240, 240) and data.stratified == kind
        assert GENERIC_MASKS | own <= set(data.mask_names())
        gt = lf.gt("disparity")
        scores = evaluate(lf, np.where(np.isfinite(gt), gt + 0.05, gt))["benchmark"]
        assert {
            "discontinuities_0070",
            "bumpiness_planes_100_0050",
            "mae_planes",
            "fine_thinning_0150",
        } <= set(scores)
        folder = tmp_path / "hci"
        export_lightfield(lf, "hci2016", folder)
    files = {p.name for p in folder.iterdir()}
    assert {
        "gt_disp_highres.pfm",
        "mask_planes_lowres.png",
        "mask_discontinuities_highres.png",
    } <= files
    assert {f"{stem}_{res}.png" for stem in own for res in ("lowres", "highres")} <= files
    raw, _ = read_cfg(folder / "parameters.cfg")
    assert CFG_KEYS <= {key for section in raw.values() for key in section}
