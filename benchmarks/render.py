"""Render figures on the default scene: Mitsuba per-view time (9x9 grid at 256² and 512², 16 and
64 spp, per-view loop vs batch sensor), Blender against Mitsuba (and its persistent-data and
keyframed-camera variants), ground-truth time for 9x9x512² views incl. layer 1 and edges of
``default``, ``mirror_curved`` and ``glass_thick`` (target: 10 s each on 2 cores),
ray-caster rays/s, lfsynth's overhead over Mitsuba's bare render; ``--quality``: benchmark quality
measured on ``default``, ``mirror_curved`` and ``glass_thick`` at 9x9 x 256² (samples, time, noise
and the estimators' metrics against 4x the samples; benchmarks/quality.py, whose options it
takes); ``--samplers``: Mitsuba's samplers per scene class (bias at 4 and 16 spp a call, noise per
second).

Per-view render times are measured on one row of the 9x9 grid (``--views``) and scaled to 81
views; ``--full`` renders all 81. Run: ``.venv/bin/python benchmarks/render.py`` (``make bench``).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from lfsynth.core.raycast import RayCaster
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer
from lfsynth.synthesis.render.pipeline import view_seed
from lfsynth.synthesis.scene.scripts import build_scene


def render_times(scene, camera, spp: int, views: list, mode: str) -> float:
    """Seconds per view (after one warm-up render that compiles the kernels)."""
    renderer = MitsubaRenderer(scene, camera, spp=spp)
    if mode == "loop":
        renderer.render_view(*views[0], 0)
        t = time.perf_counter()
        for v, h in views:
            renderer.render_view(v, h, view_seed(0, camera, v, h))
    else:
        renderer.render_batch(views, 0)
        t = time.perf_counter()
        renderer.render_batch(views, 1)
    return (time.perf_counter() - t) / len(views)


def ground_truth(scene, camera) -> None:
    caster = RayCaster.from_scene(scene)
    caster.view(camera, 0, 0)
    for label, options in (
        ("layer 0 only", {"second_layer": False, "edges": False}),
        ("layer 0 + layer 1", {"edges": False}),
        ("layer 0 + layer 1 + edges", {}),
    ):
        t = time.perf_counter()
        for v, h in camera.views():
            caster.view(camera, v, h, **options)
        dt = time.perf_counter() - t
        print(
            f"ground truth {camera.V}x{camera.H}x{camera.height}x{camera.width}, {label:<26} "
            f"{dt:6.2f} s  ({dt / len(camera.views()) * 1000:.0f} ms/view, one thread)"
        )
    t = time.perf_counter()
    for _ in caster.views(camera, workers=os.cpu_count()):
        pass
    dt = time.perf_counter() - t
    print(
        f"ground truth {camera.V}x{camera.H}x{camera.height}x{camera.width}, "
        f"{'all, RayCaster.views':<26} {dt:6.2f} s  ({os.cpu_count()} threads; target 10 s)"
    )
    origin, dirs = camera.pixel_rays(4, 4)
    dirs = np.tile(dirs.reshape(-1, 3), (4, 1))
    caster.cast(origin, dirs, normals=False)
    t = time.perf_counter()
    caster.cast(origin, dirs, normals=False)
    dt = time.perf_counter() - t
    t = time.perf_counter()
    caster.cast(origin, dirs)
    dn = time.perf_counter() - t
    print(
        f"ray caster: {len(dirs) / dt / 1e6:.1f} M rays/s (hits only), {len(dirs) / dn / 1e6:.1f} "
        f"M rays/s with shading normals, {len(scene.describe()['objects'])} objects / "
        f"{scene.describe()['triangles']} triangles"
    )


def overhead(scene, camera, spp: int) -> None:
    """Whole render job (render + GT + sRGB + HDF5 write) against the bare renders of the same views
    (both from loading the scene into Mitsuba to the last view)."""
    t = time.perf_counter()
    renderer = MitsubaRenderer(scene, camera, spp=spp)
    for v, h in camera.views():
        renderer.render_view(v, h, view_seed(0, camera, v, h))
    bare = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "job.h5")
        t = time.perf_counter()
        render_lightfield(scene, out, RenderSettings(spp=spp), camera)
        job = time.perf_counter() - t
        size = os.path.getsize(out) / 1e6
    print(
        f"job {camera.V}x{camera.H}x{camera.height}² at {spp} spp: bare Mitsuba {bare:.1f} s, "
        f"lfsynth job {job:.1f} s (file {size:.0f} MB) -> overhead {100 * (job / bare - 1):.1f}%"
    )


def blender_vs_mitsuba(scene, size: int, spp: int, count: int) -> None:
    """Blender per-view time (per-view camera with and without persistent data, keyframed camera)
    against Mitsuba's on the same views, resolution and spp."""
    from lfsynth.synthesis.render.blender import BlenderRenderer

    camera = scene.camera.replace(resolution=(size, size))
    views = camera.views()[:count]

    def per_view(renderer) -> float:
        renderer.render_view(*views[0], 0)  # warm-up (scene sync, kernels)
        t = time.perf_counter()
        for v, h in views:
            renderer.render_view(v, h, view_seed(0, camera, v, h))
        return (time.perf_counter() - t) / len(views)

    mitsuba = per_view(MitsubaRenderer(scene, camera, spp=spp))
    persistent = per_view(BlenderRenderer(scene, camera, spp=spp))
    keyframed = per_view(BlenderRenderer(scene, camera, spp=spp, mode="keyframed"))
    plain = BlenderRenderer(scene, camera, spp=spp)
    plain.bscene.render.use_persistent_data = False
    fresh = per_view(plain)
    print(
        f"blender {size}² {spp} spp: per-view camera {persistent:.3f} s/view (persistent data; "
        f"{fresh:.3f} without -> {fresh / persistent:.2f}x), keyframed camera {keyframed:.3f} "
        f"s/view; mitsuba {mitsuba:.3f} s/view -> blender/mitsuba {persistent / mitsuba:.2f}"
    )


