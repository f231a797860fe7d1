"""``lfsynth capture calibrate | gantry | simulate gantry``."""
from __future__ import annotations

import os

from ..errors import InputError
from .common import EXIT_OK, progress


def cmd_capture(args) -> int:
    if args.action == "calibrate":
        from ..capture.calibrate import calibrate

        if not os.path.isdir(args.dir):
            raise InputError(args.dir, "calibration folder not found")
        calibration = calibrate(args.dir, args.board)
        calibration.save(args.output)
        print(f"calibrated from {calibration.images} board image(s): f = {calibration.K[0][0]:.2f}, {calibration.K[1][1]:.2f} px, "
              f"c = {calibration.K[0][2]:.2f}, {calibration.K[1][2]:.2f}, RMS {calibration.rms:.3f} px -> {args.output}")
        return EXIT_OK
    if args.action == "gantry":
        from ..capture.gantry import ingest
        from ..capture.rig import load_rig

        rig = load_rig(args.rig)
        with progress(rig.rows * rig.cols, "rectify") as step:
            path, provenance = ingest(args.rig, args.output, args.calibration, overwrite=args.overwrite, on_view=step)
        qa = provenance.get("qa", {})
        for name, values in qa.items():
            print(f"  {name.replace('_', ' ')}: median {values['median_px']:+.4f} px, |median| {values['median_abs_px']:.4f} px, RMS {values['rms_px']:.4f} px")
        print(f"rectified {rig.rows}x{rig.cols} views (tilt {provenance['tilt_deg']:.3f} deg from {provenance['orientation_from']}) -> {path}")
        return EXIT_OK
    from ..capture.simulate import simulate_gantry
    from ..scene.scripts import build_scene
    from .common import camera_from_args

    scene = build_scene(args.scene)
    camera = camera_from_args(args, scene.camera.replace(grid=(5, 5), resolution=(960, 1280)))
    truth = simulate_gantry(scene, args.output, grid=camera.grid, resolution=camera.resolution, spp=args.spp, seed=args.seed, jitter_mm=args.jitter_mm)
    print(f"simulated a {camera.V}x{camera.H} gantry capture of {scene.name} (tilt {truth['tilt_deg']} deg) -> {args.output}/rig.toml, truth.json")
    return EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser("capture", help="ingest real gantry captures; simulate them", description="Calibrate a camera from board images, rectify a gantry capture into lfsynth HDF5, or render a synthetic capture with known truth.")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    cal = actions.add_parser("calibrate", help="intrinsics and distortion from board images")
    cal.add_argument("dir", help="folder of board images")
    cal.add_argument("--board", required=True, help="charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT or chessboard:COLSxROWS:SQUARE_MM")
    cal.add_argument("-o", "--output", required=True, help="calibration .json")
    gan = actions.add_parser("gantry", help="rectify a gantry capture into lfsynth HDF5")
    gan.add_argument("rig", help="rig manifest (.toml)")
    gan.add_argument("-o", "--output", required=True, help="output .h5")
    gan.add_argument("--calibration", help="calibration .json (default: the manifest's)")
    gan.add_argument("--overwrite", action="store_true")
    sim = actions.add_parser("simulate", help="render a synthetic capture with known truth")
    sim.add_argument("kind", choices=["gantry"])
    sim.add_argument("scene", help="scene name or script")
    sim.add_argument("-o", "--output", required=True, help="output folder")
    sim.add_argument("--grid", help="views VxH (default 5x5)")
    sim.add_argument("--resolution", help="image YxX (default 960x1280)")
    sim.add_argument("--spp", type=int, default=16)
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--jitter-mm", type=float, default=0.0, help="standard deviation of the stage position error (mm)")
    sim.set_defaults(baseline_mm=None, focus_m=None)
    p.set_defaults(run=cmd_capture)
