"""``lfsynth capture calibrate | gantry | lytro | raytrix | simulate gantry|lytro|raytrix``."""

from __future__ import annotations

import math
import os

from lfsynth.cli.common import EXIT_OK, check_number, parse_pair, progress
from lfsynth.cli.options import add_camera_render, add_output, add_overwrite
from lfsynth.core.errors import InputError
from lfsynth.core.outputs import atomic_output, check_output


def cmd_capture(args) -> int:
    return {
        "calibrate": _calibrate,
        "gantry": _gantry,
        "lytro": _lytro,
        "raytrix": _raytrix,
        "simulate": _simulate,
    }[args.action](args)


def _calibrate(args) -> int:
    from lfsynth.capture.calibrate import calibrate

    if not os.path.isdir(args.dir):
        raise InputError(args.dir, "calibration folder not found")
    check_output(args.output, inputs=[args.dir], overwrite=args.overwrite)
    calibration = calibrate(args.dir, args.board, distortion=args.distortion)
    calibration.save(args.output, overwrite=args.overwrite, inputs=[args.dir])
    print(
        f"calibrated from {calibration.images} board image(s): f = {calibration.K[0][0]:.2f}, "
        f"{calibration.K[1][1]:.2f} px, "
        f"c = {calibration.K[0][2]:.2f}, {calibration.K[1][2]:.2f}, RMS {calibration.rms:.3f} "
        f"px -> {args.output}"
    )
    return EXIT_OK


def _gantry(args) -> int:
    from lfsynth.capture.gantry import ingest
    from lfsynth.capture.rig import load_rig

    rig = load_rig(args.rig)
    with progress(rig.rows * rig.cols, "rectify") as step:
        path, provenance = ingest(
            args.rig, args.output, args.calibration, overwrite=args.overwrite, on_view=step
        )
    qa = provenance.get("qa", {})
    for name, values in qa.items():
        print(
            f"  {name.replace('_', ' ')}: median {values['median_px']:+.4f} px, |median| "
            f"{values['median_abs_px']:.4f} px, RMS {values['rms_px']:.4f} px"
        )
    print(
        f"rectified {rig.rows}x{rig.cols} views (tilt {provenance['tilt_deg']:.3f} deg from "
        f"{provenance['orientation_from']}) -> {path}"
    )
    return EXIT_OK


def _lytro(args) -> int:
    from lfsynth.capture.lytro import ingest_lytro

    with progress(None, "decode") as step:
        path, provenance = ingest_lytro(
            args.raw,
            args.white,
            args.output,
            views=args.views,
            flip=args.flip,
            black=args.black,
            white_level=args.white_level,
            bayer=args.bayer,
            dark_path=args.dark,
            colour=not args.no_colour,
            overwrite=args.overwrite,
            on_view=step,
        )
    grid = provenance["lenslet_grid"]
    if provenance.get("white_choice"):
        choice = provenance["white_choice"]
        print(
            f"white image: {choice['chosen']} (zoom/focus steps {choice['chosen_steps']}; the "
            f"raw's {choice['raw_steps']}; {len(choice['candidates'])} in the folder)"
        )
    calibration = provenance["calibration"]
    print(
        f"lenslet grid: {'square' if grid.get('tiling') == 'square' else 'hexagonal'}, pitch "
        f"{grid['pitch_px']:.4f} px, rotation {math.degrees(grid['rotation_rad']):.4f} deg, "
        f"offset ({grid['offset_xy'][0]:.3f}, {grid['offset_xy'][1]:.3f}) px, "
        f"{grid['rows']}x{grid['cols']} lenslets, centre fit RMS "
        f"{calibration.get('rms_px', float('nan')):.3f} px"
    )
    if "dark" in calibration:
        print(f"dark frame: subtracted, {calibration['dark']['hot_pixels']} hot pixels filled")
    print(
        "view order: "
        f"{'reversed (--flip)' if provenance['flip'] else 'as the micro-images hold them'}"
    )
    if "colour" in calibration:
        colour = calibration["colour"]
        print(
            f"colour: matrix from the {colour['matrix_from']}, white balance relative to the "
            f"white image {[round(g, 3) for g in colour['white_balance']]}"
        )
    print(f"decoded -> {path} (camera model: {provenance['camera_from']})")
    return EXIT_OK


