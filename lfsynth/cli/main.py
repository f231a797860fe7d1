"""``lfsynth`` command line: render, scenes, dataset, estimate, evaluate, capture, groundtruth, info, validate, import, export, preview, demo.

Exit codes: 0 ok, 1 a check failed (validate), 2 bad usage or bad input (one line on stderr,
no traceback), 3 an internal error, 130 interrupted (Ctrl-C, SIGINT), 143 terminated (SIGTERM;
129 for SIGHUP): the last line then says what was left (a light field's ``OUT.partial`` that
the same command resumes, or nothing).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import warnings

from lfsynth.cli.analysis import cmd_estimate, cmd_evaluate
from lfsynth.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_CHECK_FAILED,
    EXIT_INTERNAL,
    EXIT_OK,
    check_number,
    progress,
)
from lfsynth.cli.dataset import cmd_dataset
from lfsynth.cli.render import cmd_demo, cmd_render, cmd_scenes
from lfsynth.core import signals
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.outputs import NO_ROOM


# ----- commands ------------------------------------------------------------------------------
def cmd_info(args) -> int:
    import numpy as np

    from lfsynth.core.lightfield import LightField

    with LightField(args.file) as lf:
        cam = lf.camera
        V, H, Y, X, C = lf.shape
        gt = {}
        for layer in lf.layers:
            for name in lf.gt_names(layer):
                gt[f"{name}" if layer == 0 else f"layers/{layer}/{name}"] = lf.gt_coverage(
                    name, layer
                )
        disp_range = None
        if "disparity" in lf.gt_names():
            d = lf.gt("disparity")
            if np.isfinite(d).any():
                disp_range = [float(np.nanmin(d)), float(np.nanmax(d))]
        info = {
            "file": lf.path,
            "size_mb": round(os.path.getsize(lf.path) / 1e6, 2),
            "scene": lf.scene,
            "category": lf.category,
            "source": lf.source,
            "created": lf.attrs.get("created"),
            "grid": [V, H],
            "resolution": [Y, X],
            "channels": C,
            "baseline_mm": [b * 1000 for b in cam.baseline_m],
            "focal_length_mm": cam.focal_length_mm,
            "sensor_size_mm": cam.sensor_size_mm,
            "focal_length_px": cam.focal_length_px,
            "fov_deg": cam.fov_deg("x"),
            "focus_distance_m": cam.focus_distance_m
            if math.isfinite(cam.focus_distance_m)
            else "inf",
            "disparity_offset_px": cam.disparity_offset_px[0],
            "linear_views": "views_linear" in lf.file,
            "ground_truth": gt,
            "reference_view": list(lf.reference_view) if gt else None,
            "disparity_range_px": disp_range,
            "labels": {str(k): v for k, v in lf.label_names.items()},
            "meta": [k for k in ("scene", "render", "provenance") if lf.meta(k)],
            "image_quality": lf.image_quality(),
            "benchmark": _benchmark_info(lf),
        }
    if args.json:
        print(json.dumps(info, indent=2))
        return EXIT_OK
    print(f"{info['file']}  ({info['size_mb']} MB)")
    print(
        f"  scene      {info['scene'] or '-'}  category {info['category'] or '-'}  source {info['source']}  created {info['created']}"
    )
    print(
        f"  views      {V}x{H} of {size_text(Y, X)}, {C} channel(s){', linear radiance too' if info['linear_views'] else ''}"
    )
    print(
        f"  camera     f = {cam.focal_length_mm:.6g} mm on {cam.sensor_size_mm:.6g} mm = {cam.focal_length_px:.6g} px, fov {info['fov_deg']:.4g} deg"
    )
    print(
        f"             baseline {info['baseline_mm'][0]:.6g} x {info['baseline_mm'][1]:.6g} mm, focus {info['focus_distance_m']} m, offset {info['disparity_offset_px']:.6g} px/view"
    )
    if gt:
        print("  ground truth (coverage):")
        for name, coverage in gt.items():
            where = "every view" if coverage == "all" else f"view {tuple(lf.reference_view)} only"
            print(f"             {name:<20} {where}")
        if disp_range:
            print(f"  disparity  {disp_range[0]:.4g} .. {disp_range[1]:.4g} px (reference view)")
    else:
        print("  ground truth: none")
    if info["labels"]:
        print(f"  labels     {', '.join(f'{k}={v}' for k, v in info['labels'].items())}")
    if info["image_quality"]:
        from lfsynth.cli.render import quality_text

        print(f"  quality    {quality_text(args.file)}")
    if info["benchmark"]:
        b = info["benchmark"]
        print(
            f"  benchmark  {b['scale']}x GT {'yes' if b['highres_gt'] else 'no'}, {len(b['masks'])} region mask(s){', stratified: ' + b['stratified'] if b['stratified'] else ''}"
        )
    return EXIT_OK


def _benchmark_info(lf) -> dict | None:
    """What ``/benchmark`` holds (lfsynth.core.regions), for ``info``."""
    data = lf.benchmark
    if data is None:
        return None
    return {
        "scale": data.scale,
        "highres_gt": "gt_disp" in data.highres,
        "masks": data.mask_names(),
        "stratified": data.stratified,
    }


def cmd_validate(args) -> int:
    from lfsynth.core.validate import validate, view_count

    with progress(view_count(args.file), "validate") as step:
        problems = validate(args.file, progress=lambda n: step())
    if problems:
        print(f"{args.file}: {len(problems)} problem(s)")
        for p in problems:
            print(f"  - {p}")
        return EXIT_CHECK_FAILED
    print(f"{args.file}: valid lfsynth light field")
    from lfsynth.cli.render import quality_text
    from lfsynth.core.lightfield import LightField

    with LightField(args.file) as lf:
        recorded = lf.image_quality() is not None
    if recorded:
        print(f"  image quality: {quality_text(args.file)}")
    return EXIT_OK


def cmd_import(args) -> int:
    from lfsynth.interop import detect_format, import_lightfield

    fmt = args.format or detect_format(args.src)
    options = {"overwrite": args.overwrite}
    check_number("--focal-mm", args.focal_mm, above=0)
    check_number("--sensor-mm", args.sensor_mm, above=0)
    check_number("--focus-m", args.focus_m, above=0, allow_inf=True)
    if args.baseline_mm is not None:
        check_number("--baseline-mm", args.baseline_mm, above=0)
    if fmt in ("stanford", "folder", "eslf"):
        options.update(
            focal_length_mm=args.focal_mm,
            sensor_size_mm=args.sensor_mm,
            focus_distance_m=args.focus_m,
        )
    if fmt in ("folder", "eslf") and args.baseline_mm is not None:
        options["baseline_mm"] = args.baseline_mm
    if fmt == "folder":
        options.update(pattern=args.pattern, first=args.first)
    if fmt == "eslf":
        options.update(views=args.views, central=args.central)
    options = {
        key: value for key, value in options.items() if value is not None
    }  # an option not given: the importer's default
    for option, value, allowed in (
        ("--pattern", args.pattern, "folder"),
        ("--first", args.first, "folder"),
        ("--views", args.views, "eslf"),
        ("--central", args.central, "eslf"),
        ("--baseline-mm", args.baseline_mm, "folder or eslf"),
    ):
        if value is not None and fmt not in allowed.split(" or "):
            raise InputError(option, f"applies to --format {allowed}, not {fmt}")
    total = _count_views_hint(args.src, fmt)
    with progress(total, f"import {fmt}") as step:
        out = import_lightfield(args.src, args.output, fmt, on_view=step, **options)
    print(f"imported {args.src} ({fmt}) -> {out}")
    return EXIT_OK


def _count_views_hint(src: str, fmt: str) -> int | None:
    try:
        if fmt == "hci2016":
            from lfsynth.interop.hci2016 import CFG_NAME, read_cfg

            _, values = read_cfg(os.path.join(src, CFG_NAME))
            return int(values["num_cams_x"] * values["num_cams_y"])
        if fmt == "stanford":
            from lfsynth.interop.stanford import scan_folder

            return len(scan_folder(src))
    except InputError:
        return None
    return None


def cmd_export(args) -> int:
    from lfsynth.core.lightfield import LightField
    from lfsynth.interop import export_lightfield

    with LightField(args.file) as lf:
        with progress(lf.camera.V * lf.camera.H, f"export {args.format}") as step:
            out = export_lightfield(
                lf, args.format, args.output, overwrite=args.overwrite, on_view=step
            )
    print(f"exported {args.file} -> {out} ({args.format})")
    return EXIT_OK


def cmd_preview(args) -> int:
    from lfsynth.core.lightfield import LightField
    from lfsynth.core.preview import contact_sheet

    with LightField(args.file) as lf:
        cam = lf.camera
        if args.row is not None and not 0 <= args.row < cam.height:
            raise InputError(args.file, f"--row {args.row} outside 0..{cam.height - 1}")
        if args.col is not None and not 0 <= args.col < cam.width:
            raise InputError(args.file, f"--col {args.col} outside 0..{cam.width - 1}")
        out = contact_sheet(lf, args.output, row=args.row, col=args.col, overwrite=args.overwrite)
    print(f"wrote {out}")
    return EXIT_OK


# ----- parser --------------------------------------------------------------------------------
def _grid(text: str) -> tuple[int, int]:
    try:
        a, b = (int(t) for t in text.lower().split("x"))
        assert a > 0 and b > 0
        return a, b
    except (ValueError, AssertionError):
        raise argparse.ArgumentTypeError(
            f"expected AxB with positive integers, got {text!r}"
        ) from None


def build_parser() -> argparse.ArgumentParser:
    from lfsynth.core import __version__

    parser = _Parser(
        prog="lfsynth",
        description="Light-field datasets with exact ground truth.",
        epilog="Exit codes: 0 ok, 1 a check failed, 2 bad usage or bad input (one line naming the file), 3 internal error.",
    )
    parser.add_argument("--version", action="version", version=f"lfsynth {__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an internal error (anywhere on the command line)",
    )
    parser.add_argument(
        "--verbose",
        action="store_true",
        help="let libraries (libpng, Open3D, Dr.Jit) print their warnings",
    )
    parser.add_argument(
        "--max-pixels",
        metavar="N",
        help="largest image, raw or view in pixels (default 2**28; env LFSYNTH_MAX_PIXELS)",
    )
    parser.add_argument(
        "--max-views",
        metavar="N",
        help="most views of a light field (default 4096; env LFSYNTH_MAX_VIEWS)",
    )
    parser.add_argument(
        "--max-total-pixels",
        metavar="N",
        help="most pixels of all the images of one input together (default 2**30; env LFSYNTH_MAX_TOTAL_PIXELS)",
    )
    parser.add_argument(
        "--read-timeout",
        metavar="S",
        help="seconds an HDF5 file's structure may take to read (default 60)",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    from lfsynth.interop import FORMATS, IMPORT_FORMATS
    from lfsynth.synthesis.render import BACKENDS

    p = sub.add_parser(
        "render",
        help="render a scene script into a light field",
        description="Render a scene (a name from scenes/ or a path to a scene script) into lfsynth HDF5 with exact ground truth (ray-cast, incl. layer 1 for mirrors and glass). Resumes an interrupted job with the same settings.",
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
        help="render each view until 99%% of its pixels have less noise than DN (8-bit sRGB; 0.5 without a value: benchmark quality)",
    )
    p.add_argument(
        "--max-spp",
        type=int,
        help="most samples per pixel a view gets while aiming at --noise-target (default 4096)",
    )
    p.add_argument(
        "--device",
        choices=("auto", "cpu", "gpu"),
        default="auto",
        help="render on a GPU when there is one (auto, default), never (cpu), or insist (gpu)",
    )
    p.add_argument(
        "--environment",
        metavar="NAME[:DEG]",
        help="light the scene with a named HDR environment (see `lfsynth scenes environments`), turned DEG degrees about the vertical; replaces the scene's sky",
    )
    p.add_argument(
        "--noise-map",
        action="store_true",
        help="store every view's per-pixel noise map (/render/noise_map)",
    )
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
        choices=("loop", "batch"),
        default="loop",
        help="one render call per view, or one per row of views (default loop)",
    )
    p.add_argument(
        "--linear",
        choices=("float16", "float32", "none"),
        default="float16",
        help="dtype of /views_linear (default float16)",
    )
    p.add_argument(
        "--highres-scale",
        type=int,
        default=10,
        metavar="S",
        help="the reference view's high-resolution GT and region masks at S times the views' size, as the HCI benchmark's (default 10; 0: none)",
    )
    p.add_argument("--variant", help="Mitsuba variant (default llvm_ad_rgb, else scalar_rgb)")
    p.add_argument(
        "--denoise",
        action="store_true",
        help="OpenImageDenoise on every view, guided by the albedo and normals of what it shows (also in mirrors and through glass)",
    )
    p.add_argument(
        "--blender-mode",
        choices=("per-view", "keyframed"),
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

    p = sub.add_parser(
        "dataset",
        help="generate or export a randomized dataset",
        description="Generate a randomized training set (one Dask task per scene, idempotent, with a manifest) or export one.",
    )
    dataset_sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    gen = dataset_sub.add_parser(
        "generate",
        help="render N random scenes",
        description="Render N randomized scenes into DIR (scene_NNNNN.h5 + manifest.json). Finished scenes are skipped on a re-run; a scene failing twice is recorded as failed.",
    )
    gen.add_argument("-o", "--output", required=True, help="dataset folder")
    gen.add_argument("--count", type=int, required=True, help="number of scenes")
    gen.add_argument("--seed", type=int, default=0, help="dataset seed (same seed, same scenes)")
    gen.add_argument("--backend", choices=BACKENDS, default="mitsuba")
    gen.add_argument(
        "--scheduler", help="an existing Dask cluster (tcp://host:8786); default: a LocalCluster"
    )
    gen.add_argument(
        "--workers", type=int, help="LocalCluster worker processes (default: one per 2 cores)"
    )
    gen.add_argument(
        "--disparity-range",
        default="-2:2",
        help="MIN:MAX disparity of every scene's centre view in px; write --disparity-range=-1:3 (default -2:2)",
    )
    gen.add_argument("--grid", default="9x9", help="views VxH (default 9x9)")
    gen.add_argument("--resolution", default="512x512", help="image YxX (default 512x512)")
    gen.add_argument(
        "--spp",
        type=int,
        help="samples per pixel (default 16); with --noise-target the first round's",
    )
    gen.add_argument(
        "--noise-target",
        type=float,
        nargs="?",
        const=0.5,
        metavar="DN",
        help="render each view to this noise (see `lfsynth render --noise-target`; 0.5 without a value)",
    )
    gen.add_argument(
        "--max-spp",
        type=int,
        help="most samples per pixel a view gets while aiming at --noise-target (default 4096)",
    )
    gen.add_argument(
        "--denoise",
        action="store_true",
        help="OpenImageDenoise on every view (see `lfsynth render --denoise`)",
    )
    gen.add_argument(
        "--mirror-fraction",
        type=float,
        default=0.15,
        help="chance that an object is a mirror (default 0.15)",
    )
    gen.add_argument(
        "--glass-fraction",
        type=float,
        default=0.15,
        help="chance that an object is glass (default 0.15)",
    )
    gen.set_defaults(baseline_mm=None, focus_m=None)
    exp = dataset_sub.add_parser(
        "export",
        help="export a generated dataset",
        description="Export every finished scene of a dataset to OUT/<split>/<scene> and write OUT/splits.json.",
    )
    exp.add_argument("dir", help="dataset folder (with manifest.json)")
    exp.add_argument("--format", choices=FORMATS, required=True)
    exp.add_argument("output", help="output folder")
    exp.add_argument("--split", help="train:val:test ratios, e.g. 8:1:1 (seeded shuffle)")
    exp.add_argument("--overwrite", action="store_true")
    p.set_defaults(run=cmd_dataset)

    p = sub.add_parser(
        "scenes",
        help="list scene scripts or show one",
        description="List the bundled scene scripts, or show a scene's parameters, camera and objects.",
    )
    scenes_sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    scenes_sub.add_parser("list", help="list the bundled scenes")
    show = scenes_sub.add_parser("show", help="parameters, camera and objects of a scene")
    show.add_argument("name", help="scene name or path to a scene script")
    scenes_sub.add_parser("environments", help="the named HDR environments for --environment")
    p.set_defaults(run=cmd_scenes)

    from lfsynth.analysis import ESTIMATORS

    p = sub.add_parser(
        "estimate",
        help="estimate disparity with a built-in method",
        description="Estimate the centre view's disparity (all views with --all-views for st) and write it as .pfm, .png (colour-coded) or .h5 (with confidence and layer 1).",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument(
        "--method",
        choices=list(ESTIMATORS),
        default="st",
        help="st (structure tensor), st-refocus, double (two layers), stereo (default st)",
    )
    p.add_argument("--tvl1", action="store_true", help="edge-weighted TV-L1 denoising afterwards")
    p.add_argument(
        "--range",
        help="disparity search range MIN:MAX for st-refocus and stereo, e.g. --range=-4:4",
    )
    p.add_argument(
        "--all-views", action="store_true", help="st: estimate every view (needs .h5 output)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("-o", "--output", required=True, help="output .pfm, .png or .h5")
    p.set_defaults(run=cmd_estimate)

    p = sub.add_parser(
        "evaluate",
        help="score an estimator against GT, with regression checks",
        description="Score an estimator (built-in, module:function, or a folder of <scene>.pfm predictions) on GT light fields; write metrics.json, figures per scene, summary.md and index.html. Several methods (repeat the options) get a folder each and a comparison page. With --baseline, exit 1 and list every regression.",
    )
    p.add_argument(
        "files",
        nargs="+",
        help="GT light fields (.h5), or folders of another format (an HCI 2016 scene with its gt_disp_highres.pfm and mask_*.png is scored by the benchmark's protocol), imported first",
    )
    p.add_argument(
        "--method",
        choices=list(ESTIMATORS),
        action="append",
        help="a built-in estimator (repeat to compare several)",
    )
    p.add_argument(
        "--estimator",
        action="append",
        help="module:function taking (views, camera) and returning an Estimate or a disparity array (repeatable)",
    )
    p.add_argument(
        "--predictions",
        action="append",
        help="a .pfm or a submission folder (disp_maps/, runtimes/; repeatable)",
    )
    p.add_argument("--tvl1", action="store_true")
    p.add_argument("--range", help="disparity search range MIN:MAX for st-refocus and stereo")
    p.add_argument("--baseline", help="metrics.json of an earlier run to compare with")
    p.add_argument(
        "--tolerance",
        type=float,
        default=None,
        help="relative worsening allowed for every metric (default: each metric's own tolerance, docs/estimators.md)",
    )
    p.add_argument("--hci", action="store_true", help="HCI toolkit treatment of NaN estimates")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing report folder (one lfsynth evaluate wrote)",
    )
    p.add_argument("-o", "--output", required=True, help="report folder")
    p.set_defaults(run=cmd_evaluate, all_views=False)

    from lfsynth.cli.capture import add_parser as add_capture
    from lfsynth.cli.groundtruth import add_parser as add_groundtruth

    add_capture(sub)
    add_groundtruth(sub)

    p = sub.add_parser(
        "info",
        help="summarise a light field file",
        description="Print the cameras, views and ground truth of an lfsynth HDF5 file.",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(run=cmd_info)

    p = sub.add_parser(
        "validate",
        help="check a file against the format spec",
        description="Check schema, shapes, dtypes, units, NaN policy, masks and depth/disparity consistency; list every problem (exit 1 if any).",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.set_defaults(run=cmd_validate)

    p = sub.add_parser(
        "import",
        help="import HCI 2016 / HCI 2013 / Stanford / view folders / ESLF",
        description="Import a light field of another format into lfsynth HDF5 (format detected when omitted; an ESLF image needs --format eslf).",
    )
    p.add_argument(
        "src",
        help="HCI 2016 folder, HCI 2013 lf.h5, Stanford archive folder, folder of views (R_C.png, NNNN_RR_CC.png, --pattern) or ESLF image",
    )
    p.add_argument("-o", "--output", required=True, help="output .h5")
    p.add_argument("--format", choices=IMPORT_FORMATS, help="source format (default: detected)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument(
        "--pattern",
        help="folder: view file names with {row}, {col} (and {index}, {ext}), e.g. '{row}_{col}.png' (default: detected)",
    )
    p.add_argument(
        "--first",
        type=int,
        help="folder: the index the full grid starts at (0 or 1), checked and recorded (default: the smallest found)",
    )
    p.add_argument(
        "--views", type=int, help="eslf: views per axis interleaved in the image (default 14)"
    )
    p.add_argument("--central", type=int, help="eslf: keep the central NxN views (default all)")
    p.add_argument(
        "--focal-mm",
        type=float,
        default=50.0,
        help="Stanford, folder, eslf: focal length in mm (not in the files; default 50)",
    )
    p.add_argument(
        "--sensor-mm",
        type=float,
        default=36.0,
        help="Stanford, folder, eslf: sensor size of the larger side in mm (default 36)",
    )
    p.add_argument(
        "--focus-m",
        type=float,
        default=math.inf,
        help="Stanford, folder, eslf: zero-disparity distance in m (default inf)",
    )
    p.add_argument(
        "--baseline-mm",
        type=float,
        help="folder, eslf: distance between neighbouring views in mm (default 1 for folders, 0.1 for ESLF)",
    )
    p.set_defaults(run=cmd_import)

    p = sub.add_parser(
        "export",
        help="write a light field in another format",
        description="Write an lfsynth light field as an HCI 2016 folder, an HCI 2013 lf.h5 or a Stanford folder.",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("--format", choices=FORMATS, required=True, help="target format")
    p.add_argument("output", help="output folder (hci2016, stanford) or .h5 file (hci2013)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(run=cmd_export)

    p = sub.add_parser(
        "preview",
        help="contact sheet PNG",
        description="Write a contact sheet: centre view, GT disparity with colour bar, horizontal and vertical EPI, masks and layers.",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("-o", "--output", required=True, help="output .png")
    p.add_argument("--row", type=int, help="image row of the horizontal EPI (default: middle)")
    p.add_argument("--col", type=int, help="image column of the vertical EPI (default: middle)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(run=cmd_preview)

    p = sub.add_parser(
        "demo",
        help="run the main job on its defaults",
        description="Render the default scene with Mitsuba (exact GT incl. layer 1), validate it, draw its contact sheet and export it as an HCI 2016 folder.",
    )
    p.add_argument(
        "-o", "--output", default="demo-output", help="output folder (default demo-output)"
    )
    p.add_argument("--grid", type=_grid, default=(9, 9), help="views VxH (default 9x9)")
    p.add_argument(
        "--resolution", type=_grid, default=(384, 384), help="image YxX in px (default 384x384)"
    )
    p.add_argument("--spp", type=int, default=16, help="samples per pixel (default 16)")
    p.add_argument(
        "--denoise",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="OpenImageDenoise with albedo and normal guides (default on)",
    )
    p.set_defaults(run=cmd_demo)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"lfsynth: warning: {message}", file=sys.stderr)


def _stopped(args, signum: int, before) -> int:
    """The last line and exit code (128 + the signal's number) of a command stopped by a signal
    (``before``: :func:`_output_state` when it started)."""
    if signum == signal.SIGINT:
        print(f"lfsynth: interrupted{_left_behind(args, before)}", file=sys.stderr)
    else:
        print(
            f"lfsynth: terminated by {signal.Signals(signum).name}{_left_behind(args, before)}",
            file=sys.stderr,
        )
    return 128 + signum


def _output_state(args) -> tuple | None:
    """``(exists, mtime_ns)`` of the command's output, None when it has none."""
    output = getattr(args, "output", None)
    if not (isinstance(output, str) and output):
        return None
    try:
        return True, os.lstat(output).st_mtime_ns
    except OSError:
        return False, 0


def _left_behind(args, before) -> str:
    """What a stopped command leaves, for its last line: the partial light field that the same
    command resumes, an output folder it was filling (a dataset, resumed the same way), or
    nothing."""
    if before is None:
        return ""
    output = args.output
    if os.path.isfile(output + ".partial"):
        return f"; {output}.partial holds what was written and the same command resumes it"
    if _output_state(args) != before:
        return f"; {output} holds what was written so far and the same command resumes it"
    return "; nothing was written"


def _run_with_warnings(args, verbose: bool) -> int:
    """Run the command; its warnings are shown (one line each) only when it succeeds, after
    it, so that a failure is one line. Floating-point warnings of numerical libraries are shown
    only with ``--verbose``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        code = args.run(args)
    seen = set()
    for w in caught:
        text = str(w.message)
        if text in seen or (issubclass(w.category, RuntimeWarning) and not verbose):
            continue
        seen.add(text)
        _one_line_warning(text, w.category, w.filename, w.lineno)
    return code


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (the usage itself is ``--help``)."""

    def error(self, message: str):
        print(f"lfsynth: error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


#: Options of the top-level command, accepted anywhere on the command line.
GLOBAL_FLAGS = ("--debug", "--verbose")
GLOBAL_VALUES = ("--max-pixels", "--max-views", "--read-timeout", "--max-total-pixels")
_NEGATIVE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Every option string of ``parser`` and its sub-commands that takes a value."""
    found = set()
    for action in parser._actions:  # noqa: SLF001 - argparse keeps no public list
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            for sub in action.choices.values():
                found |= _value_options(sub)
        elif action.option_strings and action.nargs != 0:
            found.update(action.option_strings)
    return found


def _prepare_argv(argv: list[str], parser: argparse.ArgumentParser) -> tuple[list[str], dict]:
    """Take the global options out of ``argv`` wherever they stand, and glue a value that
    starts with a minus (``--grid -3x3``, ``--range -4:4``) to its option so that the option's
    own check reports it, not argparse's "expected one argument"."""
    options: dict = {}
    rest: list[str] = []
    takes_value = _value_options(parser)
    i = 0
    while i < len(argv):
        token = argv[i]
        name, eq, value = token.partition("=")
        if token in GLOBAL_FLAGS:
            options[token[2:].replace("-", "_")] = True
        elif name in GLOBAL_VALUES:
            if not eq:
                if i + 1 >= len(argv):
                    parser.error(f"argument {name}: expected one argument")
                value = argv[i + 1]
                i += 1
            options[name[2:].replace("-", "_")] = value
        elif token in takes_value and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            rest.append(f"{token}={argv[i + 1]}")
            i += 1
        else:
            rest.append(token)
        i += 1
    return rest, options


def _configure(options: dict) -> None:
    """Apply the global options: limits (:mod:`lfsynth.core.limits`) and native chatter."""
    from lfsynth.core import limits, quiet

    quiet.VERBOSE = bool(options.get("verbose"))
    values = {}
    for key, kind, minimum in (
        ("max_pixels", int, 1),
        ("max_views", int, 1),
        ("read_timeout", float, 1e-9),
        ("max_total_pixels", int, 1),
    ):
        if key in options:
            option = "--" + key.replace("_", "-")
            try:
                value = kind(options[key])
                if not value >= minimum or not math.isfinite(value):
                    raise ValueError
            except (TypeError, ValueError):
                raise InputError(
                    option,
                    f"{options[key]!r}: expected a positive {'integer' if kind is int else 'number'}",
                ) from None
            values[key] = value
    limits.configure(
        values.get("max_pixels"),
        values.get("max_views"),
        values.get("read_timeout"),
        values.get("max_total_pixels"),
    )


def _internal_error(exc: BaseException) -> int:
    where = ""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if tb is not None:
        where = f" at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}"
    text = str(exc).splitlines()[0][:200] if str(exc) else ""
    print(
        f"lfsynth: internal error: {type(exc).__name__}{': ' + text if text else ''}{where} (run again with --debug for the traceback)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lfsynth`` command; returns the exit code.

    Every failure ends in one line on stderr: ``lfsynth: error: <path>: <problem>`` (exit 2)
    for bad input or bad usage, ``lfsynth: internal error: ...`` (exit 3) for a bug, with the
    traceback under ``--debug``; ``lfsynth: interrupted; ...`` (130) or ``lfsynth: terminated by
    SIGTERM; ...`` (143) when stopped, naming what was left.
    """
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        argv, options = _prepare_argv(argv, parser)
    except SystemExit as exc:
        return int(exc.code or 0)
    debug = bool(options.get("debug"))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors (one line, see _Parser)
        return int(exc.code or 0)
    warnings.showwarning = _one_line_warning
    before = _output_state(args)
    try:
        with signals.unwind():
            _configure(options)
            return _run_with_warnings(args, bool(options.get("verbose")))
    except KeyboardInterrupt:
        return _stopped(args, signal.SIGINT, before)
    except signals.Terminated as exc:
        return _stopped(args, exc.signum, before)
    except BaseException as exc:  # noqa: BLE001 - a signal's exception wrapped by a library
        if signals.stopped_by is not None:
            return _stopped(args, signals.stopped_by, before)
        return _failed(exc, debug, getattr(args, "output", None))
    finally:
        _configure({})  # the process-wide bounds and chatter setting are this command's only


def _failed(exc: BaseException, debug: bool, output: str | None = None) -> int:
    """The one line and exit code of a command that raised ``exc``; with ``debug`` an internal
    error is raised again (its traceback shown). Exceptions that are not errors (SystemExit)
    pass on. A write that found no room and named no file is the command's ``output``'s."""
    if isinstance(exc, InputError):
        print(f"lfsynth: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if isinstance(exc, BrokenPipeError):  # e.g. `lfsynth info x.h5 | head -1`: the reader went away
        _silence_stdout()
        return EXIT_OK
    if not isinstance(exc, Exception) or debug:
        raise exc
    if isinstance(exc, OSError) and (exc.filename or (exc.errno in NO_ROOM and output)):
        print(f"lfsynth: error: {exc.filename or output}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if isinstance(exc, MemoryError):
        print(
            "lfsynth: error: out of memory: the input needs more memory than this machine has (see --max-pixels, --max-views)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    return _internal_error(exc)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush does not fail again."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
