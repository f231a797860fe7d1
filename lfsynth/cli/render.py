"""``lfsynth render``, ``lfsynth scenes`` and ``lfsynth demo``."""

from __future__ import annotations

import argparse
import os
import re
from contextlib import ExitStack

from lfsynth.cli.common import EXIT_CHECK_FAILED, EXIT_OK, camera_from_args, check_workers, progress
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.outputs import check_output
from lfsynth.synthesis.render import BACKENDS, RenderSettings, render_lightfield
from lfsynth.synthesis.render.blender import BlenderMode, BlenderOptions
from lfsynth.synthesis.render.devices import Device, resolve_device
from lfsynth.synthesis.render.mitsuba import SAMPLERS, MitsubaMode, MitsubaOptions
from lfsynth.synthesis.render.pipeline import LinearDtype
from lfsynth.synthesis.render.quality import Quality, preset
from lfsynth.synthesis.scene.scripts import build_scene, parse_assignments


def cmd_render(args) -> int:
    overrides = parse_assignments(args.set)
    check_workers(args.workers)
    check_sampling(args)
    if not 0 <= args.seed < 2**24:
        raise InputError("--seed", f"{args.seed}: the seed must lie in 0..{2**24 - 1}")
    out = check_output(args.output, inputs=[args.scene], overwrite=args.overwrite)
    backend = args.backend or ("blender" if args.scene.lower().endswith(".blend") else "mitsuba")
    scene = _scene_of(args, overrides, backend)
    camera = camera_from_args(args, scene.camera)
    options = _backend_options(args, backend)
    resolve_device(args.device, backend)  # --device gpu without a GPU: one line, before any work
    settings = RenderSettings(
        backend=backend,
        device=args.device,
        **sampling_settings(args),
        noise_map=args.noise_map,
        seed=args.seed,
        linear=args.linear,
        highres_scale=args.highres_scale,
        options=options,
    )
    with ExitStack() as stack:
        executor = None
        if args.scheduler or check_workers(args.workers) is not None:
            from lfsynth.synthesis.dataset.generate import dask_executor

            _, executor = stack.enter_context(
                dask_executor(args.scheduler, check_workers(args.workers))
            )
        with progress(camera.V * camera.H, f"render {scene.name} ({backend})") as step:
            path = render_lightfield(
                scene,
                out,
                settings,
                camera,
                overwrite=args.overwrite,
                on_view=step,
                executor=executor,
            )
    print(
        f"rendered {scene.name}: {camera.V}x{camera.H} views of {size_text(*camera.resolution)}, "
        f"{quality_text(path)} -> {path}"
    )
    return EXIT_OK


def _scene_of(args, overrides: dict, backend: str):
    """The scene ``render`` renders: a .blend file's (with the camera options), or a scene
    script's built with ``--set`` overrides and ``--environment``."""
    if args.scene.lower().endswith(".blend"):
        from lfsynth.synthesis.render.blend_file import default_baseline, scene_from_blend

        if backend != "blender":
            raise InputError(args.scene, "a .blend file renders with --backend blender")
        if overrides:
            raise InputError("--set", "a .blend file has no scene parameters")
        if args.environment:
            raise InputError("--environment", "a .blend file brings its own world")
        scene = scene_from_blend(args.scene)
        scene.camera = camera_from_args(args, scene.camera)
        if args.baseline_mm is None:  # the file has no baseline: 1 px at the nearest surface
            b = default_baseline(scene)
            scene.camera = scene.camera.replace(baseline_m=(b, b))
    else:
        environment = None
        if args.environment:  # checked before the scene is built
            from lfsynth.synthesis.scene.environments import environment as named_environment
            from lfsynth.synthesis.scene.environments import parse_environment

            environment = named_environment(*parse_environment(args.environment))
        scene = build_scene(args.scene, overrides)
        if environment is not None:
            scene.set_environment(environment)
    return scene


