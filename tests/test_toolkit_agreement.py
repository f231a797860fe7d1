"""``lfsynth evaluate --hci`` against the HCI toolkit's definitions computed independently
(``tests/toolkit_reference.py``) on every library scene exported to an HCI 2016 folder: the same
metric ids, equal to 1e-4."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from toolkit_reference import scores as toolkit_scores

from lfsynth.cli.main import main
from lfsynth.core.lightfield import LightField
from lfsynth.core.pfm import write_pfm
from lfsynth.interop import export_lightfield
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene, list_scenes

SIZE = 64  # 15 px border: 34 × 34 px scored at low resolution, 340 × 340 at high


def hostile_estimate(gt: np.ndarray, camera, seed: int) -> np.ndarray:
    """float32 [Y, X]: the GT with smooth and random errors, a few NaN, +inf and −inf, and a
    patch beyond infinity (negative depth), everything the toolkit treats its own way."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0 : gt.shape[0], 0 : gt.shape[1]]
    finite = np.where(np.isfinite(gt), gt, 0.0)
    est = finite + 0.08 * np.sin(x / 3.0) * np.cos(y / 5.0) + rng.normal(0, 0.03, gt.shape)
    est[rng.random(gt.shape) < 0.2] += 0.5  # coarse errors: BadPix, fattening, missed dots
    flat = est.reshape(-1)
    picks = rng.choice(flat.size, 60, replace=False)
    flat[picks[:20]], flat[picks[20:40]], flat[picks[40:50]] = np.nan, np.inf, -np.inf
    if math.isfinite(camera.focus_distance_m):  # beyond infinity: d < -f·b/Zf
        beyond = -camera.focal_length_px * camera.baseline_m[0] / camera.focus_distance_m - 0.7
        est[28:34, 20:30] = beyond
    return est.astype(np.float32)


@pytest.mark.parametrize("name", sorted(list_scenes()))
def test_hci_scores_equal_the_toolkits_definitions_on_an_exported_library_scene(tmp_path, name):
    scene = build_scene(name)
    camera = scene.camera.replace(grid=(3, 3), resolution=(SIZE, SIZE))
    h5 = tmp_path / f"{name}.h5"
    render_lightfield(scene, str(h5), RenderSettings(spp=1), camera)
    folder = tmp_path / name
    with LightField(str(h5)) as lf:
        export_lightfield(lf, "hci2016", folder)
        est = hostile_estimate(lf.gt("disparity"), lf.camera, seed=len(name))
    write_pfm(tmp_path / "est.pfm", est)
    report = tmp_path / "report"
    argv = ["evaluate", str(folder), "--predictions", str(tmp_path / "est.pfm"), "--hci"]
    assert main([*argv, "-o", str(report)]) == 0
    ((_, entry),) = json.loads((report / "metrics.json").read_text())["scenes"].items()
    ours = {k: v for k, v in entry["metrics"]["benchmark"].items() if k != "resolution"}
    theirs = toolkit_scores(folder, est)
    assert set(ours) == set(theirs), (sorted(set(ours) ^ set(theirs)), name)
    for key, value in theirs.items():
        if math.isnan(value):
            assert math.isnan(ours[key]), (key, ours[key])
        else:
            assert ours[key] == pytest.approx(value, abs=1e-4), (key, ours[key], value)