def _raytrix(args) -> int:
    from lfsynth.capture.raytrix import ingest_raytrix

    with progress(args.views * args.views, "render") as step:
        path, provenance = ingest_raytrix(
            args.raw,
            args.calib,
            args.output,
            views=args.views,
            view_step_px=args.view_step_px,
            scale=args.scale,
            white_path=args.white,
            bayer=args.bayer,
            fit_grid=not args.no_grid_fit,
            overwrite=args.overwrite,
            on_view=step,
        )
    for line in raytrix_decisions(provenance):
        print(line)
    print(
        f"rendered {args.views}x{args.views} all-in-focus views -> {path} (virtual depth in "
        "/capture/virtual_depth; decisions in /meta/provenance)"
    )
    return EXIT_OK


def raytrix_decisions(provenance: dict) -> list[str]:
    """What ``capture raytrix`` decided, as lines for the terminal."""
    lines = []
    grid = provenance["lens_grid"]
    if isinstance(grid, dict):
        lines.append(
            f"lens grid: pitch {grid['pitch_px'][0]:.3f}/{grid['pitch_px'][1]:.3f} px, "
            f"rotation {grid['rotation_deg']:.3f} deg, moved {grid['shift_px'][0]:+.2f}, "
            f"{grid['shift_px'][1]:+.2f} px "
            f"from the calibration's offset; fit residual {grid['residual_px']:.3f} px over "
            f"{grid['tiles']} tiles (ring score {grid['score']:.2f})"
        )
        if "warning" in grid:
            lines.append(f"lfsynth: warning: {grid['warning']}")
    else:
        lines.append(f"lens grid: {grid}")
    micro = provenance["micro_images"]
    lines.append(
        f"micro-images: {micro['micro_images']} (neighbour match cost "
        f"{micro['galilean_cost']:.3f} upright, {micro['keplerian_cost']:.3f} inverted)"
    )
    types = provenance["lens_types"]
    told = (
        "identified in the raw"
        if types["from"] == "raw"
        else f"as in the calibration ({(types['evidence'] or {}).get('reason', 'not identified')})"
    )
    lines.append(f"lens types: {told}; lenses per type {types['counts']}")
    patches = provenance["patch_sizes"]
    lines.append(
        f"patch sizes: median {patches['median_px']:.2f} px, "
        f"{100 * patches['measured_share']:.0f}% of lenses measured; histogram "
        + ", ".join(f"{k} px: {v}" for k, v in patches["histogram_px"].items() if v)
    )
    return lines


def _simulate(args) -> int:
    from lfsynth.synthesis.scene.scripts import build_scene

    kind = f"capture simulate {args.kind}"
    check_number("--spp", args.spp, minimum=1)
    check_number("--jitter-mm", args.jitter_mm, minimum=0)
    check_number("--pitch-px", args.pitch_px, minimum=4)
    check_number("--rotation-deg", args.rotation_deg, minimum=-30, maximum=30)
    check_number("--diameter-px", args.diameter_px, minimum=6)
    check_output(args.output, overwrite=args.overwrite, kind=kind)
    scene = build_scene(args.scene)
    simulate = {"lytro": _simulate_lytro, "raytrix": _simulate_raytrix}.get(
        args.kind, _simulate_gantry
    )
    return simulate(args, scene, kind)


def _simulate_lytro(args, scene, kind: str) -> int:
    from lfsynth.simulation.lytro import simulate_lytro

    size = parse_pair("--size", args.size or "480x480", minimum=16)
    with (
        progress(None, "render") as step,
        atomic_output(args.output, overwrite=args.overwrite, kind=kind) as tmp,
    ):
        truth = simulate_lytro(
            scene,
            tmp,
            sensor=args.sensor,
            size=size,
            pitch_px=args.pitch_px,
            rotation_deg=args.rotation_deg,
            spp=args.spp,
            seed=args.seed,
            tiling=args.tiling,
            dark=args.dark,
            on_view=step,
        )
    print(
        f"simulated a {args.sensor} lenslet raw of {scene.name} ({size[0]}x{size[1]} px, pitch "
        f"{args.pitch_px} px, {truth['views']}x{truth['views']} views) -> "
        f"{args.output}/"
        + ", ".join(truth[k] for k in ("raw", "white", "dark") if k in truth)
        + ", source.h5, truth.json"
    )
    return EXIT_OK


