"""Benchmark quality, measured: per scene, a light field at a noise target and one with about 4×
the samples (half the target), and how far the estimators' metrics move between them.

Benchmark quality (``--quality benchmark``, docs/rendering.md, "One quality knob") is defined by
the estimators: the ``st``, ``stereo`` and ``double`` metrics (MSE×100 and BadPix0.07, layer 0, all
pixels of full views) move by less than 5% relative when the samples are quadrupled. Per scene
this prints, for both renders: samples per pixel (mean over all pixels, and the 99th percentile),
render and job time, the noise reached (the worst view's p99), the metrics; then each metric's
relative change and the verdict, and what adaptive sampling saved: the samples a uniform render
would need for the same target (every pixel as many as 99% of the pixels need, from each view's
noise and sample maps by the ``1 / sqrt(samples)`` law) against those spent.

Run: ``.venv/bin/python benchmarks/quality.py [--scenes default mirror_curved glass_thick]
[--grid 9x9] [--size 256] [--target DN] [--cross-view]`` (``benchmarks/render.py --quality`` runs
the same). Renders are kept in ``--cache`` and an interrupted one resumes on the next run.
"""

from __future__ import annotations

import argparse
import os

import denoise as denoise_benchmark  # benchmarks/denoise.py, beside this script
import numpy as np
from tqdm import tqdm

import lfsynth
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.quality import PRESETS, STABLE_CHANGE, Quality
from lfsynth.synthesis.scene.scripts import build_scene

METHODS = ("st", "stereo", "double")
SCENES = ("default", "mirror_curved", "glass_thick")


def settings_at(target: float, cross_view: bool = False) -> RenderSettings:
    """Benchmark quality's settings with the noise target ``target`` (DN), noise maps kept; with
    ``cross_view`` the cross-view mean too (its noise target is then the views' before it)."""
    preset = PRESETS[Quality.BENCHMARK]
    return RenderSettings(
        spp=preset.spp,
        noise_target=target,
        max_spp=preset.max_spp * 4,
        denoise=preset.denoise,
        cross_view=cross_view or preset.cross_view,
        noise_map=True,
        linear="float16" if cross_view else "none",
        highres_scale=0,
    )


def figures(path: str, target: float) -> dict:
    """The samples, time, noise and metrics of the light field at ``path``."""
    with lfsynth.open(path) as lf:
        camera = lf.camera
        spent, uniform, p99s = [], [], []
        for v, h in camera.views():
            counts = lf.render_data("spp_map", v, h).astype(np.float64)
            noise = lf.render_data("noise_map", v, h).astype(np.float64)
            needed = counts * (noise / target) ** 2  # 1/sqrt(n): what each pixel needs
            spent.append(counts.mean())
            uniform.append(max(float(np.quantile(needed, 0.99)), float(np.quantile(counts, 0.01))))
            p99s.append(float(np.quantile(counts, 0.99)))
        timings = lf.meta("provenance")["job"]["timings_s"]
        quality = lf.image_quality()
        return {
            "spp_mean": float(np.mean(spent)),
            "spp_p99": float(np.max(p99s)),
            "uniform_spp": float(np.mean(uniform)),
            "render_s": timings.get("render_s", float("nan")),
            "total_s": sum(v for v in timings.values() if isinstance(v, (int, float))),
            "noise_p99": quality["noise_p99_dn"][1],
            "metrics": denoise_benchmark.estimator_metrics(lf, METHODS),
        }


def rendered(scene, camera, settings: RenderSettings, path: str) -> str:
    """The light field at ``path``, rendered (or resumed) with ``settings`` when not complete."""
    if not os.path.exists(path):
        with tqdm(total=camera.V * camera.H, desc=os.path.basename(path), unit="view") as bar:
            render_lightfield(scene, path, settings, camera, on_view=lambda v, h: bar.update())
    return path


def measure(name: str, grid, size: int, target: float, cache: str, cross_view=False) -> bool:
    """Print one scene's figures; True when every metric moved less than STABLE_CHANGE."""
    scene = build_scene(name)
    camera = scene.camera.replace(grid=grid, resolution=(size, size))
    stem = os.path.join(cache, f"{name}_{grid[0]}x{grid[1]}_{size}{'_cross' if cross_view else ''}")
    print(f"scene {name!r}, {grid[0]}x{grid[1]} views of {size}², target {target:g} DN:")
    runs = {}
    for label, t in (("target", target), ("4x samples", target / 2)):
        path = rendered(scene, camera, settings_at(t, cross_view), f"{stem}_{t:g}.h5")
        run = figures(path, t)
        runs[label] = run
        metrics = ", ".join(f"{m} {a:.3f}/{b:.2f}%" for m, (a, b) in run["metrics"].items())
        print(
            f"  {label:<10} ({t:g} DN): {run['spp_mean']:7.1f} spp mean, p99 {run['spp_p99']:.0f}; "
            f"render {run['render_s'] / 60:.1f} min, job {run['total_s'] / 60:.1f} min; noise p99 "
            f"{run['noise_p99']:.2f} DN | MSE×100/BadPix0.07 {metrics}",
            flush=True,
        )
    base, more = runs["target"], runs["4x samples"]
    stable = True
    for method in METHODS:
        for k, label in ((0, "MSE×100"), (1, "BadPix0.07")):
            a, b = base["metrics"][method][k], more["metrics"][method][k]
            change = abs(a - b) / max(abs(b), 1e-12)
            stable &= change < STABLE_CHANGE
            verdict = "stable" if change < STABLE_CHANGE else "MOVES"
            print(f"  {method:>6} {label:<10}: {a:.3f} -> {b:.3f} ({100 * change:.1f}%) {verdict}")
    print(
        f"  samples 4x: {more['spp_mean'] / base['spp_mean']:.1f}x the mean; adaptive sampling "
        f"spent {base['spp_mean']:.0f} spp mean where uniform sampling needs about "
        f"{base['uniform_spp']:.0f} ({100 * (1 - base['spp_mean'] / base['uniform_spp']):.0f}% "
        f"saved); benchmark quality {'MET' if stable else 'NOT met'} at {target:g} DN",
        flush=True,
    )
    return stable


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    parser.add_argument("--grid", default="9x9", help="views VxH (default 9x9)")
    parser.add_argument("--size", type=int, default=256, help="image size in px (default 256)")
    parser.add_argument(
        "--target",
        type=float,
        default=PRESETS[Quality.BENCHMARK].noise_target,
        help="noise target in DN (default: benchmark quality's)",
    )
    parser.add_argument(
        "--cross-view",
        action="store_true",
        help="with the cross-view mean (lfsynth render --cross-view) after the adaptive rounds",
    )
    parser.add_argument(
        "--cache",
        default=os.path.join("benchmarks", ".cache", "quality"),
        help="folder of the renders (kept, and resumed when interrupted)",
    )
    args = parser.parse_args(argv)
    os.makedirs(args.cache, exist_ok=True)
    grid = tuple(int(n) for n in args.grid.lower().split("x"))
    print(f"{os.cpu_count()} CPU cores", flush=True)
    for name in args.scenes:
        measure(name, grid, args.size, args.target, args.cache, args.cross_view)


if __name__ == "__main__":
    main()
