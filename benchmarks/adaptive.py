"""Adaptive against uniform sampling at the same noise target: samples, time and estimator metrics.

Per scene, light fields are rendered to one noise target (99% of each view's pixels under it, no
denoiser) twice with each of:

With ``--denoise`` the target is the noise between the denoised halves.

- ``uniform``: every pixel of a view gets the same samples, in whole-view passes with Mitsuba's
  ``independent`` sampler (``--sampler independent``);
- ``adaptive``: the default, rounds over the pixels still above the target
  (lfsynth.synthesis.render.adaptive), whose pixels get multijitter sets of 16 and independent
  singles (lfsynth.synthesis.render.mitsuba_pixels).

It prints the mean and most samples a pixel got, seconds per view, the noise reached, and the
``st``, ``stereo`` and ``double`` estimators' MSE×100 and BadPix0.07 (layer 0, all pixels) of each
render; then, per metric, the adaptive-uniform difference of the seed means against the
seed-to-seed spread (the largest difference between two renders of one mode), and the samples and
time adaptive sampling saved. Run: ``.venv/bin/python benchmarks/adaptive.py [--scenes ...]
[--grid 5x5] [--size 96] [--target 3] [--seeds 0 1]``; renders are cached in ``--cache``.
"""

from __future__ import annotations

import argparse
import os

import denoise as denoise_benchmark  # benchmarks/denoise.py, beside this script
import numpy as np

import lfsynth
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.mitsuba import MitsubaOptions
from lfsynth.synthesis.scene.scripts import build_scene

METHODS = ("st", "stereo", "double")


def estimator_metrics(lf) -> dict[str, tuple[float, float]]:
    """Per method of :data:`METHODS`, (MSE×100, BadPix0.07) on layer 0, all pixels."""
    return denoise_benchmark.estimator_metrics(lf, METHODS)


MODES = {"uniform": "independent", "adaptive": None}


def render_one(
    scene, camera, mode: str, seed: int, target: float, denoise: bool, path: str
) -> dict:
    """One light field of ``mode`` (cached at ``path``) and its figures."""
    if not os.path.exists(path):
        settings = RenderSettings(
            spp=8,
            noise_target=target,
            max_spp=8192,
            denoise=denoise,
            seed=seed,
            linear="none",
            highres_scale=0,
            options=MitsubaOptions(sampler=MODES[mode]),
        )
        render_lightfield(scene, path, settings, camera)
    with lfsynth.open(path) as lf:
        quality = lf.image_quality()
        seconds = lf.meta("provenance")["job"]["timings_s"]["render_s"] / camera.V / camera.H
        return {
            "spp_mean": quality["spp_mean"],
            "spp_max": quality["spp"][1],
            "p99": quality["noise_p99_dn"],
            "seconds": seconds,
            "metrics": estimator_metrics(lf),
        }


def compare(name: str, grid, size: int, target: float, denoise: bool, seeds, cache: str) -> None:
    scene = build_scene(name)
    camera = scene.camera.replace(grid=grid, resolution=(size, size))
    label = " (denoised)" if denoise else ""
    print(f"scene {name!r}, {grid[0]}x{grid[1]} views of {size}², target {target:g} DN{label}:")
    runs: dict[str, list[dict]] = {}
    for mode in MODES:
        runs[mode] = []
        for seed in seeds:
            stem = f"{name}_{grid[0]}x{grid[1]}_{size}_{target:g}{'d' if denoise else ''}"
            path = os.path.join(cache, f"{stem}_{mode}_{seed}.h5")
            run = render_one(scene, camera, mode, seed, target, denoise, path)
            runs[mode].append(run)
            metrics = ", ".join(f"{m} {a:.3f}/{b:.1f}%" for m, (a, b) in run["metrics"].items())
            print(
                f"  {mode:<9} seed {seed}: {run['spp_mean']:7.1f} spp mean (pixels up to "
                f"{run['spp_max']}), {run['seconds']:.2f} s/view, noise p99 "
                f"{run['p99'][0]:.2f}-{run['p99'][1]:.2f} DN | {metrics}"
            )
    for method in METHODS:
        for k, label in ((0, "MSE×100"), (1, "BadPix0.07")):
            values = {mode: [r["metrics"][method][k] for r in runs[mode]] for mode in MODES}
            spread = max(max(v) - min(v) for v in values.values())
            diff = np.mean(values["adaptive"]) - np.mean(values["uniform"])
            verdict = "within" if abs(diff) <= spread else "OUTSIDE"
            print(
                f"  {method:>6} {label:<10}: adaptive - uniform {diff:+.3f}, seed-to-seed spread "
                f"{spread:.3f} -> {verdict}"
            )
    spp = {mode: np.mean([r["spp_mean"] for r in runs[mode]]) for mode in MODES}
    seconds = {mode: np.mean([r["seconds"] for r in runs[mode]]) for mode in MODES}
    print(
        f"  saved: {100 * (1 - spp['adaptive'] / spp['uniform']):.0f}% of the samples "
        f"({spp['uniform']:.0f} -> {spp['adaptive']:.0f} spp mean), "
        f"{100 * (1 - seconds['adaptive'] / seconds['uniform']):.0f}% of the render time "
        f"({seconds['uniform']:.2f} -> {seconds['adaptive']:.2f} s/view)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["mirror_plane", "glass_pane", "default"])
    parser.add_argument("--grid", default="5x5", help="views VxH (default 5x5)")
    parser.add_argument("--size", type=int, default=96, help="image size in px (default 96)")
    parser.add_argument("--target", type=float, default=3.0, help="noise target, DN (default 3)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument(
        "--denoise", action="store_true", help="denoise (the target is then the denoised noise)"
    )
    parser.add_argument(
        "--cache",
        default=os.path.join("benchmarks", ".cache", "adaptive"),
        help="folder of the cached renders",
    )
    args = parser.parse_args()
    os.makedirs(args.cache, exist_ok=True)
    grid = tuple(int(n) for n in args.grid.lower().split("x"))
    for name in args.scenes:
        compare(name, grid, args.size, args.target, args.denoise, args.seeds, args.cache)


if __name__ == "__main__":
    main()