SAMPLER_SCENES = ("lambertian_small", "glossy_sweep", "mirror_plane", "glass_pane", "default")
SAMPLER_NAMES = ("independent", "stratified", "multijitter", "ldsampler")


def samplers(size: int, calls: int) -> None:
    """Mitsuba's samplers on the centre view of each scene class at ``size``²: the mean brightness
    of ``calls`` calls of 16 spp (and 4× as many of 4 spp) against one of 2048 ``independent``
    spp (a sampler's bias at the counts a light field uses, in % and in 8-bit DN at the view's
    mean), and the noise of 16-spp calls per second of rendering (merit 1 / (noise² · time),
    higher is better)."""
    from lfsynth.core.color import srgb_encoded
    from lfsynth.synthesis.render.mc_noise import NoiseFigures, noise_map_dn
    from lfsynth.synthesis.render.mitsuba import sensor_dict

    def dn(linear_mean: float) -> float:
        return 255.0 * float(srgb_encoded(np.float32(linear_mean)))

    for name in SAMPLER_SCENES:
        scene = build_scene(name)
        camera = scene.camera.replace(resolution=(size, size))
        renderer = MitsubaRenderer(scene, camera)
        view = camera.center_view

        def call(sampler, spp, seed, view=view, camera=camera, renderer=renderer):
            sensor = sensor_dict(camera, *view, spp, sampler)
            return renderer._render(sensor, spp, seed)[..., :3]

        reference = float(call("independent", 2048, 1).mean())
        print(f"samplers on {name!r} ({size}², centre view; 2048 independent spp: {reference:.5f})")
        for sampler in SAMPLER_NAMES:
            parts = []
            for spp in (4, 16):
                mean = float(
                    np.mean([call(sampler, spp, 100 + k).mean() for k in range(calls * 16 // spp)])
                )
                parts.append(
                    f"{spp} spp a call {100 * (mean / reference - 1):+.2f}% "
                    f"({dn(mean) - dn(reference):+.2f} DN)"
                )
            call(sampler, 16, 0)  # warm-up
            t = time.perf_counter()
            a, b = call(sampler, 16, 7), call(sampler, 16, 8)
            seconds = (time.perf_counter() - t) / 2
            noise = NoiseFigures.of(noise_map_dn(a, b, 16, 16))
            print(
                f"  {sampler:<12} bias: {', '.join(parts)}; 16 spp: noise median "
                f"{noise.median:.2f} / p99 {noise.p99:.2f} DN (mean of two calls), "
                f"{seconds:.3f} s a call -> merit {1.0 / (noise.median**2 * seconds):.1f}"
            )


def ground_truth_of_library() -> None:
    """Ground-truth times at 9x9x512² of the default scene and of layer 1 through curved mirrors
    and thick glass."""
    for name in ("default", "mirror_curved", "glass_thick"):
        scene = build_scene(name)
        print(f"scene {name!r}:")
        ground_truth(scene, scene.camera.replace(grid=(9, 9), resolution=(512, 512)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only-ground-truth",
        action="store_true",
        help="only the ground-truth times (default, mirror_curved, glass_thick)",
    )
    parser.add_argument(
        "--views", type=int, default=9, help="views per render measurement (default 9: one row)"
    )
    parser.add_argument("--full", action="store_true", help="render all 81 views per configuration")
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    parser.add_argument("--spp", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--skip-render", action="store_true", help="only ground truth and overhead")
    parser.add_argument("--only-overhead", action="store_true", help="only the job overhead")
    parser.add_argument("--only-blender", action="store_true", help="only Blender against Mitsuba")
    parser.add_argument(
        "--quality",
        action="store_true",
        help="only benchmark quality, measured (benchmarks/quality.py, whose options follow)",
    )
    parser.add_argument(
        "--samplers",
        action="store_true",
        help="only Mitsuba's samplers: bias at 4 and 16 spp a call, noise per second, per scene",
    )
    args, rest = parser.parse_known_args()
    if args.quality:
        import quality  # benchmarks/quality.py, beside this script

        quality.main(rest)
        return
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    scene = build_scene("default")
    print(
        f"scene 'default': {len(scene.objects)} objects, {scene.describe()['triangles']} "
        f"triangles; {os.cpu_count()} CPU cores"
    )
    if args.samplers:
        samplers(96, 64)
        return
    if args.only_blender:
        blender_vs_mitsuba(scene, 256, 16, args.views)
        return
    if args.only_ground_truth:
        ground_truth_of_library()
        return
    if not (args.skip_render or args.only_overhead):
        for size in args.sizes:
            camera = scene.camera.replace(resolution=(size, size))
            views = camera.views() if args.full else camera.views()[: args.views]
            for spp in args.spp:
                loop = render_times(scene, camera, spp, views, "loop")
                batch = render_times(scene, camera, spp, views, "batch")
                print(
                    f"mitsuba {size}² {spp:>2} spp: loop {loop:.3f} s/view, batch {batch:.3f} "
                    f"s/view  -> 9x9: loop {81 * loop:.0f} s, batch {81 * batch:.0f} s"
                )
    if not args.only_overhead:
        blender_vs_mitsuba(scene, 256, 16, args.views)
        ground_truth_of_library()
    overhead(scene, scene.camera.replace(resolution=(512, 512)), 16)
    overhead(scene, scene.camera.replace(grid=(3, 3), resolution=(512, 512)), 64)


if __name__ == "__main__":
    main()
