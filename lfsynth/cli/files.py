"""``lfsynth info``, ``validate``, ``import``, ``export`` and ``preview``: the commands on one
light-field file or on a light field of another format."""

from __future__ import annotations

import json
import math
import os

import numpy as np

from lfsynth.cli.common import EXIT_CHECK_FAILED, EXIT_OK, check_number, progress
from lfsynth.cli.render import quality_text
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.lightfield import LightField
from lfsynth.core.preview import contact_sheet
from lfsynth.core.validate import validate, view_count
from lfsynth.interop import (
    FORMATS,
    IMPORT_FORMATS,
    Format,
    detect_format,
    export_lightfield,
    hci2016,
    import_lightfield,
    stanford,
)


def cmd_info(args) -> int:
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
    _print_info(args, info, cam, (V, H, Y, X, C), lf.reference_view)
    return EXIT_OK


def _print_info(args, info: dict, cam, shape: tuple, reference_view) -> None:
    """``info``'s text form (what ``--json`` prints as JSON)."""
    V, H, Y, X, C = shape
    gt, disp_range = info["ground_truth"], info["disparity_range_px"]
    print(f"{info['file']}  ({info['size_mb']} MB)")
    print(
        f"  scene      {info['scene'] or '-'}  category {info['category'] or '-'}  source "
        f"{info['source']}  created {info['created']}"
    )
    print(
        f"  views      {V}x{H} of {size_text(Y, X)}, {C} "
        f"channel(s){', linear radiance too' if info['linear_views'] else ''}"
    )
    print(
        f"  camera     f = {cam.focal_length_mm:.6g} mm on {cam.sensor_size_mm:.6g} mm = "
        f"{cam.focal_length_px:.6g} px, fov {info['fov_deg']:.4g} deg"
    )
    print(
        f"             baseline {info['baseline_mm'][0]:.6g} x {info['baseline_mm'][1]:.6g} mm, "
        f"focus {info['focus_distance_m']} m, offset {info['disparity_offset_px']:.6g} px/view"
    )
    if gt:
        print("  ground truth (coverage):")
        for name, coverage in gt.items():
            where = "every view" if coverage == "all" else f"view {tuple(reference_view)} only"
            print(f"             {name:<20} {where}")
        if disp_range:
            print(f"  disparity  {disp_range[0]:.4g} .. {disp_range[1]:.4g} px (reference view)")
    else:
        print("  ground truth: none")
    if info["labels"]:
        print(f"  labels     {', '.join(f'{k}={v}' for k, v in info['labels'].items())}")
    if info["image_quality"]:
        print(f"  quality    {quality_text(args.file)}")
    if info["benchmark"]:
        b = info["benchmark"]
        print(
            f"  benchmark  {b['scale']}x GT {'yes' if b['highres_gt'] else 'no'}, "
            f"{len(b['masks'])} region "
            f"mask(s){', stratified: ' + b['stratified'] if b['stratified'] else ''}"
        )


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
    with progress(view_count(args.file), "validate") as step:
        problems = validate(args.file, progress=lambda n: step())
    if problems:
        print(f"{args.file}: {len(problems)} problem(s)")
        for p in problems:
            print(f"  - {p}")
        return EXIT_CHECK_FAILED
    print(f"{args.file}: valid lfsynth light field")
    with LightField(args.file) as lf:
        recorded = lf.image_quality() is not None
    if recorded:
        print(f"  image quality: {quality_text(args.file)}")
    return EXIT_OK


def cmd_import(args) -> int:
    fmt = args.format or detect_format(args.src)
    options = {"overwrite": args.overwrite}
    check_number("--focal-mm", args.focal_mm, above=0)
    check_number("--sensor-mm", args.sensor_mm, above=0)
    check_number("--focus-m", args.focus_m, above=0, allow_inf=True)
    if args.baseline_mm is not None:
        check_number("--baseline-mm", args.baseline_mm, above=0)
    if fmt in (Format.STANFORD, Format.FOLDER, Format.ESLF):
        options.update(
            focal_length_mm=args.focal_mm,
            sensor_size_mm=args.sensor_mm,
            focus_distance_m=args.focus_m,
        )
    if fmt in (Format.FOLDER, Format.ESLF) and args.baseline_mm is not None:
        options["baseline_mm"] = args.baseline_mm
    if fmt == Format.FOLDER:
        options.update(pattern=args.pattern, first=args.first)
    if fmt == Format.ESLF:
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
        if fmt == Format.HCI2016:
            _, values = hci2016.read_cfg(os.path.join(src, hci2016.CFG_NAME))
            return int(values["num_cams_x"] * values["num_cams_y"])
        if fmt == Format.STANFORD:
            return len(stanford.scan_folder(src))
    except InputError:
        return None
    return None


