"""``lfsynth groundtruth pick | register | evaluate | simulate``: ground truth of captures from scans."""

from __future__ import annotations

import os

import numpy as np

from lfsynth.cli.common import EXIT_OK, check_number, progress
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.outputs import atomic_output, check_output


def _positive(option: str, value: float | None, allow_zero: bool = False) -> None:
    if value is not None and not (np.isfinite(value) and (value >= 0 if allow_zero else value > 0)):
        raise InputError(
            option, f"{value}: expected a {'non-negative' if allow_zero else 'positive'} number"
        )


def _sibling(path: str, suffix: str) -> str:
    return os.path.splitext(path)[0] + suffix


def cmd_pick(args) -> int:
    from lfsynth.core.lightfield import LightField
    from lfsynth.groundtruth.figures import picks_overlay
    from lfsynth.groundtruth.picks import check_picks, read_picks, write_picks
    from lfsynth.groundtruth.pose import estimate_pose, project
    from lfsynth.groundtruth.scans import load_scan

    overlay = _sibling(args.output, "_overlay.png")
    # an existing picks file is an input (it is checked, never rewritten); a new one is the
    # template written here; the overlay is redrawn on every run
    inputs = [args.file, args.scan] + ([args.output] if os.path.exists(args.output) else [])
    check_output(overlay, inputs=inputs, overwrite=True)
    if not os.path.exists(args.output):
        check_output(args.output, inputs=inputs)  # the template's place, before any work
    with LightField(args.file) as lf:
        camera = lf.camera
        view = lf.center
    if view.shape[-1] == 1:
        view = np.repeat(view, 3, axis=-1)
    scan = load_scan(args.scan)
    lo, hi = scan.points.min(axis=0), scan.points.max(axis=0)
    filled = read_picks(args.output) if os.path.exists(args.output) else None
    if filled is not None and len(filled) == 0:
        raise InputError(
            args.output,
            "no row has all of x_px, y_px, X_m, Y_m, Z_m filled yet (delete the file for a new template)",
        )
    if filled is not None:
        check_picks(filled, camera.resolution)
        pose = estimate_pose(filled, camera.K(*camera.center_view), camera.resolution, args.method)
        reprojected = project(filled.points, pose.center_from_scan, camera.K(*camera.center_view))
        sample = scan.points[
            np.random.default_rng(0).choice(
                len(scan.points), min(20000, len(scan.points)), replace=False
            )
        ]
        cam = sample @ pose.center_from_scan[:3, :3].T + pose.center_from_scan[:3, 3]
        picks_overlay(
            overlay,
            view,
            filled.pixels,
            filled.names,
            reprojected,
            project(sample, pose.center_from_scan, camera.K(*camera.center_view)),
            cam[:, 2],
        )
        for name, error, inlier in zip(filled.names, pose.residuals_px, pose.inliers):
            print(f"  {name:<10} {error:8.3f} px{'' if inlier else '  (outlier)'}")
        print(
            f"checked {len(filled)} picks: reprojection RMS {pose.rms_px:.3f} px over {int(pose.inliers.sum())} inliers -> {overlay}"
        )
        return EXIT_OK
    import cv2

    check_number("--count", args.count, minimum=6, maximum=10000)
    gray = cv2.cvtColor(view, cv2.COLOR_RGB2GRAY)
    corners = cv2.goodFeaturesToTrack(
        gray,
        maxCorners=args.count,
        qualityLevel=0.01,
        minDistance=max(gray.shape) / (2.0 * np.sqrt(args.count)),
    )
    corners = (
        np.zeros((0, 2))
        if corners is None
        else cv2.cornerSubPix(
            gray,
            corners,
            (5, 5),
            (-1, -1),
            (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 1e-3),
        ).reshape(-1, 2)
    )
    names = [f"p{i + 1}" for i in range(len(corners))]
    write_picks(args.output, corners, None, names, overwrite=False, inputs=[args.file, args.scan])
    picks_overlay(overlay, view, corners, names)
    print(
        f"wrote a template of {len(corners)} suggested picks -> {args.output} (fill X_m,Y_m,Z_m from the scan; "
        f"scan {os.path.basename(scan.path)} spans {np.round(lo, 4).tolist()} .. {np.round(hi, 4).tolist()} m), overlay -> {overlay}"
    )
    print("run the same command again to check the filled picks")
    return EXIT_OK


