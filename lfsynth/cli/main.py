"""``lfsynth`` command line: info, validate, import, export, preview, demo.

Exit codes: 0 ok, 1 a check failed (validate), 2 bad usage or bad input (one line on stderr,
no traceback).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from contextlib import contextmanager

from ..errors import InputError

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


@contextmanager
def progress(total: int, desc: str):
    """A tqdm bar on stderr (hidden when stderr is not a terminal); yields ``step(*_)``."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="view", leave=False, disable=None, file=sys.stderr)
    try:
        yield lambda *_: bar.update(1)
    finally:
        bar.close()


# ----- commands ------------------------------------------------------------------------------
def cmd_info(args) -> int:
    from ..lightfield import LightField
    import numpy as np

    with LightField(args.file) as lf:
        cam = lf.camera
        V, H, Y, X, C = lf.shape
        gt = {}
        for layer in lf.layers:
            for name in lf.gt_names(layer):
                gt[f"{name}" if layer == 0 else f"layers/{layer}/{name}"] = lf.gt_coverage(name, layer)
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
            "focus_distance_m": cam.focus_distance_m if math.isfinite(cam.focus_distance_m) else "inf",
            "disparity_offset_px": cam.disparity_offset_px[0],
            "linear_views": "views_linear" in lf.file,
            "ground_truth": gt,
            "reference_view": list(lf.reference_view) if gt else None,
            "disparity_range_px": disp_range,
            "labels": {str(k): v for k, v in lf.label_names.items()},
            "meta": [k for k in ("scene", "render", "provenance") if lf.meta(k)],
        }
    if args.json:
        print(json.dumps(info, indent=2))
        return EXIT_OK
    print(f"{info['file']}  ({info['size_mb']} MB)")
    print(f"  scene      {info['scene'] or '-'}  category {info['category'] or '-'}  source {info['source']}  created {info['created']}")
    print(f"  views      {V}x{H} of {X}x{Y} px, {C} channel(s){', linear radiance too' if info['linear_views'] else ''}")
    print(f"  camera     f = {cam.focal_length_mm:.6g} mm on {cam.sensor_size_mm:.6g} mm = {cam.focal_length_px:.6g} px, fov {info['fov_deg']:.4g} deg")
    print(f"             baseline {info['baseline_mm'][0]:.6g} x {info['baseline_mm'][1]:.6g} mm, focus {info['focus_distance_m']} m, offset {info['disparity_offset_px']:.6g} px/view")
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
    return EXIT_OK


def cmd_validate(args) -> int:
    from ..lightfield import open_h5
    from ..validate import validate

    with open_h5(args.file) as f:
        total = int(f["camera"].attrs["grid"][0] * f["camera"].attrs["grid"][1]) if "camera" in f and "grid" in f["camera"].attrs else 1
    with progress(total, "validate") as step:
        problems = validate(args.file, progress=lambda n: step())
    if problems:
        print(f"{args.file}: {len(problems)} problem(s)")
        for p in problems:
            print(f"  - {p}")
        return EXIT_CHECK_FAILED
    print(f"{args.file}: valid lfsynth light field")
    return EXIT_OK


def cmd_import(args) -> int:
    from ..interop import detect_format, import_lightfield

    fmt = args.format or detect_format(args.src)
    options = {"overwrite": args.overwrite}
    if fmt == "stanford":
        options.update(focal_length_mm=args.focal_mm, sensor_size_mm=args.sensor_mm, focus_distance_m=args.focus_m)
    total = _count_views_hint(args.src, fmt)
    with progress(total, f"import {fmt}") as step:
        out = import_lightfield(args.src, args.output, fmt, on_view=step, **options)
    print(f"imported {args.src} ({fmt}) -> {out}")
    return EXIT_OK


def _count_views_hint(src: str, fmt: str) -> int | None:
    try:
        if fmt == "hci2016":
            from ..interop.hci2016 import CFG_NAME, read_cfg

            _, values = read_cfg(os.path.join(src, CFG_NAME))
            return int(values["num_cams_x"] * values["num_cams_y"])
        if fmt == "stanford":
            from ..interop.stanford import scan_folder

            return len(scan_folder(src))
    except InputError:
        return None
    return None


def cmd_export(args) -> int:
    from ..interop import export_lightfield
    from ..lightfield import LightField

    with LightField(args.file) as lf:
        with progress(lf.camera.V * lf.camera.H, f"export {args.format}") as step:
            out = export_lightfield(lf, args.format, args.output, overwrite=args.overwrite, on_view=step)
    print(f"exported {args.file} -> {out} ({args.format})")
    return EXIT_OK


def cmd_preview(args) -> int:
    from ..lightfield import LightField
    from ..preview import contact_sheet

    with LightField(args.file) as lf:
        cam = lf.camera
        if args.row is not None and not 0 <= args.row < cam.height:
            raise InputError(args.file, f"--row {args.row} outside 0..{cam.height - 1}")
        if args.col is not None and not 0 <= args.col < cam.width:
            raise InputError(args.file, f"--col {args.col} outside 0..{cam.width - 1}")
        out = contact_sheet(lf, args.output, row=args.row, col=args.col)
    print(f"wrote {out}")
    return EXIT_OK