def _backend_options(args, backend: str):
    """The backend's options from ``--variant``, ``--mode``, ``--sampler`` and ``--blender-mode``;
    InputError for an option the backend has not."""
    if backend == "mitsuba":
        return MitsubaOptions(variant=args.variant, mode=args.mode, sampler=args.sampler)
    else:
        if args.mode == MitsubaMode.BATCH:
            raise InputError(
                "--mode", "batch mode is Mitsuba's batch sensor; Blender renders per view"
            )
        if args.variant is not None:
            raise InputError("--variant", "a Mitsuba variant; the blender backend has none")
        if args.sampler is not None:
            raise InputError("--sampler", "a Mitsuba sampler; the blender backend has none")
        return BlenderOptions(mode=args.blender_mode)


def check_sampling(args) -> None:
    """One line for sample counts, noise targets, a denoiser and a quality that cannot work
    (exit 2)."""
    import math

    if getattr(args, "quality", None) is not None:
        given = [
            option
            for option, value in (
                ("--spp", args.spp),
                ("--noise-target", args.noise_target),
                ("--max-spp", args.max_spp),
                ("--denoise", args.denoise or None),
                ("--cross-view", getattr(args, "cross_view", False) or None),
                ("--sampler", getattr(args, "sampler", None)),
            )
            if value is not None
        ]
        if given:
            raise InputError(
                "--quality",
                f"{args.quality} quality sets the samples, the noise target and the denoiser "
                f"itself; drop {' and '.join(given)} or the quality",
            )
        if args.quality == Quality.BENCHMARK and getattr(args, "mode", None) == MitsubaMode.BATCH:
            raise InputError(
                "--quality", "benchmark quality renders view by view: drop --mode batch"
            )
        if preset(args.quality).denoise:
            _check_denoiser()
        return
    if args.spp is not None and args.spp < 1:
        raise InputError("--spp", f"{args.spp}: samples per pixel must be >= 1")
    start = args.spp or 16
    if args.noise_target is not None:
        if not (math.isfinite(args.noise_target) and args.noise_target > 0):
            raise InputError(
                "--noise-target",
                f"{args.noise_target:g}: the noise target is a positive number of 8-bit DN (e.g. "
                "0.5)",
            )
        if start < 2:
            raise InputError(
                "--spp",
                f"{start}: a noise target needs at least 2 samples in the first round (one per "
                "half)",
            )
    if args.max_spp is not None and args.max_spp < start:
        raise InputError(
            "--max-spp", f"{args.max_spp}: below the first round's {start} spp (--spp)"
        )
    if getattr(args, "cross_view", False):
        if args.denoise:
            raise InputError("--cross-view", "averages the samples themselves: drop --denoise")
        if getattr(args, "linear", None) == LinearDtype.NONE:
            raise InputError(
                "--cross-view",
                "reads the rendered views back from /views_linear: drop --linear none",
            )
    if args.denoise:
        _check_denoiser()


def _check_denoiser() -> None:
    from lfsynth.synthesis.render.denoise import available

    problem = available()
    if problem:
        raise InputError("--denoise", problem)


def sampling_settings(args) -> dict:
    """The sampling keywords of :class:`RenderSettings` (``spp``, ``noise_target``, ``max_spp``,
    ``denoise``, ``cross_view``, ``quality``) from checked options (:func:`check_sampling`):
    the named quality's preset, or the options with their defaults."""
    if getattr(args, "quality", None) is not None:
        return {**preset(args.quality).settings(), "quality": str(args.quality)}
    return {
        "spp": args.spp or 16,
        "noise_target": args.noise_target,
        "max_spp": args.max_spp or max(4096, args.spp or 16),
        "denoise": args.denoise,
        "cross_view": getattr(args, "cross_view", False),
    }