def cmd_register(args) -> int:
    from lfsynth.core.lightfield import LightField
    from lfsynth.groundtruth.figures import groundtruth_figure
    from lfsynth.groundtruth.register import RegisterSettings, register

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
    intrinsics_std = None
    if args.intrinsics_std is not None:
        try:
            intrinsics_std = tuple(float(t) for t in args.intrinsics_std.split(","))
        except ValueError:
            intrinsics_std = ()
        if len(intrinsics_std) != 4 or not all(np.isfinite(s) and s >= 0 for s in intrinsics_std):
            raise InputError(
                "--intrinsics-std",
                f"{args.intrinsics_std!r}: expected FX,FY,CX,CY standard deviations in px",
            )
    settings = RegisterSettings(
        method=args.method,
        max_error_px=args.max_error_px,
        auto=args.auto,
        refine=args.refine,
        outliers=args.outliers,
        align=not args.no_align,
        min_overlap=args.min_overlap,
        crop=not args.no_crop,
        thin=not args.no_thin,
        poisson_depth=args.poisson_depth,
        poisson_threads=args.poisson_threads,
        max_hole_m=None if args.max_hole_mm is None else args.max_hole_mm / 1000.0,
        band_px=args.band_px,
        max_incidence_deg=args.max_incidence_deg,
        intrinsics_std=intrinsics_std,
        surface_sigma_m=None if args.surface_sigma_mm is None else args.surface_sigma_mm / 1000.0,
        units=args.units,
        coverage="center" if args.center_only else "all",
    )
    specs = [(p, "object") for p in args.scan] + [
        (p, "transparent") for p in args.transparent or []
    ]
    inputs = [args.file, args.points, *(p for p, _ in specs)]
    figure = _sibling(args.output, "_gt.png")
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
    with LightField(args.output) as lf:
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
    pose = report["pose"]
    timings = report["timings_s"]
    print(
        f"registered {len(specs)} scan(s): reprojection RMS {pose['reprojection_rms_px']:.3f} px, rotation 1-sigma {pose['rotation_std_deg']:.4f} deg, "
        f"position 1-sigma at the picks' centroid {', '.join(f'{1e3 * s:.3f}' for s in pose['centroid_std_m'])} mm (x, y, z)"
    )
    if "valid_fraction_mean" in report:
        print(
            f"valid pixels: {100 * report['valid_fraction_of_hits']:.1f}% of the pixels that see a scan ({100 * report['valid_fraction_mean']:.1f}% of all)"
        )
    print(
        f"time: registration {timings['total_s'] - timings['groundtruth_s']:.1f} s, ground truth {timings['groundtruth_s']:.1f} s -> {args.output}, {figure}"
    )
    return EXIT_OK


def cmd_evaluate(args) -> int:
    import json

    from lfsynth.analysis.accuracy import evaluate_depth, evaluate_points, read_truth
    from lfsynth.core.pfm import read_pfm
    from lfsynth.groundtruth.figures import evaluation_figure

    given = [name for name in ("depth", "disparity", "points") if getattr(args, name)]
    if len(given) != 1:
        raise InputError(args.file, "give exactly one of --depth, --disparity or --points")
    view = None
    if args.view:
        try:
            view = tuple(int(t) for t in args.view.split(","))
        except ValueError:
            view = ()
        if len(view) != 2:
            raise InputError("--view", f"{args.view!r}: expected V,H")
    try:
        tolerances = tuple(float(t) / 1000.0 for t in args.tolerances_mm.split(","))
    except ValueError:
        tolerances = ()
    if not tolerances or not all(np.isfinite(t) and t > 0 for t in tolerances):
        raise InputError(
            "--tolerances-mm",
            f"{args.tolerances_mm!r}: expected positive tolerances in mm, e.g. 1,2,5",
        )
    source = getattr(args, given[0])
    report_path = args.output or _sibling(source, "_eval.json")
    figure = _sibling(report_path, ".png")
    for out in (report_path, figure):
        check_output(out, inputs=[args.file, source], overwrite=args.overwrite)
    truth = read_truth(args.file, view)
    if args.points:
        from lfsynth.groundtruth.scan_formats import load_scans

        points = np.concatenate([s.points for s in load_scans(args.points, units=args.units)])
        result = evaluate_points(truth, points, tolerances)
    else:
        image = read_pfm(source)
        if image.ndim == 3:
            image = image[..., 0]
        if image.shape != truth.depth.shape:
            raise InputError(
                source, f"is {size_text(*image.shape)}, the view {size_text(*truth.depth.shape)}"
            )
        depth = image if args.depth else truth.camera.depth_from_disparity(image)
        result = evaluate_depth(truth, depth, tolerances)
    error = result.pop("error_m", None)
    result.update(
        {
            "truth": os.path.abspath(args.file),
            "reconstruction": os.path.abspath(source),
            "kind": given[0],
        }
    )
    with atomic_output(report_path, overwrite=args.overwrite) as tmp:
        with open(tmp, "w") as fh:
            json.dump(result, fh, indent=1)
    evaluation_figure(figure, {**result, "error_m": error}, truth.valid)
    print(
        f"{given[0]} {source} against {args.file} (view {truth.view[0]},{truth.view[1]}; {result['points']} points on {result['truth_points']} valid GT pixels):"
    )
    print("  tolerance (mm)  accuracy  completeness     F1")
    for row in result["tolerances"]:
        print(
            f"  {row['tolerance_m'] * 1e3:14g}  {row['accuracy']:8.3f}  {row['completeness']:12.3f}  {row['f1']:5.3f}"
        )
    print(f"-> {report_path}, {figure}")
    return EXIT_OK


