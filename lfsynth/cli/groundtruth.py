"""``lfsynth groundtruth pick | register | evaluate | simulate``: ground truth of captures from
scans."""

from __future__ import annotations

import os

import numpy as np

from lfsynth.cli.common import EXIT_OK, check_number, progress
from lfsynth.cli.groundtruth_evaluate import add_evaluate_parser
from lfsynth.cli.groundtruth_pick import add_pick_parser
from lfsynth.cli.options import (
    POSE_METHODS,
    add_camera_render,
    add_output,
    add_overwrite,
    add_units,
    sibling,
)
from lfsynth.core.errors import InputError
from lfsynth.core.outputs import atomic_output, check_output

#: ``groundtruth simulate --scan-format`` choices (:class:`lfsynth.simulation.scanner.ScanFormat`).
SCAN_FORMATS = ["ply", "e57", "ptx", "pts"]


def _positive(option: str, value: float | None, allow_zero: bool = False) -> None:
    if value is not None and not (np.isfinite(value) and (value >= 0 if allow_zero else value > 0)):
        raise InputError(
            option, f"{value}: expected a {'non-negative' if allow_zero else 'positive'} number"
        )


def cmd_register(args) -> int:
    from lfsynth.core.lightfield import LightField
    from lfsynth.groundtruth.register import register

    settings = _register_settings(args)
    specs = [(p, "object") for p in args.scan] + [
        (p, "transparent") for p in args.transparent or []
    ]
    inputs = [args.file, args.points, *(p for p, _ in specs)]
    figure = sibling(args.output, "_gt.png")
    check_output(args.output, inputs=inputs, overwrite=args.overwrite)
    check_output(figure, inputs=inputs, overwrite=args.overwrite)
    with LightField(args.file) as lf:
        total = lf.shape[0] * lf.shape[1]
    with progress(total, "ground truth") as step:
        report = register(
            args.file,
            specs,
            args.points,
            args.output,
            settings,
            overwrite=args.overwrite,
            log=lambda m: print(m),
            on_view=step,
        )
    _groundtruth_figure(args.output, figure)
    pose = report["pose"]
    timings = report["timings_s"]
    centroid_std = ", ".join(f"{1e3 * s:.3f}" for s in pose["centroid_std_m"])
    print(
        f"registered {len(specs)} scan(s): reprojection RMS {pose['reprojection_rms_px']:.3f} "
        f"px, rotation 1-sigma {pose['rotation_std_deg']:.4f} deg, position 1-sigma at the "
        f"picks' centroid {centroid_std} mm (x, y, z)"
    )
    if "valid_fraction_mean" in report:
        print(
            f"valid pixels: {100 * report['valid_fraction_of_hits']:.1f}% of the pixels that see "
            f"a scan ({100 * report['valid_fraction_mean']:.1f}% of all)"
        )
    print(
        f"time: registration {timings['total_s'] - timings['groundtruth_s']:.1f} s, ground "
        f"truth {timings['groundtruth_s']:.1f} s -> {args.output}, {figure}"
    )
    return EXIT_OK


def _register_settings(args):
    """The :class:`~lfsynth.groundtruth.register.RegisterSettings` of ``groundtruth
    register``'s options, checked (InputError names the option)."""
    from lfsynth.groundtruth.register import (
        CloudSettings,
        MeshSettings,
        PoseSettings,
        RefineSettings,
        RegisterSettings,
        StationSettings,
        TruthSettings,
    )

    for option, value in (
        ("--surface-sigma-mm", args.surface_sigma_mm),
        ("--max-hole-mm", args.max_hole_mm),
    ):
        _positive(option, value, allow_zero=True)
    _positive("--max-error-px", args.max_error_px)
    check_number("--poisson-depth", args.poisson_depth, minimum=4, maximum=14)
    check_number("--poisson-threads", args.poisson_threads, minimum=1, maximum=1024)
    check_number("--min-overlap", args.min_overlap, minimum=0, maximum=1)
    if not 0 < args.max_incidence_deg <= 90:
        raise InputError(
            "--max-incidence-deg", f"{args.max_incidence_deg}: expected an angle in (0, 90]"
        )
    if args.band_px < 0:
        raise InputError("--band-px", f"{args.band_px}: expected >= 0")
    intrinsics_std = _intrinsics_std(args.intrinsics_std)
    return RegisterSettings(
        units=args.units,
        pose=PoseSettings(method=args.method, max_error_px=args.max_error_px),
        refinement=RefineSettings(auto=args.auto, mode=args.refine),
        clouds=CloudSettings(outliers=args.outliers, crop=not args.no_crop, thin=not args.no_thin),
        stations=StationSettings(align=not args.no_align, min_overlap=args.min_overlap),
        meshing=MeshSettings(
            poisson_depth=args.poisson_depth,
            poisson_threads=args.poisson_threads,
            max_hole_m=None if args.max_hole_mm is None else args.max_hole_mm / 1000.0,
        ),
        truth=TruthSettings(
            band_px=args.band_px,
            max_incidence_deg=args.max_incidence_deg,
            intrinsics_std=intrinsics_std,
            surface_sigma_m=(
                None if args.surface_sigma_mm is None else args.surface_sigma_mm / 1000.0
            ),
            coverage="center" if args.center_only else "all",
        ),
    )


