"""The GPU path, proved on the device: a light field rendered with ``cuda_ad_rgb`` to a noise
target, checked against a CPU render of the same pixels within their measured noise.

Renders the views of a scene (default ``default``, 9×9 × 512²; the checked views first, no view
started after ``--budget-s``) with lfsynth's adaptive pixel sampling
(lfsynth.synthesis.render.adaptive) to ``--target`` DN without a denoiser (OpenImageDenoise, 171
MB installed, does not fit the bundle). Then it renders a window of ``--check-views`` views again
with a CPU variant (``llvm_ad_rgb``, else ``scalar_rgb``) and compares them pixel by pixel: the
GPU's mean minus the CPU's, over the square root of the sum of both measured variances, must look
like noise (RMS of that z-score within 0.75–1.33, mean within ±0.2, mean brightness within
0.5%). Prints the time per view and per scene and writes ``device_check.json`` (and the centre
view as a PNG) into ``--out``.

Needs only numpy, scipy, OpenCV and the bundle of ``benchmarks/device_bundle.py``;
``benchmarks/device_check.sh`` runs it on the device, ``--variant llvm_ad_rgb`` dry-runs it here.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from lfsynth.core.color import srgb_encoded, srgb_from_linear  # noqa: E402
from lfsynth.synthesis.render.adaptive import render_adaptive  # noqa: E402
from lfsynth.synthesis.render.mc_noise import noise_map_dn  # noqa: E402
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer  # noqa: E402
from lfsynth.synthesis.render.pipeline import view_seed  # noqa: E402
from lfsynth.synthesis.render.sampling import SamplingPlan  # noqa: E402
from lfsynth.synthesis.scene.scripts import build_scene  # noqa: E402


def render_views(renderer, camera, plan: SamplingPlan, order, budget: float):
    """The views in ``order`` to the plan until ``budget`` seconds are spent: their linear images
    and noise maps by view, and per-view figures."""
    views, figures = {}, []
    start = time.perf_counter()
    for v, h in order:
        if time.perf_counter() - start > budget:
            print(f"time budget of {budget:.0f} s spent: {len(figures)} views rendered", flush=True)
            break
        t = time.perf_counter()
        image = render_adaptive(
            lambda p, c, s, vh=(v, h): renderer.render_pixel_sums(vh, p, c, s),
            camera.resolution,
            plan,
            view_seed(0, camera, v, h),
        )
        seconds = time.perf_counter() - t
        figures.append(
            {
                "view": [v, h],
                "seconds": round(seconds, 3),
                "spp_mean": round(image.spp_mean, 1),
                "spp_max": image.spp,
                "noise_p99_dn": round(image.noise.p99, 3),
                "rounds": image.rounds,
            }
        )
        views[v, h] = (image.linear, image.noise_map)
        print(
            f"view ({v}, {h}): {seconds:.2f} s, {image.spp_mean:.0f} spp mean (up to {image.spp}), "
            f"noise p99 {image.noise.p99:.2f} DN",
            flush=True,
        )
    return views, figures


def cpu_check(scene, camera, views: dict, checked, window: int, spp: int) -> dict:
    """The GPU's pixels of a centred ``window``² of the ``checked`` views against ``spp``
    samples of a CPU variant (both halves), within their measured noise."""
    variant = "llvm_ad_rgb"
    try:
        renderer = MitsubaRenderer(scene, camera, variant=variant)
    except Exception:  # noqa: BLE001 - no LLVM on the device: the scalar variant
        variant = "scalar_rgb"
        renderer = MitsubaRenderer(scene, camera, variant=variant)
    rows, cols = camera.resolution
    y0, x0 = (rows - window) // 2, (cols - window) // 2
    ys, xs = np.mgrid[y0 : y0 + window, x0 : x0 + window]
    pixels = (ys * cols + xs).ravel()
    z_all, ratios = [], []
    t = time.perf_counter()
    for v, h in checked:
        counts = np.full((2, pixels.size), spp // 2)
        sums = renderer.render_pixel_sums((v, h), pixels, counts, 977 + v * 31 + h)
        halves = (sums / (spp // 2)).reshape(2, window, window, 3).astype(np.float32)
        cpu = halves.mean(axis=0)
        cpu_noise = noise_map_dn(halves[0], halves[1], spp // 2, spp // 2)
        gpu, gpu_noise = views[v, h]
        gpu, gpu_noise = gpu[y0 : y0 + window, x0 : x0 + window], gpu_noise[ys, xs]

        def dn(x):
            return srgb_encoded(x).astype(np.float64) * 255.0

        sigma = np.sqrt(gpu_noise.astype(np.float64) ** 2 + cpu_noise.astype(np.float64) ** 2)
        z = (dn(gpu) - dn(cpu)) / sigma[..., None]
        z_all.append(z.ravel())
        ratios.append(float(gpu.mean() / cpu.mean()))
    z = np.concatenate(z_all)
    rms, mean = float(np.sqrt(np.mean(z**2))), float(np.mean(z))
    ok = 0.75 <= rms <= 1.33 and abs(mean) <= 0.2 and all(abs(r - 1) <= 0.005 for r in ratios)
    return {
        "cpu_variant": variant,
        "views": [list(vh) for vh in checked],
        "window": window,
        "cpu_spp": spp,
        "z_rms": round(rms, 3),
        "z_mean": round(mean, 3),
        "brightness_ratio": [round(r, 5) for r in ratios],
        "cpu_seconds": round(time.perf_counter() - t, 1),
        "agrees": bool(ok),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="cuda_ad_rgb", help="default cuda_ad_rgb")
    parser.add_argument("--scene", default="default")
    parser.add_argument("--grid", default="9x9")
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--target", type=float, default=1.0, help="noise target, DN (1.0)")
    parser.add_argument("--spp", type=int, default=64, help="first round's samples (64)")
    parser.add_argument("--max-spp", type=int, default=65536)
    parser.add_argument("--check-views", type=int, default=3, help="views checked on the CPU")
    parser.add_argument("--check-window", type=int, default=48, help="px square checked")
    parser.add_argument("--check-spp", type=int, default=2048, help="CPU samples a pixel")
    parser.add_argument(
        "--budget-s",
        type=float,
        default=420.0,
        help="seconds of GPU rendering after which no further view starts (420; the rest is "
        "projected from the views done)",
    )
    parser.add_argument("--out", default=os.environ.get("OUT", "."))
    args = parser.parse_args()
    grid = tuple(int(n) for n in args.grid.lower().split("x"))
    scene = build_scene(args.scene)
    camera = scene.camera.replace(grid=grid, resolution=(args.size, args.size))
    plan = SamplingPlan(spp=args.spp, noise_target=args.target, max_spp=args.max_spp)
    t = time.perf_counter()
    renderer = MitsubaRenderer(scene, camera, variant=args.variant)
    setup = time.perf_counter() - t
    versions = renderer.versions()
    print(f"{versions}; scene {args.scene!r} {grid[0]}x{grid[1]} x {args.size}², target "
          f"{args.target} DN; setup {setup:.1f} s", flush=True)  # fmt: skip
    centre = camera.center_view
    corners = [(0, 0), (grid[0] - 1, grid[1] - 1)]
    checked = [centre, *corners][: args.check_views]
    order = checked + [vh for vh in camera.views() if vh not in checked]
    t = time.perf_counter()
    views, figures = render_views(renderer, camera, plan, order, args.budget_s)
    total = time.perf_counter() - t
    renderer.close()
    count = len(camera.views())
    check = cpu_check(scene, camera, views, checked, args.check_window, args.check_spp)
    seconds = [f["seconds"] for f in figures]
    import mitsuba

    result = {
        "renderer": versions,
        "mitsuba_from": os.path.dirname(mitsuba.__file__),
        "scene": args.scene,
        "grid": list(grid),
        "size": args.size,
        "target_dn": args.target,
        "views_rendered": len(figures),
        "scene_seconds": round(total, 1),
        "scene_seconds_projected": round(total / len(figures) * count, 1),
        "view_seconds": {"mean": round(float(np.mean(seconds)), 3), "max": max(seconds)},
        "spp_mean": round(float(np.mean([f["spp_mean"] for f in figures])), 1),
        "views_over_target": sum(f["noise_p99_dn"] > args.target for f in figures),
        "views": figures,
        "cpu_check": check,
    }
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "device_check.json"), "w") as f:
        json.dump(result, f, indent=1)
    import cv2

    rgb = srgb_from_linear(views[centre][0])
    cv2.imwrite(os.path.join(args.out, "centre_view.png"), rgb[..., ::-1])
    print(
        f"{args.scene}: {total:.1f} s for {len(figures)} of {count} views ({np.mean(seconds):.2f} "
        f"s a view, projected {result['scene_seconds_projected']:.0f} s for all; "
        f"{result['spp_mean']:.0f} spp mean), {result['views_over_target']} view(s) over the "
        f"target; CPU check ({check['cpu_variant']}, {len(checked)} views, {args.check_window}² "
        f"px): z RMS {check['z_rms']}, mean {check['z_mean']}, brightness "
        f"{check['brightness_ratio']} -> {'agrees' if check['agrees'] else 'DISAGREES'}"
    )
    return 0 if check["agrees"] else 1


if __name__ == "__main__":
    sys.exit(main())