def cmd_simulate(args) -> int:
    from lfsynth.cli.common import camera_from_args
    from lfsynth.simulation.scanner import simulate_scans
    from lfsynth.synthesis.render.pipeline import RenderSettings, render_lightfield
    from lfsynth.synthesis.scene.scripts import build_scene, parse_assignments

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
            "an intensity-only scan has no colours: give one of --intensity-only and --scanner-colors",
        )
    if args.unaligned and not args.stations:
        raise InputError("--unaligned", "needs --stations N (the stations to leave unaligned)")
    if args.stations and args.split:
        raise InputError("--stations", "stations replace --split's two scans: give one of them")
    _positive("--noise-mm", args.noise_mm, allow_zero=True)
    _positive("--spacing-mm", args.spacing_mm)
    _positive("--pick-noise-px", args.pick_noise_px, allow_zero=True)
    kind = "groundtruth simulate"
    check_output(args.output, overwrite=args.overwrite, kind=kind)
    scene = build_scene(args.scene, parse_assignments(args.set or []))
    camera = camera_from_args(args, scene.camera.replace(grid=(5, 5), resolution=(384, 512)))
    lf_path = os.path.join(args.output, "lf.h5")
    with atomic_output(args.output, overwrite=args.overwrite, kind=kind) as tmp:
        with progress(camera.V * camera.H, "render") as step:
            render_lightfield(
                scene,
                os.path.join(tmp, "lf.h5"),
                RenderSettings(spp=args.spp, seed=args.seed),
                camera,
                on_view=step,
            )
        truth = simulate_scans(
            os.path.join(tmp, "lf.h5"),
            scene,
            tmp,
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
    scans = " ".join(
        ("--transparent " if s["role"] == "transparent" else "--scan ")
        + os.path.join(args.output, s["path"])
        for s in truth["scans"]
    )
    print(
        f"simulated {len(truth['scans'])} scan(s) of {', '.join(truth['objects'] + truth['transparent'])} and {truth['picks']['count']} picks -> {args.output} (truth.json)"
    )
    units = f" --units {args.units}" if args.units != "m" else ""
    print(
        f"next: lfsynth groundtruth register {lf_path} {scans}{units} --points {os.path.join(args.output, 'picks.csv')} -o {os.path.join(args.output, 'registered.h5')}"
    )
    return EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser(
        "groundtruth",
        help="ground truth for captures from registered scans",
        description="Register laser/structured-light scans to a captured light field by pose estimation and write its ground truth (depth, disparity, validity, uncertainty; two layers for separately scanned glass).",
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    pick = actions.add_parser(
        "pick",
        help="write a picks template, or check filled picks",
        description="Without PICKS (or with an unfilled one): write a template of suggested centre-view pixels and an overlay image; fill in the scan coordinates. With filled picks: estimate the pose and draw picks, reprojections and the projected scan.",
    )
    pick.add_argument("file", help="light field (.h5)")
    pick.add_argument("--scan", required=True, help="the scan the 3-D coordinates come from")
    pick.add_argument("-o", "--output", required=True, help="picks .csv or .json")
    pick.add_argument(
        "--count", type=int, default=16, help="suggested picks in a new template (default 16)"
    )
    pick.add_argument("--method", choices=["pycolmap", "opencv"], default="pycolmap")
    pick.set_defaults(run=cmd_pick)

    reg = actions.add_parser(
        "register",
        help="register scans and write the GT",
        description="Estimate one rigid pose for the light field from the picks (optionally with automatic correspondences and photometric refinement), align and mesh the scans, and write a copy of the light field with the registered ground truth and a figure.",
    )
    reg.add_argument("file", help="light field (.h5)")
    reg.add_argument(
        "--scan",
        action="append",
        required=True,
        help="an opaque scan (mesh PLY/OBJ/STL, cloud PLY/PCD/XYZ/PTS, or a scanner's E57/PTX with all its stations); repeat for several; the picks use the first one's frame",
    )
    reg.add_argument(
        "--units",
        choices=["m", "mm", "cm", "in"],
        default="m",
        help="what the scans' coordinates are in (default m); they are read into metres, the unit of the picks' X_m, Y_m, Z_m",
    )
    reg.add_argument(
        "--transparent",
        action="append",
        help="a separately scanned transparent surface (two-layer GT); repeatable",
    )
    reg.add_argument("--points", required=True, help="picks .csv or .json")
    reg.add_argument("-o", "--output", required=True, help="output .h5")
    reg.add_argument(
        "--method",
        choices=["pycolmap", "opencv"],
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
        help="take further scans as they are, not placed onto the first (by the file's registration, ICP or global registration)",
    )
    reg.add_argument(
        "--min-overlap",
        type=float,
        default=0.15,
        help="least fraction of a further scan's points that must overlap the scans placed before it, else it is refused (default 0.15)",
    )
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
        help="threads of the Poisson solve (default: every core for more than a million points, else 1; 1 gives the same bits on every run)",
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
        help="invalid band around depth edges and hole fills, beyond the edge pixels themselves (default 1 px)",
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
    reg.add_argument("--overwrite", action="store_true")
    reg.set_defaults(run=cmd_register)

    ev = actions.add_parser(
        "evaluate",
        help="accuracy, completeness and F1 of a depth map or point cloud against registered GT",
        description="ETH3D's accuracy (reconstruction points within a tolerance of the GT), completeness (GT points within it of the reconstruction) and F1 at several tolerances, against the registered ground truth of one view (its valid pixels); writes a JSON report and a figure.",
    )
    ev.add_argument(
        "file", help="light field with registered ground truth (lfsynth groundtruth register)"
    )
    ev.add_argument("--depth", help="depth map of the view (.pfm, m)")
    ev.add_argument(
        "--disparity", help="disparity map of the view (.pfm, px; an estimator's output)"
    )
    ev.add_argument(
        "--points", help="point cloud in the light field's world frame (PLY/PCD/XYZ/PTS/E57/PTX)"
    )
    ev.add_argument(
        "--units",
        choices=["m", "mm", "cm", "in"],
        default="m",
        help="units of --points (default m)",
    )
    ev.add_argument("--view", help="V,H (default the centre view)")
    ev.add_argument(
        "--tolerances-mm",
        default="1,2,5,10,20,50",
        help="tolerances in mm (default 1,2,5,10,20,50)",
    )
    ev.add_argument(
        "-o",
        "--output",
        help="report .json (default beside the reconstruction, _eval.json; the figure beside it as .png)",
    )
    ev.add_argument("--overwrite", action="store_true")
    ev.set_defaults(run=cmd_evaluate)

    sim = actions.add_parser(
        "simulate",
        help="render a scene and simulate scans and picks with known truth",
        description="Render SCENE with Mitsuba and write scans of its objects (resampled, noisy, with outliers and holes, in an unknown frame), picks with pixel noise and truth.json.",
    )
    sim.add_argument("scene", help="scene name or script (e.g. scanned_objects)")
    sim.add_argument("-o", "--output", required=True, help="output folder")
    sim.add_argument("--set", action="append", metavar="KEY=VALUE", help="scene parameter")
    sim.add_argument("--grid", help="views VxH (default 5x5)")
    sim.add_argument("--resolution", help="image YxX (default 384x512)")
    sim.add_argument("--spp", type=int, default=16)
    sim.add_argument("--seed", type=int, default=0)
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
        help="scan from this many scanner stations 2-5 m away, each keeping what it sees (default 0: one scan of every surface)",
    )
    sim.add_argument(
        "--unaligned",
        action="store_true",
        help="with --stations: each station in its own scanner frame (an unregistered export; register places them by global registration)",
    )
    sim.add_argument(
        "--scanner-colors",
        action="store_true",
        help="scan colours from the scanner's own camera (another exposure, white balance and tone curve than the light field's)",
    )
    sim.add_argument(
        "--intensity-only",
        action="store_true",
        help="no scan colours, a return intensity per point (needs --scan-format e57, ptx or pts)",
    )
    sim.add_argument(
        "--scan-format",
        choices=["ply", "e57", "ptx", "pts"],
        default="ply",
        help="scan files: ply, or with --stations e57/ptx (all stations in one file) or pts (default ply)",
    )
    sim.add_argument(
        "--units",
        choices=["m", "mm", "cm", "in"],
        default="m",
        help="units of the scan files' coordinates (default m; picks stay in metres)",
    )
    sim.add_argument(
        "--spacing-mm", type=float, default=1.5, help="scan point spacing (default 1.5 mm)"
    )
    sim.add_argument(
        "--noise-mm", type=float, default=0.2, help="scan noise along the normal (default 0.2 mm)"
    )
    sim.add_argument("--picks", type=int, default=40, help="number of picks (default 40)")
    sim.add_argument("--pick-noise-px", type=float, default=0.5, help="pick noise (default 0.5 px)")
    sim.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing output folder (one an earlier groundtruth simulate wrote)",
    )
    sim.set_defaults(run=cmd_simulate, baseline_mm=None, focus_m=None)
