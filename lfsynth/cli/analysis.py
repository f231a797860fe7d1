"""``lfsynth estimate`` and ``lfsynth evaluate``."""

from __future__ import annotations

import json
import os
import re

import numpy as np

from lfsynth.analysis.baseline import read_baseline
from lfsynth.analysis.estimate import load
from lfsynth.analysis.estimators import TAKES_RANGE, Method, estimator_names
from lfsynth.analysis.report import (
    curve_figure,
    evaluate_scenes,
    regions_figure,
    regressions,
    resolve_estimator,
    scene_figure,
    write_comparison,
    write_report,
)
from lfsynth.cli.common import EXIT_CHECK_FAILED, EXIT_OK, check_number, parse_range, progress
from lfsynth.core.errors import InputError
from lfsynth.core.h5write import h5_output
from lfsynth.core.lightfield import LightField
from lfsynth.core.outputs import atomic_output, check_output
from lfsynth.core.pfm import write_pfm
from lfsynth.interop import detect_format


def _estimator_options(args, method: str | None = None) -> dict:
    """The estimator options the flags give (``method``: the one they apply to, default
    ``args.method``)."""
    method = args.method if method is None else method
    options = {}
    if getattr(args, "range", None):
        disparity_range = parse_range(args.range, "--range")  # checked whichever method takes it
        if method in (*TAKES_RANGE, ""):  # "": a module:function estimator
            options["disparity_range"] = disparity_range
    if getattr(args, "all_views", False):
        if method != Method.ST:
            raise InputError("--all-views", f"only the st method estimates all views, not {method}")
        options["all_views"] = True
    return options


