"""Views that agree (``--cross-view``): diffuse pixels as the mean of every view's estimate of their
surface point.

References: a render of the same views with 64× the samples (the Monte Carlo truth the mean must
come closer to, and the error its noise map must predict), the exact ground truth's warp between
views (photo-consistency, measured in the images), and an uninterrupted job (for a resumed one).
"""

from __future__ import annotations

import numpy as np
import pytest

import lfsynth
from lfsynth.cli.main import main
from lfsynth.core.color import srgb_encoded
from lfsynth.core.validate import validate
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.cross_view import usable_pixels
from lfsynth.synthesis.scene.scripts import build_scene

GRID, SIZE = (3, 3), (40, 40)


def _dn(linear: np.ndarray) -> np.ndarray:
    return srgb_encoded(linear).astype(np.float64) * 255.0


def _linear(lf) -> np.ndarray:
    V, H = lf.camera.grid
    return np.stack([np.stack([lf.view_linear(v, h) for h in range(H)]) for v in range(V)])


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """``default`` (occluding box, sphere, mirror, glass before a textured panel) at 8 spp, plain
    and with the cross-view mean (same seeds), and at 512 spp."""
    tmp = tmp_path_factory.mktemp("cross_view")
    scene = build_scene("default")
    camera = scene.camera.replace(grid=GRID, resolution=SIZE)
    out = {}
    for name, settings in (
        ("plain", RenderSettings(spp=8, noise_map=True, linear="float32", highres_scale=0)),
        ("cross", RenderSettings(spp=8, cross_view=True, linear="float32", highres_scale=0)),
        (
            "cross, seed 1",
            RenderSettings(spp=8, cross_view=True, linear="float32", highres_scale=0, seed=1),
        ),
        ("reference", RenderSettings(spp=512, linear="float32", highres_scale=0, seed=7)),
    ):
        out[name] = str(tmp / f"{name.replace(', ', '_').replace(' ', '')}.h5")
        render_lightfield(scene, out[name], settings, camera)
    return out


def test_the_mean_comes_closer_to_the_converged_views_and_its_noise_map_says_how_close(renders):
    """On the pixels the pass replaced, the error against a render with 64× the samples falls by
    at least 1.5× (interpolating the other views blurs fine texture a little: that part of the
    error is no noise); the noise map reports the noise, measured between two cross-view renders
    with independent seeds, within 30%; pixels not replaced are the plain render's, bit for bit."""
    with (
        lfsynth.open(renders["plain"]) as plain,
        lfsynth.open(renders["cross"]) as cross,
        lfsynth.open(renders["cross, seed 1"]) as other,
        lfsynth.open(renders["reference"]) as ref,
    ):
        assert validate(renders["cross"]) == []
        replaced = cross.render_data("cross_view")[()]
        assert 0.3 < replaced.mean() < 0.95
        truth = _dn(_linear(ref))
        before = (_dn(_linear(plain)) - truth)[replaced]
        after = (_dn(_linear(cross)) - truth)[replaced]
        rms_before, rms_after = np.sqrt((before**2).mean()), np.sqrt((after**2).mean())
        assert rms_after < rms_before / 1.5, (rms_before, rms_after)
        both = replaced & other.render_data("cross_view")[()]
        noise = (_dn(_linear(cross)) - _dn(_linear(other)))[both] / np.sqrt(2)
        measured = np.sqrt((noise**2).mean())
        reported = np.sqrt((cross.render_data("noise_map")[()][both].astype(float) ** 2).mean())
        assert reported == pytest.approx(measured, rel=0.3), (reported, measured)
        kept = ~replaced
        assert np.array_equal(_linear(cross)[kept], _linear(plain)[kept])