def _simulate_raytrix(args, scene, kind: str) -> int:
    from lfsynth.simulation.raytrix import simulate_raytrix

    size = parse_pair("--size", args.size or "480x640", minimum=16)
    with (
        progress(None, "render") as step,
        atomic_output(args.output, overwrite=args.overwrite, kind=kind) as tmp,
    ):
        simulate_raytrix(
            scene,
            tmp,
            size=size,
            diameter_px=args.diameter_px,
            spp=args.spp,
            seed=args.seed,
            on_view=step,
        )
    print(
        f"simulated a focused plenoptic raw of {scene.name} ({size[0]}x{size[1]} px, micro-lens "
        f"{args.diameter_px} px, three lens types) -> "
        f"{args.output}/raw.png, calib.xml, source.h5, truth.json"
    )
    return EXIT_OK


def _simulate_gantry(args, scene, kind: str) -> int:
    from lfsynth.cli.common import camera_from_args
    from lfsynth.simulation.gantry import simulate_gantry

    camera = camera_from_args(args, scene.camera.replace(grid=(5, 5), resolution=(960, 1280)))
    with atomic_output(args.output, overwrite=args.overwrite, kind=kind) as tmp:
        truth = simulate_gantry(
            scene,
            tmp,
            grid=camera.grid,
            resolution=camera.resolution,
            spp=args.spp,
            seed=args.seed,
            jitter_mm=args.jitter_mm,
        )
    print(
        f"simulated a {camera.V}x{camera.H} gantry capture of {scene.name} (tilt "
        f"{truth['tilt_deg']} deg) -> {args.output}/rig.toml, truth.json"
    )
    return EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser(
        "capture",
        help="ingest real gantry captures; simulate them",
        description=(
            "Calibrate a camera from board images, rectify a gantry capture into lfsynth HDF5, or "
            "render a synthetic capture with known truth."
        ),
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    _add_calibrate(actions)
    _add_gantry(actions)
    _add_lytro(actions)
    _add_raytrix(actions)
    _add_simulate(actions)
    p.set_defaults(run=cmd_capture)


def _add_calibrate(actions) -> None:
    cal = actions.add_parser("calibrate", help="intrinsics and distortion from board images")
    cal.add_argument("dir", help="folder of board images")
    cal.add_argument(
        "--board",
        required=True,
        help="charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT or chessboard:COLSxROWS:SQUARE_MM",
    )
    cal.add_argument(
        "--distortion",
        choices=["radial", "rational", "thin-prism"],
        default="radial",
        help=(
            "OpenCV distortion model: radial k1 k2 (default), rational k1..k6 p1 p2, thin-prism "
            "(rational + s1..s4)"
        ),
    )
    add_output(cal, "calibration .json")
    add_overwrite(cal, "replace an existing calibration file")


def _add_gantry(actions) -> None:
    gan = actions.add_parser("gantry", help="rectify a gantry capture into lfsynth HDF5")
    gan.add_argument("rig", help="rig manifest (.toml)")
    add_output(gan, "output .h5")
    gan.add_argument("--calibration", help="calibration .json (default: the manifest's)")
    add_overwrite(gan)


def _add_lytro(actions) -> None:
    ly = actions.add_parser(
        "lytro",
        help="decode a lenslet (plenoptic 1.0) raw into lfsynth HDF5",
        description=(
            "Decode a Lytro LFP/LFR raw (12-bit F01, 10-bit Illum) or a 16-bit PNG/TIFF lenslet "
            "raw with its white image: lenslet grid from the white image, devignetting, "
            "demosaicing, slicing, hexagonal-to-rectangular resampling."
        ),
    )
    ly.add_argument(
        "raw", help="raw .lfp/.lfr, a packed .RAW with its .TXT, or a one-channel 16-bit .png/.tif"
    )
    ly.add_argument(
        "--white",
        required=True,
        help=(
            "white image of the same camera and zoom (.lfp/.lfr/.RAW+.TXT/.png/.tif), or a folder "
            "of them: the one at the raw's zoom and focus steps is used"
        ),
    )
    add_output(ly, "output .h5")
    ly.add_argument(
        "--views", type=int, help="views per axis (odd; default: what the micro-images hold)"
    )
    ly.add_argument(
        "--flip",
        action="store_true",
        help="reverse the view order (lenslet images are inverted against the aperture)",
    )
    ly.add_argument(
        "--black", type=float, help="black level (default: the metadata's, 0 for images)"
    )
    ly.add_argument(
        "--white-level",
        type=float,
        help="white level (default: the metadata's, the format's maximum for images)",
    )
    ly.add_argument(
        "--bayer",
        choices=["bggr", "rggb", "grbg", "gbrg", "none"],
        help="Bayer pattern (default: the metadata's, bggr for images)",
    )
    ly.add_argument(
        "--no-colour",
        action="store_true",
        help="keep the sensor's colours (default: the metadata's colour matrix and white balance)",
    )
    ly.add_argument(
        "--dark",
        help=(
            "dark frame of the same exposure (lens capped): subtracted from raw and white image, "
            "its hot pixels filled"
        ),
    )
    add_overwrite(ly)


def _add_raytrix(actions) -> None:
    rt = actions.add_parser(
        "raytrix",
        help="all-in-focus views of a focused plenoptic (2.0) raw",
        description=(
            "Render all-in-focus views of a Raytrix raw (8/16-bit PNG/TIFF, RGB or a Bayer "
            "mosaic) with its RayCalibData XML: the lens grid re-fitted on the raw, micro-image "
            "orientation and lens types decided from it, a patch size per micro-image from its "
            "neighbours, the lens types merged; the virtual-depth map is stored."
        ),
    )
    rt.add_argument("raw", help="raw image (.png/.tif, grey or RGB)")
    rt.add_argument(
        "--calib",
        required=True,
        help="calibration XML (diameter, rotation, offset, lens bases, lens types)",
    )
    add_output(rt, "output .h5")
    rt.add_argument("--views", type=int, default=3, help="views per axis (odd, default 3)")
    rt.add_argument(
        "--view-step-px",
        type=float,
        default=1.0,
        help="patch displacement between views in micro-image pixels (default 1)",
    )
    rt.add_argument(
        "--scale",
        type=float,
        default=3.0,
        help="raw pixels per output pixel (default 3: views a third of the raw's size)",
    )
    rt.add_argument(
        "--white",
        help=(
            "white image of the same camera and lens (devignetting; the lens grid is fitted on it)"
        ),
    )
    rt.add_argument(
        "--bayer",
        choices=["rggb", "bggr", "grbg", "gbrg", "none"],
        help="Bayer pattern of a one-channel mosaic raw (default: none, the raw is demosaiced)",
    )
    rt.add_argument(
        "--no-grid-fit",
        action="store_true",
        help="use the calibration's lens grid as it is (default: re-fit it on the raw)",
    )
    add_overwrite(rt)


def _add_simulate(actions) -> None:
    sim = actions.add_parser("simulate", help="render a synthetic capture with known truth")
    sim.add_argument("kind", choices=["gantry", "lytro", "raytrix"])
    sim.add_argument("scene", help="scene name or script")
    add_output(sim, "output folder")
    add_camera_render(sim, "960x1280")
    sim.add_argument(
        "--jitter-mm",
        type=float,
        default=0.0,
        help="gantry: standard deviation of the stage position error (mm)",
    )
    sim.add_argument(
        "--sensor",
        choices=["f01", "illum", "lab"],
        default="f01",
        help=(
            "lytro: 12-bit BGGR F01 .lfp, 10-bit GRBG Illum .lfr, or a lab camera's 16-bit RGGB PNG"
        ),
    )
    sim.add_argument(
        "--tiling",
        choices=["hex", "square"],
        default="hex",
        help="lytro: hexagonal or square lenslet array (default hex)",
    )
    sim.add_argument(
        "--dark",
        action="store_true",
        help="lytro: a dark frame too (black-level pattern and hot pixels in raw and white image)",
    )
    sim.add_argument(
        "--size", help="lytro: sensor HxW in px (default 480x480; the F01 is 3280x3280)"
    )
    sim.add_argument(
        "--pitch-px", type=float, default=10.0, help="lytro: lenslet pitch (default 10 px)"
    )
    sim.add_argument(
        "--rotation-deg",
        type=float,
        default=0.4,
        help="lytro: lenslet grid rotation (default 0.4 deg)",
    )
    sim.add_argument(
        "--diameter-px",
        type=float,
        default=16.0,
        help="raytrix: micro-lens diameter (default 16 px)",
    )
    add_overwrite(
        sim, "replace an existing output folder (one an earlier simulate of the same kind wrote)"
    )
    sim.set_defaults(baseline_mm=None, focus_m=None)
