"""``lfsynth estimate`` and ``lfsynth evaluate``."""
from __future__ import annotations

import json
import os

import numpy as np

from ..errors import InputError
from .common import EXIT_CHECK_FAILED, EXIT_OK, check_number, parse_range, progress


def _estimator_options(args) -> dict:
    options = {}
    if getattr(args, "range", None):
        options["disparity_range"] = parse_range(args.range, "--range")
    if getattr(args, "all_views", False):
        if args.method not in ("st",):
            raise InputError("--all-views", f"only the st method estimates all views, not {args.method}")
        options["all_views"] = True
    return options


def write_estimate(path: str, estimate, *, overwrite: bool = False, inputs=()) -> str:
    """Write an estimate by extension: .pfm (disparity), .png (colour-coded), .h5 (everything),
    under the output policy of :mod:`lfsynth.outputs` (an existing file only with ``overwrite``,
    never one of ``inputs``)."""
    from ..outputs import atomic_output

    ext = os.path.splitext(path)[1].lower()
    if ext not in (".pfm", ".png", ".h5"):
        raise InputError(path, "output must end in .pfm, .png or .h5")
    if ext != ".h5" and estimate.disparity.ndim != 2:
        raise InputError(path, "all-view estimates need an .h5 output")
    with atomic_output(path, overwrite=overwrite, inputs=inputs) as tmp:
        if ext == ".pfm":
            from ..interop.pfm import write_pfm

            write_pfm(tmp, estimate.disparity)
        elif ext == ".png":
            import cv2
            import matplotlib

            d = estimate.disparity
            finite = d[np.isfinite(d)]
            lo, hi = np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0)
            rgba = matplotlib.colormaps["viridis"](np.clip((np.nan_to_num(d, nan=lo) - lo) / max(hi - lo, 1e-9), 0, 1))
            ok, data = cv2.imencode(".png", cv2.cvtColor((rgba[..., :3] * 255).astype(np.uint8), cv2.COLOR_RGB2BGR))
            tmp.write_bytes(data.tobytes())
        else:
            import h5py

            with h5py.File(tmp, "w") as f:
                f["disparity"] = estimate.disparity
                f["confidence"] = estimate.confidence
                for k, layer in estimate.layers.items():
                    f[f"layers/{k}/disparity"] = layer
                    f[f"layers/{k}/valid"] = estimate.layer_valid[k]
                f.attrs["method"] = estimate.method
                f.attrs["options"] = json.dumps(estimate.options)
    return path


def cmd_estimate(args) -> int:
    from ..analysis.estimate import load
    from ..analysis.report import resolve_estimator
    from ..lightfield import LightField
    from ..outputs import check_output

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


def cmd_evaluate(args) -> int:
    from ..analysis.report import curve_figure, evaluate_scenes, regressions, resolve_estimator, scene_figure, write_report
    from ..outputs import atomic_output

    check_number("--tolerance", args.tolerance, minimum=0)
    chosen = [x for x in (args.method, args.estimator, args.predictions) if x]
    if len(chosen) != 1:
        raise InputError("evaluate", "give exactly one of --method, --estimator, --predictions")
    estimator, options = None, {}
    if args.predictions:
        if not os.path.exists(args.predictions):
            raise InputError(args.predictions, "predictions not found")
        name = f"predictions {args.predictions}"
    else:
        options = _estimator_options(args)
        name, estimator = resolve_estimator(args.method, args.estimator, tvl1=args.tvl1, **options)
    baseline = None
    if args.baseline:
        try:
            with open(args.baseline, encoding="utf-8") as f:
                baseline = json.load(f)
            baseline["scenes"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(args.baseline, f"not a metrics.json of lfsynth evaluate ({exc})") from None
    inputs = [*args.files, args.predictions, args.baseline]
    with atomic_output(args.output, overwrite=args.overwrite, kind="evaluate", inputs=[p for p in inputs if p]) as tmp:
        with progress(len(args.files), f"evaluate {name}", "scene") as step:
            def figure(scene, lf, estimate, scores):
                scene_figure(os.path.join(tmp, f"{scene}.png"), lf, estimate, scores)
                curve_figure(os.path.join(tmp, f"{scene}_badpix.png"), scores, f"{scene}: BadPix against threshold")
                step()

            report = evaluate_scenes(args.files, estimator, args.predictions, hci=args.hci, on_scene=figure)
        problems = regressions(report, baseline, args.tolerance) if baseline else []
        paths = write_report(tmp, report, name, problems, {**options, "tvl1": bool(args.tvl1), "hci": bool(args.hci)})
    paths = {k: os.path.join(args.output, os.path.basename(v)) for k, v in paths.items()}
    for scene, entry in report["scenes"].items():
        m = entry["metrics"]["layer0"]["all"]
        runtime = "runtime not given" if entry["seconds"] is None else f"{entry['seconds']:.2f} s"
        print(f"{scene:<24} MSE×100 {m['mse100']:8.3f}  BadPix0.07 {m['badpix_0.07']:6.2f}%  BadPix0.03 {m['badpix_0.03']:6.2f}%  ({runtime})")
    print(f"report: {paths['html']}")
    if problems:
        print(f"{len(problems)} check(s) regressed against the baseline ({'relative tolerance %g' % args.tolerance if args.tolerance is not None else 'per-metric tolerances'}):")
        for p in problems:
            print(f"  - {p}")
        return EXIT_CHECK_FAILED
    return EXIT_OK