def test_the_views_agree_as_the_exact_warp_says(renders):
    """Every view warped onto the centre view with the exact GT disparity: on diffuse pixels off
    edges the cross-view light field disagrees with itself less than the plain one, and no more
    than the 64×-sample reference does."""

    def disagreement(path: str) -> float:
        import cv2

        with lfsynth.open(path) as lf:
            cam, (cv, ch) = lf.camera, lf.camera.center_view
            gt = {n: lf.gt(n, cv, ch) for n in ("valid", "edges", "material")}
            mask = cv2.erode(
                usable_pixels(gt, lf.material_classes).astype(np.uint8), np.ones((5, 5), np.uint8)
            ).astype(bool)
            d = np.nan_to_num(lf.gt("disparity", cv, ch)).astype(np.float32)
            centre = _dn(lf.view_linear(cv, ch))
            ys, xs = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float32)
            errors = []
            for v, h in cam.views():
                if (v, h) != (cv, ch):
                    warped = cv2.remap(
                        _dn(lf.view_linear(v, h)).astype(np.float32),
                        xs - d * (h - ch),
                        ys - d * (v - cv),
                        cv2.INTER_CUBIC,
                    )
                    errors.append(((warped - centre)[mask] ** 2).mean())
            return float(np.sqrt(np.mean(errors)))

    plain, cross, ref = (disagreement(renders[k]) for k in ("plain", "cross", "reference"))
    assert cross < plain / 2, (plain, cross)
    assert cross <= ref * 1.1, (cross, ref)


@pytest.mark.parametrize("stop", ["in the pass", "after the pass"])
def test_an_interrupted_job_resumes_to_the_uninterrupted_result(tmp_path, monkeypatch, stop):
    """A job stopped while the pass replaces views resumes: the views it had replaced are
    rendered again (their seeds reproduce them) and the pass runs over all. One stopped after the
    pass (in the high-resolution GT) does not average its views twice. Either way the result
    equals an uninterrupted job's."""
    from lfsynth.core.writer import LightFieldWriter
    from lfsynth.synthesis.render import pipeline

    scene = build_scene("lambertian_small")
    camera = scene.camera.replace(grid=(2, 2), resolution=(24, 24))
    settings = RenderSettings(spp=4, cross_view=True, linear="float32", highres_scale=2)
    whole = tmp_path / "whole.h5"
    render_lightfield(scene, str(whole), settings, camera)
    real_replace, real_regions, calls = (
        LightFieldWriter.replace_images,
        pipeline.write_region_data,
        [],
    )

    def replace_then_stop(self, *args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(args[:2])
        return real_replace(self, *args, **kwargs)

    def stop_in_the_regions(*args, **kwargs):
        raise KeyboardInterrupt

    if stop == "in the pass":
        monkeypatch.setattr(LightFieldWriter, "replace_images", replace_then_stop)
    else:
        monkeypatch.setattr(pipeline, "write_region_data", stop_in_the_regions)
    resumed = tmp_path / "resumed.h5"
    with pytest.raises(KeyboardInterrupt):
        render_lightfield(scene, str(resumed), settings, camera)
    monkeypatch.undo()
    assert not resumed.exists() and (tmp_path / "resumed.h5.partial").exists()
    render_lightfield(scene, str(resumed), settings, camera)
    assert pipeline.write_region_data is real_regions
    with lfsynth.open(whole) as a, lfsynth.open(resumed) as b:
        assert b.render_data("cross_view")[()].any()
        assert np.array_equal(a.views(), b.views())
        assert np.array_equal(_linear(a), _linear(b))
        assert np.array_equal(a.render_data("cross_view")[()], b.render_data("cross_view")[()])
        assert np.array_equal(a.render_data("noise_map")[()], b.render_data("noise_map")[()])


def test_what_the_mean_cannot_work_with_is_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match="reads the rendered views back"):
        RenderSettings(cross_view=True, linear="none")
    with pytest.raises(ValueError, match="not denoised"):
        RenderSettings(cross_view=True, denoise=True)
    out = tmp_path / "o.h5"
    for scene, extra, problem in (
        ("dots_noise", [], "dots_noise.py: the scene adds sensor noise to its views"),
        ("default", ["--denoise"], "drop --denoise"),
        ("default", ["--linear", "none"], "drop --linear none"),
        ("default", ["--quality", "benchmark"], "drop --cross-view or the quality"),
    ):
        code = main(["render", scene, "-o", str(out), "--cross-view", *extra])
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        assert code == 2 and len(err) == 1 and "--cross-view" in err[0] and problem in err[0], err
        assert not out.exists()