def quality_text(path: str) -> str:
    """``16 spp, noise p99 12.9-14.8 DN`` for a rendered file (what its views got; with adaptive
    sampling the mean samples per pixel and the most a pixel got)."""
    from lfsynth.core.lightfield import LightField

    with LightField(path) as lf:
        q = lf.image_quality()
    if q is None:
        return "quality not recorded"
    lo, hi = q["spp"]
    text = f"{lo} spp" if lo == hi else f"{lo}-{hi} spp"
    if q["spp_mean"] < lo - 0.5:  # adaptive: pixels got different counts
        text = f"{q['spp_mean']:.0f} spp mean (pixels up to {hi})"
    if q.get("noise_p99_dn"):
        a, b = q["noise_p99_dn"]
        text += f", noise p99 {a:.2f}-{b:.2f} DN"
    if q.get("noise_target_dn") is not None:
        text += (
            f" (target {q['noise_target_dn']:g}; {q['views_over_target']} view(s) over it at "
            "--max-spp)"
            if q["views_over_target"]
            else f" (target {q['noise_target_dn']:g} met)"
        )
    text += ", denoised" if q["denoised"] else ""
    return f"{q['quality']} quality: {text}" if q.get("quality") else text


def cmd_scenes(args) -> int:
    from lfsynth.synthesis.scene.scripts import (
        build_scene,
        load_module,
        parameters,
        scene_index,
        scene_path,
    )

    if args.action == "environments":
        from lfsynth.synthesis.scene.environments import (
            environment,
            environment_dir,
            environment_names,
        )

        for name in environment_names():
            light = environment(name)
            Y, X = light.texture.data.shape[:2]
            print(
                f"{name:<10} {X}x{Y} px, mean radiance {float(light.texture.data.mean()):.3g}, "
                f"peak {light.texture.max:.3g}"
            )
        print(
            f"(CC0, from the bpy wheel: {environment_dir()}; --environment NAME[:DEG] turns it "
            "DEG degrees about the vertical)"
        )
        return EXIT_OK
    if args.action == "list":
        scenes = scene_index()
        width = max((len(n) for n in scenes), default=0)
        cat_width = max((len(c) for c, _ in scenes.values()), default=0)
        for name, (category, doc) in scenes.items():
            print(f"{name:<{width}}  {category:<{cat_width}}  {doc}")
        return EXIT_OK
    path = scene_path(args.name)
    module = load_module(path)
    print(f"{args.name} ({path})")
    for key, value in parameters(module).items():
        print(f"  --set {key}={value!r}")
    scene = build_scene(args.name)
    cam = scene.camera
    print(
        f"  camera: {cam.V}x{cam.H} views of {size_text(*cam.resolution)}, baseline "
        f"{cam.baseline_m[0] * 1000:g} mm, focus {cam.focus_distance_m:g} m"
    )
    for obj in scene.objects:
        print(
            f"  label {obj.label:>3}  {obj.name:<16} {obj.shape.kind:<12} "
            f"{type(obj.material).__name__:<15} {len(obj.shape.mesh.faces)} triangles"
        )
    return EXIT_OK


def cmd_demo(args) -> int:
    """Render the default scene with Mitsuba, validate it, draw its contact sheet, export HCI
    2016."""
    from lfsynth.core.lightfield import LightField
    from lfsynth.core.preview import contact_sheet
    from lfsynth.core.validate import validate
    from lfsynth.interop import export_lightfield

    _claim_demo_folder(args.output)
    scene = build_scene("default")
    try:
        camera = scene.camera.replace(grid=tuple(args.grid), resolution=tuple(args.resolution))
    except ValueError as exc:
        raise InputError("--grid", str(exc)) from None
    h5 = os.path.join(args.output, "default.h5")
    draft = preset(Quality.DRAFT)
    if (args.spp, args.denoise) == (draft.spp, draft.denoise):  # the defaults: draft quality
        settings = RenderSettings.at_quality(Quality.DRAFT)
    else:
        settings = RenderSettings(spp=args.spp, denoise=args.denoise)
    with progress(camera.V * camera.H, "render default scene (mitsuba)") as step:
        render_lightfield(scene, h5, settings, camera, overwrite=True, on_view=step)
    print(f"wrote {h5} ({quality_text(h5)})")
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
    from lfsynth.core.outputs import MARKER, read_marker, write_marker

    if os.path.exists(folder):
        if not os.path.isdir(folder):
            raise InputError(folder, "exists and is not a folder; the demo writes a folder")
        entries = sorted(e for e in os.listdir(folder) if e != MARKER)
        marker = read_marker(folder)
        foreign = (
            [e for e in entries if not DEMO_FILES.match(e)]
            if marker and marker.get("kind") == "demo"
            else entries
        )
        if foreign:
            raise InputError(
                folder,
                f"holds {', '.join(foreign[:3])}, which no earlier lfsynth demo marked as its "
                "own; remove them or give the demo another folder (-o)",
            )
    os.makedirs(folder, exist_ok=True)
    write_marker(folder, "demo", ["default.h5", "default.png", "default_hci2016/"])


