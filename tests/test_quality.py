"""The quality knob: ``--quality draft|benchmark`` stands for its preset, a light field says which
quality it was rendered at, and never claims one it was not.

References: the noise the views really have, measured between two independent renders of the
same settings (for the benchmark preset's target), and the presets as docs/rendering.md states
them.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import uniform_filter

import lfsynth
from lfsynth.cli.main import main
from lfsynth.core.color import srgb_encoded
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.mc_noise import WINDOW
from lfsynth.synthesis.render.mitsuba import MitsubaOptions
from lfsynth.synthesis.render.quality import PRESETS, Quality, preset
from lfsynth.synthesis.scene.scripts import build_scene


def test_a_quality_is_its_preset():
    for quality in Quality:
        settings = RenderSettings.at_quality(quality, seed=3)
        p = PRESETS[quality]
        assert (settings.spp, settings.noise_target, settings.max_spp, settings.denoise) == (
            p.spp,
            p.noise_target,
            p.max_spp,
            p.denoise,
        )
        assert settings.quality == str(quality) and settings.seed == 3
    assert PRESETS[Quality.BENCHMARK].noise_target is not None  # benchmark: to a noise target
    assert not PRESETS[Quality.BENCHMARK].denoise  # the denoiser is not validated for it
    assert PRESETS[Quality.DRAFT].noise_target is None


def test_a_light_field_never_claims_a_quality_it_was_not_rendered_at():
    p = preset("benchmark")
    with pytest.raises(ValueError, match="benchmark quality sets spp itself"):
        RenderSettings(spp=32, noise_target=p.noise_target, max_spp=p.max_spp, quality="benchmark")
    with pytest.raises(ValueError, match="noise_target, denoise"):
        RenderSettings(spp=8, noise_target=1.0, denoise=False, quality="draft")
    with pytest.raises(ValueError, match="view by view"):
        RenderSettings.at_quality("benchmark", options=MitsubaOptions(mode="batch"))
    with pytest.raises(ValueError, match="view by view"):
        RenderSettings.at_quality("benchmark", options=MitsubaOptions(sampler="independent"))
    with pytest.raises(ValueError, match="quality must be one of draft, benchmark"):
        RenderSettings.at_quality("final")


def test_benchmark_quality_meets_its_target_in_the_noise_the_views_really_have(tmp_path):
    """Two renders at benchmark quality with different seeds: the noise between them (per pixel,
    sqrt(2) times a view's own) confirms the target each render reports having met, and both
    files say they are at benchmark quality."""
    scene = build_scene("lambertian_small")
    camera = scene.camera.replace(grid=(1, 2), resolution=(24, 24))
    views = []
    for seed in (0, 1):
        out = tmp_path / f"b{seed}.h5"
        render_lightfield(
            scene,
            str(out),
            RenderSettings.at_quality("benchmark", seed=seed, linear="float32", highres_scale=0),
            camera,
        )
        with lfsynth.open(out) as lf:
            q = lf.image_quality()
            assert q["quality"] == "benchmark" and q["views_over_target"] == 0
            assert q["noise_p99_dn"][1] <= preset("benchmark").noise_target
            views.append(srgb_encoded(lf.view_linear(0, 0)).astype(np.float64) * 255)
    # one render's noise: the RMS difference of the two over the noise map's window, / sqrt(2)
    squared = uniform_filter((views[0] - views[1]) ** 2, size=(WINDOW, WINDOW, 3), mode="reflect")
    noise = np.sqrt(squared.mean(axis=-1) / 2)
    # 99% of the pixels under the target, with room for a windowed estimate of 147 values
    assert np.quantile(noise, 0.99) < 1.3 * preset("benchmark").noise_target


def test_draft_quality_from_the_cli_and_what_info_says(tmp_path, capsys):
    out = tmp_path / "d.h5"
    code = main(
        [
            "render",
            "lambertian_small",
            "-o",
            str(out),
            "--grid",
            "1x2",
            "--resolution",
            "16x16",
            "--quality",
            "draft",
            "--highres-scale",
            "0",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "draft quality: 8 spp" in captured.out and "denoised" in captured.out
    with lfsynth.open(out) as lf:
        settings = lf.meta("render")["settings"]
        assert settings["quality"] == "draft" and settings["spp"] == 8 and settings["denoise"]
    assert main(["info", str(out)]) == 0
    assert "draft quality: 8 spp" in capsys.readouterr().out


def test_dataset_generate_benchmark_means_benchmark_quality(tmp_path):
    import argparse

    from lfsynth.cli.dataset import _settings

    args = argparse.Namespace(
        count=1,
        seed=0,
        backend="mitsuba",
        grid="1x2",
        resolution="16x16",
        baseline_mm=None,
        focus_m=None,
        spp=None,
        noise_target=None,
        max_spp=None,
        denoise=False,
        quality=None,
        benchmark=True,
        disparity_range="-2:2",
        mirror_fraction=0.15,
        glass_fraction=0.15,
        workers=None,
        scheduler=None,
    )
    settings, _ = _settings(args)
    p = preset("benchmark")
    assert settings.quality == "benchmark" and settings.noise_target == p.noise_target
    assert (settings.spp, settings.max_spp, settings.denoise) == (p.spp, p.max_spp, p.denoise)


def test_the_quality_benchmark_prints_its_verdict(tmp_path, capsys):
    """``benchmarks/quality.py`` end to end on a tiny light field: both renders, their figures
    and a verdict per metric (the measurement docs/rendering.md reports at full size)."""
    import importlib.util
    import sys

    from helpers import ROOT

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        spec = importlib.util.spec_from_file_location("quality", ROOT / "benchmarks" / "quality.py")
        quality = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(quality)
        args = ["--scenes", "lambertian_small", "--grid", "3x3", "--size", "24", "--target", "6"]
        quality.main([*args, "--cache", str(tmp_path)])
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    out = capsys.readouterr().out
    assert "target     (6 DN)" in out and "4x samples (3 DN)" in out
    assert (
        sum(line.strip().startswith(("st ", "stereo ", "double ")) for line in out.splitlines())
        == 6
    )
    assert "% saved); benchmark quality" in out
    # the renders are kept for the next run (and an interrupted one resumes)
    assert len(list(tmp_path.glob("*.h5"))) == 2
