"""``lfsynth render``, ``lfsynth scenes`` and ``lfsynth demo``."""
from __future__ import annotations

import os
import re
from contextlib import ExitStack

from ..errors import InputError, size_text
from ..outputs import check_output
from .common import EXIT_CHECK_FAILED, EXIT_OK, camera_from_args, check_workers, progress


def cmd_render(args) -> int:
    from ..render import RenderSettings, render_lightfield
    from ..scene.scripts import build_scene, parse_assignments

    overrides = parse_assignments(args.set)
    check_workers(args.workers)
    if args.spp is not None and args.spp < 1:
        raise InputError("--spp", f"{args.spp}: samples per pixel must be >= 1")
    if not 0 <= args.seed < 2**24:
        raise InputError("--seed", f"{args.seed}: the seed must lie in 0..{2**24 - 1}")
    out = check_output(args.output, inputs=[args.scene], overwrite=args.overwrite)
    backend = args.backend or ("blender" if args.scene.lower().endswith(".blend") else "mitsuba")
    if args.scene.lower().endswith(".blend"):
        from ..render.blend_file import default_baseline, scene_from_blend

        if backend != "blender":
            raise InputError(args.scene, "a .blend file renders with --backend blender")
        if overrides:
            raise InputError("--set", "a .blend file has no scene parameters")
        scene = scene_from_blend(args.scene)
        scene.camera = camera_from_args(args, scene.camera)
        if args.baseline_mm is None:  # the file has no baseline: 1 px at the nearest surface
            b = default_baseline(scene)
            scene.camera = scene.camera.replace(baseline_m=(b, b))
    else:
        scene = build_scene(args.scene, overrides)
    camera = camera_from_args(args, scene.camera)
    try:
        settings = RenderSettings(backend=backend, spp=args.spp or 16, seed=args.seed, mode=args.mode, linear=args.linear, variant=args.variant, denoise=args.denoise, blender_mode=args.blender_mode)
    except ValueError as exc:
        raise InputError("--mode", str(exc)) from None
    with ExitStack() as stack:
        executor = None
        if args.scheduler or check_workers(args.workers) is not None:
            from ..dataset.generate import dask_executor

            _, executor = stack.enter_context(dask_executor(args.scheduler, check_workers(args.workers)))
        with progress(camera.V * camera.H, f"render {scene.name} ({backend})") as step:
            path = render_lightfield(scene, out, settings, camera, overwrite=args.overwrite, on_view=step, executor=executor)
    print(f"rendered {scene.name}: {camera.V}x{camera.H} views of {size_text(*camera.resolution)}, {settings.spp} spp -> {path}")
    return EXIT_OK


def cmd_scenes(args) -> int:
    from ..scene.scripts import build_scene, load_module, parameters, resolve, scene_index

    if args.action == "list":
        scenes = scene_index()
        width = max((len(n) for n in scenes), default=0)
        cat_width = max((len(c) for c, _ in scenes.values()), default=0)
        for name, (category, doc) in scenes.items():
            print(f"{name:<{width}}  {category:<{cat_width}}  {doc}")
        return EXIT_OK
    path = resolve(args.name)
    module = load_module(path)
    print(f"{args.name} ({path})")
    for key, value in parameters(module).items():
        print(f"  --set {key}={value!r}")
    scene = build_scene(args.name)
    cam = scene.camera
    print(f"  camera: {cam.V}x{cam.H} views of {size_text(*cam.resolution)}, baseline {cam.baseline_m[0] * 1000:g} mm, focus {cam.focus_distance_m:g} m")
    for obj in scene.objects:
        print(f"  label {obj.label:>3}  {obj.name:<16} {obj.shape.kind:<12} {type(obj.material).__name__:<15} {len(obj.shape.mesh.faces)} triangles")
    return EXIT_OK


def cmd_demo(args) -> int:
    """Render the default scene with Mitsuba, validate it, draw its contact sheet, export HCI 2016."""
    from ..interop import export_lightfield
    from ..lightfield import LightField
    from ..preview import contact_sheet
    from ..render import RenderSettings, render_lightfield
    from ..scene.scripts import build_scene
    from ..validate import validate

    _claim_demo_folder(args.output)
    scene = build_scene("default")
    try:
        camera = scene.camera.replace(grid=tuple(args.grid), resolution=tuple(args.resolution))
    except ValueError as exc:
        raise InputError("--grid", str(exc)) from None
    h5 = os.path.join(args.output, "default.h5")
    settings = RenderSettings(spp=args.spp)
    with progress(camera.V * camera.H, "render default scene (mitsuba)") as step:
        render_lightfield(scene, h5, settings, camera, overwrite=True, on_view=step)
    print(f"wrote {h5}")
    problems = validate(h5)
    print(f"validate: {'ok' if not problems else problems}")
    with LightField(h5) as lf:
        png = contact_sheet(lf, os.path.join(args.output, "default.png"))
    print(f"wrote {png}")
    hci = os.path.join(args.output, "default_hci2016")
    with LightField(h5) as lf, progress(camera.V * camera.H, "export hci2016") as step:
        export_lightfield(lf, "hci2016", hci, overwrite=True, on_view=step)
    print(f"wrote {hci}/ (HCI 2016 benchmark folder)")
    return EXIT_OK if not problems else EXIT_CHECK_FAILED


#: What ``lfsynth demo`` writes into its folder (and what an interrupted run leaves there).
DEMO_FILES = re.compile(r"^(default\.h5|default\.png|default_hci2016)(\.partial|\.lock)?$")


def _claim_demo_folder(folder: str) -> None:
    """Create the demo folder, or take over one an earlier demo wrote: every run replaces the
    demo's own outputs, and a folder holding anything else is refused (nothing of the user's
    is lost)."""
    from ..outputs import MARKER, read_marker, write_marker

    if os.path.exists(folder):
        if not os.path.isdir(folder):
            raise InputError(folder, "exists and is not a folder; the demo writes a folder")
        entries = sorted(e for e in os.listdir(folder) if e != MARKER)
        marker = read_marker(folder)
        foreign = [e for e in entries if not DEMO_FILES.match(e)] if marker and marker.get("kind") == "demo" else entries
        if foreign:
            raise InputError(folder, f"holds {', '.join(foreign[:3])}, which no earlier lfsynth demo marked as its own; remove them or give the demo another folder (-o)")
    os.makedirs(folder, exist_ok=True)
    write_marker(folder, "demo", ["default.h5", "default.png", "default_hci2016/"])