def cmd_export(args) -> int:
    with LightField(args.file) as lf:
        with progress(lf.camera.V * lf.camera.H, f"export {args.format}") as step:
            out = export_lightfield(
                lf, args.format, args.output, overwrite=args.overwrite, on_view=step
            )
    print(f"exported {args.file} -> {out} ({args.format})")
    return EXIT_OK


def cmd_preview(args) -> int:
    with LightField(args.file) as lf:
        cam = lf.camera
        if args.row is not None and not 0 <= args.row < cam.height:
            raise InputError(args.file, f"--row {args.row} outside 0..{cam.height - 1}")
        if args.col is not None and not 0 <= args.col < cam.width:
            raise InputError(args.file, f"--col {args.col} outside 0..{cam.width - 1}")
        out = contact_sheet(lf, args.output, row=args.row, col=args.col, overwrite=args.overwrite)
    print(f"wrote {out}")
    return EXIT_OK


# ----- parsers -------------------------------------------------------------------------------
def add_info_parser(sub) -> None:
    """The ``info`` command's parser."""
    p = sub.add_parser(
        "info",
        help="summarise a light field file",
        description="Print the cameras, views and ground truth of an lfsynth HDF5 file.",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(run=cmd_info)


def add_validate_parser(sub) -> None:
    """The ``validate`` command's parser."""
    p = sub.add_parser(
        "validate",
        help="check a file against the format spec",
        description="Check schema, shapes, dtypes, units, NaN policy, masks and depth/disparity "
        "consistency; list every problem (exit 1 if any).",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.set_defaults(run=cmd_validate)


def add_import_parser(sub) -> None:
    """The ``import`` command's parser."""
    p = sub.add_parser(
        "import",
        help="import HCI 2016 / HCI 2013 / Stanford / view folders / ESLF",
        description="Import a light field of another format into lfsynth HDF5 (format detected "
        "when omitted; an ESLF image needs --format eslf).",
    )
    p.add_argument(
        "src",
        help="HCI 2016 folder, HCI 2013 lf.h5, Stanford archive folder, folder of views (R_C.png, "
        "NNNN_RR_CC.png, --pattern) or ESLF image",
    )
    p.add_argument("-o", "--output", required=True, help="output .h5")
    p.add_argument("--format", choices=IMPORT_FORMATS, help="source format (default: detected)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument(
        "--pattern",
        help="folder: view file names with {row}, {col} (and {index}, {ext}), e.g. "
        "'{row}_{col}.png' (default: detected)",
    )
    p.add_argument(
        "--first",
        type=int,
        help="folder: the index the full grid starts at (0 or 1), checked and recorded (default: "
        "the smallest found)",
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
        help="folder, eslf: distance between neighbouring views in mm (default 1 for folders, 0.1 "
        "for ESLF)",
    )
    p.set_defaults(run=cmd_import)


def add_export_parser(sub) -> None:
    """The ``export`` command's parser."""
    p = sub.add_parser(
        "export",
        help="write a light field in another format",
        description="Write an lfsynth light field as an HCI 2016 folder, an HCI 2013 lf.h5 or a "
        "Stanford folder.",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("--format", choices=FORMATS, required=True, help="target format")
    p.add_argument("output", help="output folder (hci2016, stanford) or .h5 file (hci2013)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(run=cmd_export)


def add_preview_parser(sub) -> None:
    """The ``preview`` command's parser."""
    p = sub.add_parser(
        "preview",
        help="contact sheet PNG",
        description="Write a contact sheet: centre view, GT disparity with colour bar, horizontal "
        "and vertical EPI, masks and layers.",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("-o", "--output", required=True, help="output .png")
    p.add_argument("--row", type=int, help="image row of the horizontal EPI (default: middle)")
    p.add_argument("--col", type=int, help="image column of the vertical EPI (default: middle)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(run=cmd_preview)