# ----- parsers -------------------------------------------------------------------------------
def grid_pair(text: str) -> tuple[int, int]:
    """``"AxB"`` -> ``(A, B)``, both positive: the ``type`` of ``demo --grid/--resolution``;
    argparse's one-line usage error otherwise."""
    try:
        a, b = (int(t) for t in text.lower().split("x"))
    except ValueError:
        a = b = 0
    if a > 0 and b > 0:
        return a, b
    raise argparse.ArgumentTypeError(f"expected AxB with positive integers, got {text!r}")


def add_render_parser(sub) -> None:
    """The ``render`` command's parser."""
    p = sub.add_parser(
        "render",
        help="render a scene script into a light field",
        description="Render a scene (a name from scenes/ or a path to a scene script) into "
        "lfsynth HDF5 with exact ground truth (ray-cast, incl. layer 1 for mirrors "
        "and glass). Resumes an interrupted job with the same settings.",
    )
    p.add_argument(
        "scene",
        help="scene name (see `lfsynth scenes list`), path to a scene script, or a .blend file",
    )
    p.add_argument("-o", "--output", required=True, help="output .h5")
    p.add_argument(
        "--backend", choices=BACKENDS, help="renderer (default mitsuba; blender for a .blend file)"
    )
    p.add_argument("--grid", help="views VxH (default: the scene's, usually 9x9)")
    p.add_argument("--resolution", help="image YxX in px (default: the scene's)")
    _add_sampling_options(p)
    p.add_argument("--baseline-mm", type=float, help="distance between neighbouring views in mm")
    p.add_argument("--focus-m", type=float, help="zero-disparity distance in m (inf allowed)")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="job seed; view (v,h) uses seed*V*H + v*H + h (default 0)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter of the scene's build() (repeatable)",
    )
    p.add_argument(
        "--mode",
        choices=[str(m) for m in MitsubaMode],
        default="loop",
        help="one render call per view, or one per row of views (default loop)",
    )
    p.add_argument(
        "--linear",
        choices=[str(m) for m in LinearDtype],
        default="float16",
        help="dtype of /views_linear (default float16)",
    )
    p.add_argument(
        "--highres-scale",
        type=int,
        default=10,
        metavar="S",
        help="the reference view's high-resolution GT and region masks at S times the views' "
        "size, as the HCI benchmark's (default 10; 0: none)",
    )
    p.add_argument("--variant", help="Mitsuba variant (default llvm_ad_rgb, else scalar_rgb)")
    p.add_argument(
        "--sampler",
        choices=list(SAMPLERS),
        help="render whole views with this Mitsuba sampler (uniform samples) instead of the "
        "defaults: a call of multijitter a half at a fixed --spp (stratified below 16 spp), "
        "samples of chosen pixels where the noise is with --noise-target",
    )
    p.add_argument(
        "--denoise",
        action="store_true",
        help="OpenImageDenoise on every view, guided by the albedo and normals of what it shows "
        "(also in mirrors and through glass)",
    )
    p.add_argument(
        "--cross-view",
        action="store_true",
        help="once all views are rendered, replace every view's diffuse pixels by the mean of "
        "all views' estimates of their surface point (views that agree, with less noise)",
    )
    p.add_argument(
        "--blender-mode",
        choices=[str(m) for m in BlenderMode],
        default="per-view",
        help="Blender: move one camera per view, or one keyframed camera (default per-view)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument(
        "--workers",
        type=int,
        help="render rows of views as tasks on a local Dask cluster of K worker processes",
    )
    p.add_argument(
        "--scheduler",
        help="render rows of views as tasks on an existing Dask cluster (tcp://host:8786)",
    )
    p.set_defaults(run=cmd_render)


