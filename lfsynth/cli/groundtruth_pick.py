"""``lfsynth groundtruth pick``: a template of suggested picks, or the check of filled ones."""

from __future__ import annotations

import os

import numpy as np

from lfsynth.cli.common import EXIT_OK, check_number
from lfsynth.cli.options import POSE_METHODS, add_output, sibling
from lfsynth.core.errors import InputError
from lfsynth.core.outputs import check_output


def cmd_pick(args) -> int:
    from lfsynth.core.lightfield import LightField
    from lfsynth.groundtruth.picks import read_picks
    from lfsynth.groundtruth.scans import load_scan

    overlay = sibling(args.output, "_overlay.png")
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
    bounds = scan.points.min(axis=0), scan.points.max(axis=0)
    filled = read_picks(args.output) if os.path.exists(args.output) else None
    if filled is not None and len(filled) == 0:
        raise InputError(
            args.output,
            "no row has all of x_px, y_px, X_m, Y_m, Z_m filled yet (delete the file for a new "
            "template)",
        )
    if filled is not None:
        return _check_filled_picks(args, filled, camera, view, scan, overlay)
    return _suggest_picks(args, view, scan, bounds, overlay)


def _check_filled_picks(args, filled, camera, view: np.ndarray, scan, overlay: str) -> int:
    """``groundtruth pick`` with filled picks: the pose from them, and an overlay of the picks,
    their reprojections and the projected scan."""
    from lfsynth.groundtruth.figures import picks_overlay
    from lfsynth.groundtruth.picks import check_picks
    from lfsynth.groundtruth.pose import estimate_pose, project

    check_picks(filled, camera.resolution)
    K = camera.K(*camera.center_view)
    pose = estimate_pose(filled, K, camera.resolution, args.method)
    reprojected = project(filled.points, pose.center_from_scan, K)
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
        project(sample, pose.center_from_scan, K),
        cam[:, 2],
    )
    for name, error, inlier in zip(filled.names, pose.residuals_px, pose.inliers):
        print(f"  {name:<10} {error:8.3f} px{'' if inlier else '  (outlier)'}")
    print(
        f"checked {len(filled)} picks: reprojection RMS {pose.rms_px:.3f} px over "
        f"{int(pose.inliers.sum())} inliers -> {overlay}"
    )
    return EXIT_OK


def _suggest_picks(args, view: np.ndarray, scan, bounds: tuple, overlay: str) -> int:
    """``groundtruth pick`` without filled picks: a template of suggested centre-view pixels
    (corners, sub-pixel) and its overlay."""
    import cv2

    from lfsynth.groundtruth.figures import picks_overlay
    from lfsynth.groundtruth.picks import write_picks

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
    lo, hi = bounds
    print(
        f"wrote a template of {len(corners)} suggested picks -> {args.output} (fill X_m,Y_m,Z_m "
        f"from the scan; scan {os.path.basename(scan.path)} spans {np.round(lo, 4).tolist()} .. "
        f"{np.round(hi, 4).tolist()} m), overlay -> {overlay}"
    )
    print("run the same command again to check the filled picks")
    return EXIT_OK


def add_pick_parser(actions) -> None:
    pick = actions.add_parser(
        "pick",
        help="write a picks template, or check filled picks",
        description=(
            "Without PICKS (or with an unfilled one): write a template of suggested centre-view "
            "pixels and an overlay image; fill in the scan coordinates. With filled picks: "
            "estimate the pose and draw picks, reprojections and the projected scan."
        ),
    )
    pick.add_argument("file", help="light field (.h5)")
    pick.add_argument("--scan", required=True, help="the scan the 3-D coordinates come from")
    add_output(pick, "picks .csv or .json")
    pick.add_argument(
        "--count", type=int, default=16, help="suggested picks in a new template (default 16)"
    )
    pick.add_argument("--method", choices=POSE_METHODS, default="pycolmap")
    pick.set_defaults(run=cmd_pick)