def _intrinsics_std(text: str | None) -> tuple[float, ...] | None:
    """``--intrinsics-std FX,FY,CX,CY`` as four non-negative floats (None: not given)."""
    if text is None:
        return None
    try:
        values = tuple(float(t) for t in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or not all(np.isfinite(s) and s >= 0 for s in values):
        raise InputError(
            "--intrinsics-std", f"{text!r}: expected FX,FY,CX,CY standard deviations in px"
        )
    return values


def _groundtruth_figure(path: str, figure: str) -> None:
    """The figure of a registered light field's reference view: view, depth, validity, depth
    1-sigma (and the second layer's depth)."""
    from lfsynth.core.lightfield import LightField
    from lfsynth.groundtruth.figures import groundtruth_figure

    with LightField(path) as lf:
        v, h = lf.reference_view
        layer1 = lf.gt("depth", v, h, layer=1) if 1 in lf.layers else None
        groundtruth_figure(
            figure,
            lf.center if lf.shape[-1] == 3 else np.repeat(lf.center, 3, -1),
            lf.gt("depth", v, h),
            lf.gt("valid", v, h),
            lf.gt("depth_sigma", v, h),
            layer1,
        )


def _check_simulate_args(args) -> None:
    """InputError for ``groundtruth simulate`` options that contradict each other or are out
    of range."""
    check_number("--spp", args.spp, minimum=1)
    check_number("--picks", args.picks, minimum=6)
    check_number("--stations", args.stations, minimum=0, maximum=5)
    if args.scan_format != "ply" and args.stations == 0:
        raise InputError(
            "--scan-format", f"{args.scan_format} records scanner stations: give --stations N"
        )
    if args.intensity_only and args.scan_format == "ply":
        raise InputError(
            "--intensity-only",
            "PLY holds no intensity: give --stations N --scan-format e57, ptx or pts",
        )
    if args.intensity_only and args.scanner_colors:
        raise InputError(
            "--intensity-only",
            "an intensity-only scan has no colours: give one of --intensity-only and "
            "--scanner-colors",
        )
    if args.unaligned and not args.stations:
        raise InputError("--unaligned", "needs --stations N (the stations to leave unaligned)")
    if args.stations and args.split:
        raise InputError("--stations", "stations replace --split's two scans: give one of them")
    _positive("--noise-mm", args.noise_mm, allow_zero=True)
    _positive("--spacing-mm", args.spacing_mm)
    _positive("--pick-noise-px", args.pick_noise_px, allow_zero=True)


def cmd_simulate(args) -> int:
    from lfsynth.cli.common import camera_from_args
    from lfsynth.simulation.scanner import ScanSettings, scan_scene
    from lfsynth.synthesis.render.pipeline import RenderSettings, render_lightfield
    from lfsynth.synthesis.scene.scripts import build_scene, parse_assignments

    _check_simulate_args(args)
    kind = "groundtruth simulate"
    check_output(args.output, overwrite=args.overwrite, kind=kind)
    scene = build_scene(args.scene, parse_assignments(args.set or []))
    camera = camera_from_args(args, scene.camera.replace(grid=(5, 5), resolution=(384, 512)))
    lf_path = os.path.join(args.output, "lf.h5")
    settings = ScanSettings(
        objects=args.object or None,
        transparent=args.transparent or None,
        spacing_m=args.spacing_mm / 1000.0,
        noise_m=args.noise_mm / 1000.0,
        split=args.split,
        picks=args.picks,
        pick_noise_px=args.pick_noise_px,
        seed=args.seed,
        stations=args.stations,
        scan_format=args.scan_format,
        units=args.units,
        aligned=not args.unaligned,
        scanner_colors=args.scanner_colors,
        intensity_only=args.intensity_only,
    )
    with atomic_output(args.output, overwrite=args.overwrite, kind=kind) as tmp:
        with progress(camera.V * camera.H, "render") as step:
            render_lightfield(
                scene,
                os.path.join(tmp, "lf.h5"),
                RenderSettings(spp=args.spp, seed=args.seed),
                camera,
                on_view=step,
            )
        truth = scan_scene(os.path.join(tmp, "lf.h5"), scene, tmp, settings)
    scans = " ".join(
        ("--transparent " if s["role"] == "transparent" else "--scan ")
        + os.path.join(args.output, s["path"])
        for s in truth["scans"]
    )
    print(
        f"simulated {len(truth['scans'])} scan(s) of "
        f"{', '.join(truth['objects'] + truth['transparent'])} and {truth['picks']['count']} "
        f"picks -> {args.output} (truth.json)"
    )
    units = f" --units {args.units}" if args.units != "m" else ""
    print(
        f"next: lfsynth groundtruth register {lf_path} {scans}{units} --points "
        f"{os.path.join(args.output, 'picks.csv')} -o "
        f"{os.path.join(args.output, 'registered.h5')}"
    )
    return EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser(
        "groundtruth",
        help="ground truth for captures from registered scans",
        description=(
            "Register laser/structured-light scans to a captured light field by pose estimation "
            "and write its ground truth (depth, disparity, validity, uncertainty; two layers for "
            "separately scanned glass)."
        ),
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    add_pick_parser(actions)
    _add_register(actions)
    add_evaluate_parser(actions)
    _add_simulate(actions)


def _add_register(actions) -> None:
    reg = actions.add_parser(
        "register",
        help="register scans and write the GT",
        description=(
            "Estimate one rigid pose for the light field from the picks (optionally with "
            "automatic correspondences and photometric refinement), align and mesh the scans, and "
            "write a copy of the light field with the registered ground truth and a figure."
        ),
    )
    reg.add_argument("file", help="light field (.h5)")
    reg.add_argument(
        "--scan",
        action="append",
        required=True,
        help=(
            "an opaque scan (mesh PLY/OBJ/STL, cloud PLY/PCD/XYZ/PTS, or a scanner's E57/PTX with "
            "all its stations); repeat for several; the picks use the first one's frame"
        ),
    )
    add_units(
        reg,
        "what the scans' coordinates are in (default m); they are read into metres, the unit "
        "of the picks' X_m, Y_m, Z_m",
    )
    reg.add_argument(
        "--transparent",
        action="append",
        help="a separately scanned transparent surface (two-layer GT); repeatable",
    )
    reg.add_argument("--points", required=True, help="picks .csv or .json")
    add_output(reg, "output .h5")
    reg.add_argument(
        "--method",
        choices=POSE_METHODS,
        default="pycolmap",
        help="pose estimator (default pycolmap)",
    )
    reg.add_argument(
        "--max-error-px", type=float, default=4.0, help="RANSAC inlier threshold (default 4 px)"
    )
    reg.add_argument(
        "--auto",
        action="store_true",
        help="add automatic correspondences (rendered scan vs centre view)",
    )
    reg.add_argument(
        "--refine",
        choices=["none", "photometric"],
        default="none",
        help="photometric pose refinement against the scan colours",
    )
    reg.add_argument(
        "--outliers",
        choices=["statistical", "radius", "density", "none"],
        default="statistical",
        help="point-cloud outlier removal (default statistical)",
    )
    reg.add_argument(
        "--no-align",
        action="store_true",
        help=(
            "take further scans as they are, not placed onto the first (by the file's "
            "registration, ICP or global registration)"
        ),
    )
    reg.add_argument(
        "--min-overlap",
        type=float,
        default=0.15,
        help=(
            "least fraction of a further scan's points that must overlap the scans placed before "
            "it, else it is refused (default 0.15)"
        ),
    )
    _add_register_geometry(reg)
    reg.set_defaults(run=cmd_register)


def _add_register_geometry(reg) -> None:
    """``groundtruth register``'s meshing and ground-truth options."""
    reg.add_argument(
        "--no-crop", action="store_true", help="mesh the whole scans, not only what the views see"
    )
    reg.add_argument(
        "--no-thin",
        action="store_true",
        help="mesh every point, not points averaged to half the views' pixel footprint",
    )
    reg.add_argument(
        "--poisson-depth",
        type=int,
        help="octree depth of Poisson meshing (default: from the point spacing)",
    )
    reg.add_argument(
        "--poisson-threads",
        type=int,
        help=(
            "threads of the Poisson solve (default: every core for more than a million points, "
            "else 1; 1 gives the same bits on every run)"
        ),
    )
    reg.add_argument(
        "--max-hole-mm",
        type=float,
        help="close holes of mesh scans up to this size (default a tenth of the scan)",
    )
    reg.add_argument(
        "--band-px",
        type=int,
        default=1,
        help=(
            "invalid band around depth edges and hole fills, beyond the edge pixels themselves "
            "(default 1 px)"
        ),
    )
    reg.add_argument(
        "--max-incidence-deg",
        type=float,
        default=80.0,
        help="grazing limit between ray and normal (default 80 deg)",
    )
    reg.add_argument(
        "--surface-sigma-mm", type=float, help="scan noise along the normal (default: measured)"
    )
    reg.add_argument(
        "--intrinsics-std",
        help="FX,FY,CX,CY 1-sigma in px (default: the capture's calibration, else 0)",
    )
    reg.add_argument("--center-only", action="store_true", help="GT for the centre view only")
    add_overwrite(reg)


def _add_simulate(actions) -> None:
    sim = actions.add_parser(
        "simulate",
        help="render a scene and simulate scans and picks with known truth",
        description=(
            "Render SCENE with Mitsuba and write scans of its objects (resampled, noisy, with "
            "outliers and holes, in an unknown frame), picks with pixel noise and truth.json."
        ),
    )
    sim.add_argument("scene", help="scene name or script (e.g. scanned_objects)")
    add_output(sim, "output folder")
    sim.add_argument("--set", action="append", metavar="KEY=VALUE", help="scene parameter")
    add_camera_render(sim, "384x512")
    sim.add_argument(
        "--object",
        action="append",
        help="scanned object (default: all but backdrop, floor, emitters)",
    )
    sim.add_argument("--transparent", action="append", help="glass object scanned separately")
    sim.add_argument(
        "--split", action="store_true", help="two overlapping scans with a small unknown offset"
    )
    sim.add_argument(
        "--stations",
        type=int,
        default=0,
        help=(
            "scan from this many scanner stations 2-5 m away, each keeping what it sees (default "
            "0: one scan of every surface)"
        ),
    )
    sim.add_argument(
        "--unaligned",
        action="store_true",
        help=(
            "with --stations: each station in its own scanner frame (an unregistered export; "
            "register places them by global registration)"
        ),
    )
    sim.add_argument(
        "--scanner-colors",
        action="store_true",
        help=(
            "scan colours from the scanner's own camera (another exposure, white balance and tone "
            "curve than the light field's)"
        ),
    )
    sim.add_argument(
        "--intensity-only",
        action="store_true",
        help="no scan colours, a return intensity per point (needs --scan-format e57, ptx or pts)",
    )
    sim.add_argument(
        "--scan-format",
        choices=SCAN_FORMATS,
        default="ply",
        help=(
            "scan files: ply, or with --stations e57/ptx (all stations in one file) or pts "
            "(default ply)"
        ),
    )
    add_units(sim, "units of the scan files' coordinates (default m; picks stay in metres)")
    sim.add_argument(
        "--spacing-mm", type=float, default=1.5, help="scan point spacing (default 1.5 mm)"
    )
    sim.add_argument(
        "--noise-mm", type=float, default=0.2, help="scan noise along the normal (default 0.2 mm)"
    )
    sim.add_argument("--picks", type=int, default=40, help="number of picks (default 40)")
    sim.add_argument("--pick-noise-px", type=float, default=0.5, help="pick noise (default 0.5 px)")
    add_overwrite(
        sim, "replace an existing output folder (one an earlier groundtruth simulate wrote)"
    )
    sim.set_defaults(run=cmd_simulate, baseline_mm=None, focus_m=None)