def add_quality_option(p) -> None:
    """``--quality draft|benchmark`` (``render``, ``dataset generate``)."""
    p.add_argument(
        "--quality",
        choices=[str(q) for q in Quality],
        help="a named quality in place of --spp, --noise-target, --max-spp and --denoise: draft "
        "(8 spp, denoised: a quick look) or benchmark (adaptive sampling to the noise under "
        "which the estimators' metrics no longer move; docs/rendering.md)",
    )


def _add_sampling_options(p) -> None:
    """``render``'s options of sampling, noise and lighting."""
    add_quality_option(p)
    p.add_argument(
        "--spp",
        type=int,
        help="samples per pixel (default 16); with --noise-target the first round's",
    )
    p.add_argument(
        "--noise-target",
        type=float,
        nargs="?",
        const=0.5,
        metavar="DN",
        help="render each view until 99%% of its pixels have less noise than DN (8-bit sRGB; 0.5 "
        "without a value)",
    )
    p.add_argument(
        "--max-spp",
        type=int,
        help="most samples per pixel a view gets while aiming at --noise-target (default 4096)",
    )
    p.add_argument(
        "--device",
        choices=[str(m) for m in Device],
        default="auto",
        help="render on a GPU when there is one (auto, default), never (cpu), or insist (gpu)",
    )
    p.add_argument(
        "--environment",
        metavar="NAME[:DEG]",
        help="light the scene with a named HDR environment (see `lfsynth scenes environments`), "
        "turned DEG degrees about the vertical; replaces the scene's sky",
    )
    p.add_argument(
        "--noise-map",
        action="store_true",
        help="store every view's per-pixel noise map (/render/noise_map)",
    )


def add_scenes_parser(sub) -> None:
    """The ``scenes list|show|environments`` commands' parser."""
    p = sub.add_parser(
        "scenes",
        help="list scene scripts or show one",
        description="List the bundled scene scripts, or show a scene's parameters, camera and "
        "objects.",
    )
    scenes_sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    scenes_sub.add_parser("list", help="list the bundled scenes")
    show = scenes_sub.add_parser("show", help="parameters, camera and objects of a scene")
    show.add_argument("name", help="scene name or path to a scene script")
    scenes_sub.add_parser("environments", help="the named HDR environments for --environment")
    p.set_defaults(run=cmd_scenes)


def add_demo_parser(sub) -> None:
    """The ``demo`` command's parser."""
    p = sub.add_parser(
        "demo",
        help="run the main job on its defaults",
        description="Render the default scene with Mitsuba (exact GT incl. layer 1), validate it, "
        "draw its contact sheet and export it as an HCI 2016 folder.",
    )
    p.add_argument(
        "-o", "--output", default="demo-output", help="output folder (default demo-output)"
    )
    p.add_argument("--grid", type=grid_pair, default=(9, 9), help="views VxH (default 9x9)")
    p.add_argument(
        "--resolution", type=grid_pair, default=(256, 256), help="image YxX in px (default 256x256)"
    )
    p.add_argument("--spp", type=int, default=8, help="samples per pixel (default 8)")
    p.add_argument(
        "--denoise",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="OpenImageDenoise with albedo and normal guides (default on)",
    )
    p.set_defaults(run=cmd_demo)