def cmd_demo(args) -> int:
    """Until a renderer lands: the analytic test pattern through write, validate, preview, export."""
    from ..camera import CameraGrid
    from ..interop import export_lightfield, import_lightfield
    from ..lightfield import LightField
    from ..preview import contact_sheet
    from ..testpattern import write_test_pattern
    from ..validate import validate

    os.makedirs(args.output, exist_ok=True)
    y, x = args.resolution
    camera = CameraGrid(grid=tuple(args.grid), resolution=(y, x), baseline_m=(0.01, 0.01), focal_length_mm=50.0, sensor_size_mm=36.0, focus_distance_m=2.0)
    h5 = os.path.join(args.output, "plates.h5")
    with progress(camera.V * camera.H, "render test pattern") as step:
        write_test_pattern(h5, camera, overwrite=True, on_view=step)
    print(f"wrote {h5}")
    problems = validate(h5)
    print(f"validate: {'ok' if not problems else problems}")
    png = contact_sheet(LightField(h5), os.path.join(args.output, "plates.png"))
    print(f"wrote {png}")
    hci = os.path.join(args.output, "plates_hci2016")
    with LightField(h5) as lf, progress(camera.V * camera.H, "export hci2016") as step:
        export_lightfield(lf, "hci2016", hci, overwrite=True, on_view=step)
    print(f"wrote {hci}/ (HCI 2016 benchmark folder)")
    back = os.path.join(args.output, "plates_roundtrip.h5")
    with progress(camera.V * camera.H, "import hci2016") as step:
        import_lightfield(hci, back, "hci2016", overwrite=True, on_view=step)
    with LightField(h5) as a, LightField(back) as b:
        same = bool((a.views() == b.views()).all()) and bool(
            ((a.gt("disparity") == b.gt("disparity")) | (a.gt("disparity") != a.gt("disparity"))).all()
        )
    print(f"round trip through HCI 2016: views and centre disparity {'identical' if same else 'DIFFER'} -> {back}")
    return EXIT_OK if same and not problems else EXIT_CHECK_FAILED


# ----- parser --------------------------------------------------------------------------------
def _grid(text: str) -> tuple[int, int]:
    try:
        a, b = (int(t) for t in text.lower().split("x"))
        assert a > 0 and b > 0
        return a, b
    except (ValueError, AssertionError):
        raise argparse.ArgumentTypeError(f"expected AxB with positive integers, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(prog="lfsynth", description="Light-field datasets with exact ground truth.")
    parser.add_argument("--version", action="version", version=f"lfsynth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("info", help="summarise a light field file", description="Print the cameras, views and ground truth of an lfsynth HDF5 file.")
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(run=cmd_info)

    p = sub.add_parser("validate", help="check a file against the format spec", description="Check schema, shapes, dtypes, units, NaN policy, masks and depth/disparity consistency; list every problem (exit 1 if any).")
    p.add_argument("file", help="lfsynth HDF5 file")
    p.set_defaults(run=cmd_validate)

    from ..interop import FORMATS

    p = sub.add_parser("import", help="import HCI 2016 / HCI 2013 / Stanford data", description="Import a light field of another format into lfsynth HDF5 (format detected when omitted).")
    p.add_argument("src", help="HCI 2016 folder, HCI 2013 lf.h5 or Stanford archive folder")
    p.add_argument("-o", "--output", required=True, help="output .h5")
    p.add_argument("--format", choices=FORMATS, help="source format (default: detected)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--focal-mm", type=float, default=50.0, help="Stanford: focal length in mm (not in the archive; default 50)")
    p.add_argument("--sensor-mm", type=float, default=36.0, help="Stanford: sensor size of the larger side in mm (default 36)")
    p.add_argument("--focus-m", type=float, default=math.inf, help="Stanford: zero-disparity distance in m (default inf)")
    p.set_defaults(run=cmd_import)

    p = sub.add_parser("export", help="write a light field in another format", description="Write an lfsynth light field as an HCI 2016 folder, an HCI 2013 lf.h5 or a Stanford folder.")
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("--format", choices=FORMATS, required=True, help="target format")
    p.add_argument("output", help="output folder (hci2016, stanford) or .h5 file (hci2013)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(run=cmd_export)

    p = sub.add_parser("preview", help="contact sheet PNG", description="Write a contact sheet: centre view, GT disparity with colour bar, horizontal and vertical EPI, masks and layers.")
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument("-o", "--output", required=True, help="output .png")
    p.add_argument("--row", type=int, help="image row of the horizontal EPI (default: middle)")
    p.add_argument("--col", type=int, help="image column of the vertical EPI (default: middle)")
    p.set_defaults(run=cmd_preview)

    p = sub.add_parser("demo", help="run the main job on its defaults", description="Write a light field with exact GT, validate it, preview it and round-trip it through HCI 2016.")
    p.add_argument("-o", "--output", default="demo-output", help="output folder (default demo-output)")
    p.add_argument("--grid", type=_grid, default=(9, 9), help="views VxH (default 9x9)")
    p.add_argument("--resolution", type=_grid, default=(256, 256), help="image YxX in px (default 256x256)")
    p.set_defaults(run=cmd_demo)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"lfsynth: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lfsynth`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.showwarning = _one_line_warning
    try:
        return args.run(args)
    except InputError as exc:
        print(f"lfsynth: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("lfsynth: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
