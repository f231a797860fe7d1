"""Every bundled scene renders at tiny size into a valid light field with its promised GT."""
from __future__ import annotations

import numpy as np
import pytest

import lfsynth
from lfsynth.render import RenderSettings, render_lightfield
from lfsynth.scene.scripts import build_scene, load_module, resolve, scene_index
from lfsynth.validate import validate

SCENES = sorted(scene_index())
NEEDS_LAYER1 = {"default", "glass_pane", "glass_thick", "mirror_plane", "mirror_curved", "mixed"}


def test_library_is_complete():
    categories = [c for c, _ in scene_index().values()]
    assert len(SCENES) >= 15
    for category in ("stratified", "lambertian", "non-lambertian", "segmentation"):
        assert category in categories
    for name in SCENES:
        doc = load_module(resolve(name)).__doc__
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