def write_estimate(path: str, estimate, *, overwrite: bool = False, inputs=()) -> str:
    """Write an estimate by extension: .pfm (disparity), .png (colour-coded), .h5 (everything),
    under the output policy of :mod:`lfsynth.core.outputs` (an existing file only with
    ``overwrite``, never one of ``inputs``)."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".pfm", ".png", ".h5"):
        raise InputError(path, "output must end in .pfm, .png or .h5")
    if ext != ".h5" and estimate.disparity.ndim != 2:
        raise InputError(path, "all-view estimates need an .h5 output")
    with atomic_output(path, overwrite=overwrite, inputs=inputs) as tmp:
        if ext == ".pfm":
            write_pfm(tmp, estimate.disparity)
        elif ext == ".png":
            import cv2
            import matplotlib

            d = estimate.disparity
            finite = d[np.isfinite(d)]
            lo, hi = np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0)
            rgba = matplotlib.colormaps["viridis"](
                np.clip((np.nan_to_num(d, nan=lo) - lo) / max(hi - lo, 1e-9), 0, 1)
            )
            ok, data = cv2.imencode(
                ".png", cv2.cvtColor((rgba[..., :3] * 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
            )
            tmp.write_bytes(data.tobytes())
        else:
            with h5_output(tmp) as f:
                f["disparity"] = estimate.disparity
                f["confidence"] = estimate.confidence
                for k, layer in estimate.layers.items():
                    f[f"layers/{k}/disparity"] = layer
                    f[f"layers/{k}/valid"] = estimate.layer_valid[k]
                f.attrs["method"] = estimate.method
                f.attrs["options"] = json.dumps(estimate.options)
    return path


def cmd_estimate(args) -> int:
    ext = os.path.splitext(args.output)[1].lower()
    if ext not in (".pfm", ".png", ".h5"):
        raise InputError(args.output, "output must end in .pfm, .png or .h5")
    check_output(args.output, inputs=[args.file], overwrite=args.overwrite)
    name, run = resolve_estimator(args.method, tvl1=args.tvl1, **_estimator_options(args))
    with LightField(args.file) as lf:
        views, camera = load(lf)
    estimate = run(views, camera)
    write_estimate(args.output, estimate, overwrite=args.overwrite, inputs=[args.file])
    d = estimate.disparity
    print(f"{name}: disparity {np.nanmin(d):.3f} .. {np.nanmax(d):.3f} px -> {args.output}")
    return EXIT_OK


def scene_inputs(paths: list[str]) -> list[str]:
    """The scenes ``evaluate`` is given: each file or scene folder as it is; a folder that is not a
    scene (no format :func:`lfsynth.interop.detect_format` knows) stands for the scenes in it, its
    ``.h5`` light fields and scene folders, and those of its folders that are not scenes (a
    dataset folder, an HCI category folder, an HCI export with its split folders), in name
    order. Anything else in such a folder (a manifest, previews) is passed over.

    Raises:
        InputError: a link in such a folder (links are not followed), or a folder with no
            scene in it.
    """
    out = []
    for path in paths:
        out += [path] if _is_scene(path) else _scenes_in(path, depth=2)
    return out


def _is_scene(path: str) -> bool:
    if not os.path.isdir(path):
        return True
    try:
        detect_format(path)
    except InputError:
        return False
    return True


def _scenes_in(folder: str, depth: int) -> list[str]:
    found = []
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name)
        if os.path.islink(path):
            raise InputError(path, "is a link in a folder of scenes (links are not followed)")
        if os.path.isdir(path):
            if _is_scene(path):
                found.append(path)
            elif depth > 1:
                found += _scenes_in(path, depth - 1) if _holds_scenes(path) else []
        elif name.lower().endswith(".h5"):
            found.append(path)
    if not found and depth == 2:
        raise InputError(
            folder,
            "holds no scene (.h5 light fields or scene folders, such as HCI 2016 folders with "
            "parameters.cfg)",
        )
    return found


def _holds_scenes(folder: str) -> bool:
    """Whether a folder directly holds a light field or a scene folder."""
    for name in os.listdir(folder):
        path = os.path.join(folder, name)
        if os.path.islink(path):
            continue
        if (os.path.isdir(path) and _is_scene(path)) or name.lower().endswith(".h5"):
            return True
    return False


def cmd_evaluate(args) -> int:
    check_number("--tolerance", args.tolerance, minimum=0)
    args.files = scene_inputs(args.files)
    runs = _evaluation_runs(args)
    baseline = None
    if args.baseline:
        if len(runs) > 1:
            raise InputError(args.baseline, "--baseline checks one method; give one")
        baseline = read_baseline(args.baseline)
    inputs = [*args.files, *(p for _, _, p, _ in runs if p), args.baseline]
    problems, reports = [], {}
    with atomic_output(
        args.output, overwrite=args.overwrite, kind="evaluate", inputs=[p for p in inputs if p]
    ) as tmp:
        for name, estimator, predictions, options in runs:
            folder = tmp if len(runs) == 1 else os.path.join(tmp, _slug(name))
            os.makedirs(folder, exist_ok=True)
            with progress(len(args.files), f"evaluate {name}", "scene") as step:

                def figure(scene, lf, estimate, scores, folder=folder):
                    scene_figure(os.path.join(folder, f"{scene}.png"), lf, estimate, scores)
                    curve_figure(
                        os.path.join(folder, f"{scene}_badpix.png"),
                        scores,
                        f"{scene}: BadPix against threshold",
                    )
                    regions_figure(os.path.join(folder, f"{scene}_regions.png"), lf)
                    step()

                report = evaluate_scenes(
                    args.files, estimator, predictions, hci=args.hci, on_scene=figure
                )
            problems = regressions(report, baseline, args.tolerance) if baseline else []
            paths = write_report(
                folder,
                report,
                name,
                problems,
                {**options, "tvl1": bool(args.tvl1), "hci": bool(args.hci)},
            )
            reports[name] = (report, os.path.relpath(paths["html"], tmp))
        if len(runs) > 1:
            paths = write_comparison(tmp, reports)
    paths = {k: os.path.join(args.output, os.path.relpath(v, tmp)) for k, v in paths.items()}
    _print_scores(reports)
    print(f"report: {paths['html']}")
    if problems:
        print(
            f"{len(problems)} check(s) regressed against the baseline "
            f"({_tolerance_text(args.tolerance)}):"
        )
        for p in problems:
            print(f"  - {p}")
        return EXIT_CHECK_FAILED
    return EXIT_OK


def _evaluation_runs(args) -> list[tuple]:
    """``(name, estimator, predictions, options)`` of every method ``evaluate`` is given, in the
    order given (built-in methods, then ``module:function`` estimators, then predictions)."""
    methods = (
        [("method", m) for m in args.method or []]
        + [("estimator", e) for e in args.estimator or []]
        + [("predictions", p) for p in args.predictions or []]
    )
    if not methods:
        raise InputError(
            "evaluate",
            "give one of --method, --estimator, --predictions (or several, to compare them)",
        )
    runs = []  # (name, estimator, predictions, options)
    for kind, value in methods:
        if kind == "predictions":
            if not os.path.exists(value):
                raise InputError(value, "predictions not found")
            runs.append((f"predictions {value}", None, value, {}))
        else:
            options = _estimator_options(args, value if kind == "method" else "")
            name, estimator = resolve_estimator(
                value if kind == "method" else None,
                value if kind == "estimator" else None,
                tvl1=args.tvl1,
                **options,
            )
            runs.append((name, estimator, None, options))
    if len({name for name, *_ in runs}) != len(runs):
        raise InputError("evaluate", "the same method is given twice")
    return runs


def _print_scores(reports: dict) -> None:
    """One line per scene (and the method's name first when several are compared)."""
    for name, (report, _) in reports.items():
        if len(reports) > 1:
            print(name)
        for scene, entry in report["scenes"].items():
            m = entry["metrics"]["layer0"]["all"]
            runtime = (
                "runtime not given" if entry["seconds"] is None else f"{entry['seconds']:.2f} s"
            )
            print(
                f"{scene:<24} MSE×100 {m['mse100']:8.3f}  BadPix0.07 {m['badpix_0.07']:6.2f}%  "
                f"BadPix0.03 {m['badpix_0.03']:6.2f}%  ({runtime})"
            )


def _tolerance_text(tolerance: float | None) -> str:
    """How the regression check tolerated: ``relative tolerance 0.05`` or per metric."""
    return f"relative tolerance {tolerance:g}" if tolerance is not None else "per-metric tolerances"


def _slug(name: str) -> str:
    """A folder name for a method's report: its name with every run of other characters than
    letters, digits, ``.``, ``+`` and ``-`` as one ``_``."""
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", name).strip("_") or "method"


# ----- parsers -------------------------------------------------------------------------------
def add_estimate_parser(sub) -> None:
    """The ``estimate`` command's parser."""
    p = sub.add_parser(
        "estimate",
        help="estimate disparity with a built-in method",
        description="Estimate the centre view's disparity (all views with --all-views for st) and "
        "write it as .pfm, .png (colour-coded) or .h5 (with confidence and layer 1).",
    )
    p.add_argument("file", help="lfsynth HDF5 file")
    p.add_argument(
        "--method",
        choices=estimator_names(),
        default=Method.ST.value,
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


def add_evaluate_parser(sub) -> None:
    """The ``evaluate`` command's parser."""
    p = sub.add_parser(
        "evaluate",
        help="score an estimator against GT, with regression checks",
        description="Score an estimator (built-in, module:function, or a folder of <scene>.pfm "
        "predictions) on GT light fields; write metrics.json, figures per scene, "
        "summary.md and index.html. Several methods (repeat the options) get a folder "
        "each and a comparison page. With --baseline, exit 1 and list every "
        "regression.",
    )
    p.add_argument(
        "files",
        nargs="+",
        help="GT light fields (.h5), or folders of another format (an HCI 2016 scene with its "
        "gt_disp_highres.pfm and mask_*.png is scored by the benchmark's protocol), imported "
        "first; a folder of such scenes (a dataset, an HCI category folder) stands for them all",
    )
    p.add_argument(
        "--method",
        choices=estimator_names(),
        action="append",
        help="a built-in estimator (repeat to compare several)",
    )
    p.add_argument(
        "--estimator",
        action="append",
        help="module:function (the current folder on the import path) or path/to/file.py:function, "
        "called as function(views, camera, disparity_range=(MIN, MAX) with --range) and "
        "returning an Estimate or a disparity array (repeatable)",
    )
    p.add_argument(
        "--predictions",
        action="append",
        help="a .pfm or a submission folder (disp_maps/, runtimes/; repeatable)",
    )
    p.add_argument("--tvl1", action="store_true")
    p.add_argument(
        "--range",
        help="disparity search range MIN:MAX for st-refocus, stereo and --estimator functions "
        "(their keyword disparity_range=(MIN, MAX))",
    )
    p.add_argument("--baseline", help="metrics.json of an earlier run to compare with")
    p.add_argument(
        "--tolerance",
        type=float,
        default=None,
        help="relative worsening allowed for every metric (default: each metric's own tolerance, "
        "docs/estimators.md)",
    )
    p.add_argument(
        "--hci",
        action="store_true",
        help="score as the HCI toolkit's code does: its masks, NaN and inf as its arithmetic "
        "leaves them, negative depths beyond infinity (docs/estimators.md)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing report folder (one lfsynth evaluate wrote)",
    )
    p.add_argument("-o", "--output", required=True, help="report folder")
    p.set_defaults(run=cmd_evaluate, all_views=False)
