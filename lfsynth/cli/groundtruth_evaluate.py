"""``lfsynth groundtruth evaluate``: ETH3D accuracy, completeness and F1 against registered GT."""

from __future__ import annotations

import os

import numpy as np

from lfsynth.cli.common import EXIT_OK
from lfsynth.cli.options import add_overwrite, add_units, sibling
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.outputs import atomic_output, check_output


def cmd_evaluate(args) -> int:
    import json

    from lfsynth.analysis.accuracy import read_truth
    from lfsynth.groundtruth.figures import evaluation_figure

    given = [name for name in ("depth", "disparity", "points") if getattr(args, name)]
    if len(given) != 1:
        raise InputError(args.file, "give exactly one of --depth, --disparity or --points")
    view = _view(args.view)
    tolerances = _tolerances(args.tolerances_mm)
    source = getattr(args, given[0])
    report_path = args.output or sibling(source, "_eval.json")
    figure = sibling(report_path, ".png")
    for out in (report_path, figure):
        check_output(out, inputs=[args.file, source], overwrite=args.overwrite)
    truth = read_truth(args.file, view)
    result = _evaluated(args, truth, source, tolerances)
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
        f"{given[0]} {source} against {args.file} (view {truth.view[0]},{truth.view[1]}; "
        f"{result['points']} points on {result['truth_points']} valid GT pixels):"
    )
    print("  tolerance (mm)  accuracy  completeness     F1")
    for row in result["tolerances"]:
        print(
            f"  {row['tolerance_m'] * 1e3:14g}  {row['accuracy']:8.3f}  "
            f"{row['completeness']:12.3f}  {row['f1']:5.3f}"
        )
    print(f"-> {report_path}, {figure}")
    return EXIT_OK


def _view(text: str | None) -> tuple[int, int] | None:
    """``--view V,H`` (None: not given)."""
    if not text:
        return None
    try:
        view = tuple(int(t) for t in text.split(","))
    except ValueError:
        view = ()
    if len(view) != 2:
        raise InputError("--view", f"{text!r}: expected V,H")
    return view


def _tolerances(text: str) -> tuple[float, ...]:
    """``--tolerances-mm`` as positive tolerances in metres."""
    try:
        tolerances = tuple(float(t) / 1000.0 for t in text.split(","))
    except ValueError:
        tolerances = ()
    if not tolerances or not all(np.isfinite(t) and t > 0 for t in tolerances):
        raise InputError(
            "--tolerances-mm",
            f"{text!r}: expected positive tolerances in mm, e.g. 1,2,5",
        )
    return tolerances


def _evaluated(args, truth, source: str, tolerances: tuple[float, ...]) -> dict:
    """The accuracy report of the reconstruction ``source`` (a point cloud, or a depth or
    disparity map of the view) against ``truth``."""
    from lfsynth.analysis.accuracy import evaluate_depth, evaluate_points
    from lfsynth.core.pfm import read_pfm

    if args.points:
        from lfsynth.groundtruth.scan_formats import load_scans

        points = np.concatenate([s.points for s in load_scans(args.points, units=args.units)])
        return evaluate_points(truth, points, tolerances)
    image = read_pfm(source)
    if image.ndim == 3:
        image = image[..., 0]
    if image.shape != truth.depth.shape:
        raise InputError(
            source, f"is {size_text(*image.shape)}, the view {size_text(*truth.depth.shape)}"
        )
    depth = image if args.depth else truth.camera.depth_from_disparity(image)
    return evaluate_depth(truth, depth, tolerances)


def add_evaluate_parser(actions) -> None:
    ev = actions.add_parser(
        "evaluate",
        help="accuracy, completeness and F1 of a depth map or point cloud against registered GT",
        description=(
            "ETH3D's accuracy (reconstruction points within a tolerance of the GT), completeness "
            "(GT points within it of the reconstruction) and F1 at several tolerances, against "
            "the registered ground truth of one view (its valid pixels); writes a JSON report and "
            "a figure."
        ),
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
    add_units(ev, "units of --points (default m)")
    ev.add_argument("--view", help="V,H (default the centre view)")
    ev.add_argument(
        "--tolerances-mm",
        default="1,2,5,10,20,50",
        help="tolerances in mm (default 1,2,5,10,20,50)",
    )
    ev.add_argument(
        "-o",
        "--output",
        help=(
            "report .json (default beside the reconstruction, _eval.json; the figure beside it as "
            ".png)"
        ),
    )
    add_overwrite(ev)
    ev.set_defaults(run=cmd_evaluate)
