"""Evaluation runs: estimate (or read predictions) per scene, score, compare with a baseline, and
write the report folder (metrics JSON, one figure per scene, summary table, HTML page)."""

from __future__ import annotations

import html
import json
import math
import os
import tempfile
import time
from collections.abc import Callable

import numpy as np

from lfsynth.analysis import keys as k
from lfsynth.analysis.accuracy import ViewTruth, evaluate_depth
from lfsynth.analysis.baseline import (
    gt_digest,
    regressions,  # noqa: F401  (the harness's check, long imported from here)
    with_baseline_info,
)
from lfsynth.analysis.estimate import Estimate, load
from lfsynth.analysis.estimators import ESTIMATORS
from lfsynth.analysis.metrics import evaluate
from lfsynth.analysis.report_figures import (  # noqa: F401  (long imported from here)
    curve_figure,
    curves_figure,
    regions_figure,
    scene_figure,
)
from lfsynth.analysis.report_tables import (
    LOCK,
    SUMMARY,
    comparison_tables,
    method_tables,
    write_tables,
)
from lfsynth.analysis.tvl1 import tv_l1
from lfsynth.analysis.user_estimator import import_estimator
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.core.paths import inside, plain_name
from lfsynth.core.pfm import read_pfm
from lfsynth.interop import detect_format, import_lightfield


def resolve_estimator(
    method: str | None = None, spec: str | None = None, tvl1: bool = False, **options
) -> tuple[str, Callable]:
    """``(name, f(views, camera) -> Estimate)`` from a built-in name or a ``module:function`` /
    ``path/to/file.py:function`` (:func:`lfsynth.analysis.user_estimator.import_estimator`)."""
    if spec:
        fn, name = import_estimator(spec), spec
    else:
        if method not in ESTIMATORS:
            raise InputError(str(method), f"unknown method; known: {', '.join(ESTIMATORS)}")
        fn, name = ESTIMATORS[method], method

    def run(views, camera):
        result = (
            fn(views, camera, **options)
            if not spec
            else _user_estimate(spec, fn, views, camera, options)
        )
        if not isinstance(result, Estimate):  # a plain disparity array
            d = np.asarray(result, np.float32)
            result = Estimate(d, np.ones_like(d), method=name)
        if tvl1:
            cv, ch = views.shape[0] // 2, views.shape[1] // 2
            image = views[cv, ch].astype(np.float32) / (255.0 if views.dtype == np.uint8 else 1.0)
            result.disparity = tv_l1(result.disparity, image, result.confidence)
            result.method += "+tvl1"
        return result

    return (name + ("+tvl1" if tvl1 else "")), run


def _user_estimate(spec: str, fn: Callable, views: np.ndarray, camera, options: dict):
    """What a ``module:function`` estimator returns, checked: an :class:`Estimate`, or a real
    disparity array of 2 (centre view) or 4 (every view) axes.

    Raises:
        InputError: naming ``spec``, when the estimator raises or returns anything else (its
            code is the user's, so its failure is reported as the input's, in one line).
    """
    try:
        result = fn(views, camera, **options)
    except Exception as exc:  # noqa: BLE001 - the user's code may raise anything
        text = str(exc).splitlines()[0][:160] if str(exc) else ""
        raise InputError(
            spec, f"the estimator raised {type(exc).__name__}{': ' + text if text else ''}"
        ) from None
    if isinstance(result, Estimate):
        return result
    array = (
        np.asarray(result)
        if isinstance(result, (np.ndarray, list, tuple)) or hasattr(result, "__array__")
        else None
    )  # torch, dask …
    if (
        array is None
        or array.ndim not in (2, 4)
        or not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer))
    ):
        kind = (
            type(result).__name__
            if array is None
            else f"an array of {array.ndim} axes of {array.dtype}"
        )
        raise InputError(
            spec,
            f"the estimator returned {kind}; an Estimate or a disparity array [Y, X] of floats "
            "expected",
        )
    return array


def read_prediction(path: str) -> np.ndarray:
    """A centre-view disparity from a PFM file."""
    return read_pfm(path)


def prediction_for(predictions: str, scene: str, gt_path: str) -> str:
    """The prediction file of a scene: ``predictions`` itself (a .pfm), or in the folder
    ``predictions`` the benchmark's ``disp_maps/<scene>.pfm`` or a plain ``<scene>.pfm``
    (``<scene>``: the file's scene name, else the GT file's stem)."""
    if predictions.lower().endswith(".pfm"):
        return predictions
    for name in (scene, os.path.splitext(os.path.basename(gt_path))[0]):
        for folder in (os.path.join(predictions, "disp_maps"), predictions):
            path = os.path.join(folder, f"{name}.pfm")
            if os.path.lexists(path):
                inside(
                    predictions, path, what="prediction"
                )  # a link out of the submission is refused
            if os.path.isfile(path):
                return path
    raise InputError(
        predictions, f"no prediction disp_maps/{scene}.pfm or {scene}.pfm for {gt_path}"
    )


def read_submission(predictions: str, scene: str, gt_path: str) -> tuple[Estimate, float | None]:
    """A scene's submitted estimate and its runtime (s; None when the submission gives none).

    The layout is the HCI benchmark's: ``disp_maps/<scene>.pfm`` (or ``<scene>.pfm``, or the
    single PFM ``predictions``), its layer 1 beside it as ``<scene>_layer1.pfm`` (NaN where the
    method found no second layer), and ``runtimes/<scene>.txt`` holding the method's runtime
    in seconds.

    Raises:
        InputError: a missing prediction, an unreadable PFM, or a runtime file that is not one
            non-negative number.
    """
    path = prediction_for(predictions, scene, gt_path)
    submission = os.path.dirname(path) if predictions.lower().endswith(".pfm") else predictions
    estimate = Estimate(read_prediction(path), None, method="predictions")
    layer1 = os.path.splitext(path)[0] + "_layer1.pfm"
    if os.path.lexists(layer1):
        inside(submission, layer1, what="prediction of layer 1")
    if os.path.isfile(layer1):
        second = read_prediction(layer1)
        estimate.layers[1] = second
        estimate.layer_valid[1] = np.isfinite(second)
    stem = os.path.splitext(os.path.basename(path))[0]
    root = (
        os.path.dirname(os.path.dirname(path))
        if os.path.basename(os.path.dirname(path)) == "disp_maps"
        else os.path.dirname(path)
    )
    runtime_path = os.path.join(root, "runtimes", f"{stem}.txt")
    if os.path.lexists(runtime_path):
        inside(submission, runtime_path, what="runtime file")
    if not os.path.isfile(runtime_path):
        return estimate, None
    try:
        with open(runtime_path, "rb") as f:
            text = f.read(256).decode("ascii").strip().splitlines()
        runtime = float(text[0])  # its first line, as the benchmark reads it
    except (OSError, UnicodeDecodeError, ValueError, IndexError):
        raise InputError(runtime_path, "not a runtime (one number of seconds)") from None
    if not (math.isfinite(runtime) and runtime >= 0):
        raise InputError(
            runtime_path, f"runtime {runtime}: expected a finite number of seconds >= 0"
        )
    return estimate, runtime


def evaluate_scenes(
    gt_paths: list[str],
    estimator=None,
    predictions: str | None = None,
    hci: bool = False,
    on_scene=None,
) -> dict:
    """``{"scenes": {name: {"file", "category", "gt_digest", "metrics", "seconds"}}}`` for every GT
    file or folder (a folder is imported first; ``name``: :func:`scene_name`, a second file of
    one name ``name (its folder)``; ``category``: the light field's, "" when it has none;
    ``gt_digest``: :func:`.baseline.gt_digest`; ``seconds``: the estimator's runtime, or the
    one a submission states, None when it states none); a capture with registered ground truth
    (``lfsynth groundtruth register``) also gets ``accuracy_completeness``: ETH3D's accuracy,
    completeness and F1 of the estimate's centre-view depth against the registered scan
    (:func:`eth3d_scores`)."""
    out = {"scenes": {}, "hci_mode": hci}
    for path in gt_paths:
        with (
            tempfile.TemporaryDirectory(prefix="lfsynth-evaluate-") as tmp,
            LightField(_as_lightfield(path, tmp)) as lf,
        ):
            if "disparity" not in lf.gt_names():
                raise InputError(path, "has no ground-truth disparity to score against")
            scene = plain_name(scene_name(path), path, "scene name")  # as the file is named
            # the scene name the file states: a submission's file name, so a plain name too
            stated = plain_name(lf.scene, path, "scene name") if lf.scene else scene
            name = (
                scene
                if scene not in out["scenes"]
                else f"{scene} ({os.path.basename(os.path.dirname(os.path.abspath(path)))})"
            )  # two files of one name in different folders
            if predictions is not None:  # the runtime the submission states, not the reading
                estimate, seconds = read_submission(predictions, stated, path)
            else:
                views, camera = load(lf)
                t = time.perf_counter()
                estimate = estimator(views, camera)
                seconds = time.perf_counter() - t
            try:
                scores = evaluate(lf, estimate, hci=hci, runtime=seconds)
            except ValueError as exc:
                raise InputError(path, str(exc)) from None
            out["scenes"][name] = {
                "file": os.path.abspath(path),
                "category": lf.category or "",
                "gt_digest": gt_digest(lf),
                "metrics": scores,
                "seconds": None if seconds is None else round(seconds, 3),
            }
            if "groundtruth" in (lf.meta("provenance") or {}):
                out["scenes"][name]["accuracy_completeness"] = eth3d_scores(lf, estimate)
            if on_scene is not None:
                on_scene(name, lf, estimate, scores)
    return out


def scene_name(path: str) -> str:
    """A scene's name in a report: its file's name without ``.h5``, or its folder's name."""
    base = os.path.basename(os.path.normpath(path))
    return base[:-3] if base.lower().endswith(".h5") and not os.path.isdir(path) else base


def _as_lightfield(path: str, tmp: str) -> str:
    """``path`` itself for a file (an lfsynth light field); a folder (an HCI 2016 scene with its
    high-resolution GT and masks, a Stanford folder …) imported into ``tmp`` first."""
    if not os.path.isdir(path):
        return path
    return import_lightfield(path, os.path.join(tmp, "scene.h5"), fmt=detect_format(path))


def eth3d_scores(lf, estimate: Estimate) -> dict:
    """ETH3D accuracy, completeness and F1 at the default tolerances
    (:mod:`lfsynth.analysis.accuracy`) of the estimate's centre-view disparity, as depth,
    against the light field's (registered) centre-view depth and validity."""
    camera = lf.camera
    cv, ch = camera.center_view
    disparity = estimate.disparity if estimate.disparity.ndim == 2 else estimate.disparity[cv, ch]
    truth = ViewTruth.of(lf, (cv, ch))
    result = evaluate_depth(truth, camera.depth_from_disparity(disparity))
    result.pop("error_m")
    return result


def _table(rows: dict[str, dict], keys) -> tuple[str, list[str]]:
    """An HTML table and its Markdown lines: one row per name, one column per metric key."""
    head = "".join(f"<th>{html.escape(k)}</th>" for k in ("", *keys))
    cell = lambda v: f"{v:.3f}" if isinstance(v, float) else ("–" if v is None else str(v))  # noqa: E731
    body = "".join(
        "<tr><td>"
        + html.escape(name)
        + "</td>"
        + "".join(f"<td>{html.escape(cell(m.get(k)))}</td>" for k in keys)
        + "</tr>"
        for name, m in rows.items()
    )
    markdown = ["| | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
    markdown += [
        "| " + name + " | " + " | ".join(cell(m.get(k)) for k in keys) + " |"
        for name, m in rows.items()
    ]
    return f"<table class='sortable'><tr>{head}</tr>{body}</table>", markdown


def _benchmark_table(scores: dict) -> tuple[str, list[str]]:
    """The benchmark block's table (:func:`.benchmark.scores`): one row per metric id with its
    value and the resolution it was scored at."""
    where = scores.get("resolution", {})
    rows = {
        key: {"value": value, "resolution": where.get(key, "")}
        for key, value in scores.items()
        if key != "resolution"
    }
    return _table(rows, ("value", "resolution"))


#: The page's script: click a column header to sort its table; after loading, mark figures
#: that failed and record ``loaded/total`` in ``body[data-figures]``.
_PAGE_SCRIPT = (
    "document.querySelectorAll('table.sortable').forEach(t=>t.querySelectorAll('th').forEach((th,i)=>th.onclick=()=>{"
    "const rows=[...t.rows].slice(1),up=th.dataset.up!=='1';th.dataset.up=up?'1':'0';"
    "const v=r=>{const x=parseFloat(r.cells[i].textContent);return "
    "isNaN(x)?r.cells[i].textContent:x};"
    "rows.sort((a,b)=>(v(a)>v(b)?1:v(a)<v(b)?-1:0)*(up?1:-1)).forEach(r=>t.appendChild(r))}));"
    "window.addEventListener('load',()=>{const imgs=[...document.images];let ok=0;"
    "imgs.forEach(im=>{if(im.complete&&im.naturalWidth>0){ok++}else{im.classList.add('missing');"
    "im.insertAdjacentText('afterend',' missing figure: '+im.getAttribute('src'))}});"
    "document.body.dataset.figures=ok+'/'+imgs.length});"
)
#: columns of the per-material and layer-1 tables
_GENERAL = (k.PIXELS, k.MSE100, k.badpix_key(0.07), k.badpix_key(0.03), k.Q25)
DETAIL = (*_GENERAL, k.INVALID_PCT)
LAYER1 = (*_GENERAL, k.FOUND_PCT)


def write_report(
    out_dir: str,
    report: dict,
    method: str,
    problems: list[str] | None = None,
    options: dict | None = None,
) -> dict[str, str]:
    """metrics.json (which serves as a baseline: :func:`.baseline.with_baseline_info`, the
    estimator's ``options``), summary.md and index.html in ``out_dir`` (figures already there:
    ``<scene>.png`` from :func:`scene_figure`, ``<scene>_badpix.png`` from
    :func:`curve_figure`); their paths. The page's tables sort by a click on a column, and a
    figure that does not load is marked on the page (``data-figures`` on its body says how many
    of how many loaded)."""
    os.makedirs(out_dir, exist_ok=True)
    report = {
        **with_baseline_info(report, method, options),
        "method": method,
        "regressions": problems or [],
    }
    paths = {
        "metrics": os.path.join(out_dir, "metrics.json"),
        "summary": os.path.join(out_dir, "summary.md"),
        "html": os.path.join(out_dir, "index.html"),
    }
    with open(paths["metrics"], "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1, sort_keys=True, default=float)
    table, lines, files = write_tables(out_dir, method_tables(report))
    paths.update({f"table {name}": path for name, path in files.items()})
    sections = []
    for scene, entry in report["scenes"].items():
        part, md = _scene_section(out_dir, scene, entry["metrics"])
        sections.append(part)
        lines += md
    eth3d, md = _eth3d_section(report)
    lines += md
    with open(paths["summary"], "w", encoding="utf-8") as f:
        f.write(f"# {method}\n\n" + "\n".join(lines) + "\n")
    regress = "".join(f"<li>{html.escape(p)}</li>" for p in problems or [])
    body = (
        f"<h1>{html.escape(method)}</h1><h2>Tables</h2>{table}{eth3d}"
        + (f"<h2>Regressions</h2><ul>{regress}</ul>" if problems else "")
        + "".join(sections)
    )
    with open(paths["html"], "w", encoding="utf-8") as f:
        f.write(_page(f"lfsynth evaluate: {html.escape(method)}", body))
    return paths


def _page(title: str, body: str) -> str:
    """A report page: ``title`` and ``body`` (HTML, escaped already), the style and the script."""
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{title}</title>"
        "<style>body{font-family:sans-serif}td,th{padding:2px 8px;text-align:right}"
        "th{cursor:pointer}"
        "img.missing{outline:3px solid red;min-height:2em}</style></head><body>"
        + body
        + f"<script>{_PAGE_SCRIPT}</script></body></html>"
    )


def _scene_section(out_dir: str, scene: str, scores: dict) -> tuple[str, list[str]]:
    """One scene's part of the page (its figures and tables) and of summary.md."""
    part = [f"<h2>{html.escape(scene)}</h2>"]
    lines = ["", f"## {scene}"]
    for stem in (scene, f"{scene}_badpix", f"{scene}_regions"):
        if os.path.exists(os.path.join(out_dir, f"{stem}.png")):
            part.append(
                f'<img src="{html.escape(stem)}.png" alt="{html.escape(stem)}" '
                'style="max-width:100%">'
            )
    if scores.get("benchmark"):
        html_table, md = _benchmark_table(scores["benchmark"])
        part += ["<h3>HCI benchmark protocol (the toolkit's metric ids)</h3>", html_table]
        lines += ["", "HCI benchmark protocol:", "", *md]
    if scores["layer0"].get("by_material"):
        html_table, md = _table(scores["layer0"]["by_material"], DETAIL)
        part += ["<h3>by material (layer 0)</h3>", html_table]
        lines += ["", "By material (layer 0):", "", *md]
    if "layer1" in scores:
        html_table, md = _table({"all pixels": scores["layer1"]["all"]}, LAYER1)
        part += ["<h3>layer 1 (what mirrors and glass show)</h3>", html_table]
        lines += ["", "Layer 1:", "", *md]
    if scores.get(k.LAYER_LOCK, {}).get("all", {}).get(k.PIXELS):
        html_table, md = _table(scores[k.LAYER_LOCK], LOCK)
        threshold = scores[k.LAYER_LOCK]["all"]["threshold_px"]
        title = f"layer lock of the estimate on mirrors and glass (within {threshold:g} px)"
        part += [f"<h3>{html.escape(title)}</h3>", html_table]
        lines += ["", f"Layer lock (mirror and glass pixels, within {threshold:g} px):", "", *md]
    return "".join(part), lines


def _eth3d_section(report: dict) -> tuple[str, list[str]]:
    """The table of ETH3D F1 / accuracy / completeness of the scenes with registered scans, for
    the page and summary.md; empty when no scene has them."""
    registered = {
        s: e["accuracy_completeness"]
        for s, e in report["scenes"].items()
        if "accuracy_completeness" in e
    }
    if not registered:
        return "", []
    tolerances = [r["tolerance_m"] for r in next(iter(registered.values()))["tolerances"]]
    head = "".join(f"<th>F1 / acc / comp @ {t * 1e3:g} mm</th>" for t in tolerances)
    rows_html = "".join(
        f"<tr><td>{html.escape(s)}</td>"
        + "".join(
            f"<td>{r['f1']:.3f} / {r['accuracy']:.3f} / {r['completeness']:.3f}</td>"
            for r in e["tolerances"]
        )
        + "</tr>"
        for s, e in registered.items()
    )
    eth3d = (
        "<h2>Against the registered scans: F1 / accuracy / completeness (ETH3D)</h2>"
        f"<table><tr><th>scene</th>{head}</tr>{rows_html}</table>"
    )
    lines = ["", "## Against the registered scans (ETH3D F1 / accuracy / completeness)", ""]
    lines += [
        f"- {s}: "
        + ", ".join(
            f"{r['tolerance_m'] * 1e3:g} mm "
            f"{r['f1']:.3f} / {r['accuracy']:.3f} / {r['completeness']:.3f}"
            for r in e["tolerances"]
        )
        for s, e in registered.items()
    ]
    return eth3d, lines


def write_comparison(out_dir: str, reports: dict[str, tuple[dict, str]]) -> dict[str, str]:
    """The page comparing several methods, each already reported in its own folder
    (``reports``: method name -> (its report, its index.html relative to ``out_dir``)):
    ``summary.md`` and ``index.html`` with, per scene, one row per method (the summary metrics
    and runtime, sortable) and every method's BadPix curve on one figure
    (``<scene>_badpix_methods.png``); their paths."""
    paths = {
        "summary": os.path.join(out_dir, "summary.md"),
        "html": os.path.join(out_dir, "index.html"),
    }
    scenes = list(
        dict.fromkeys(scene for report, _ in reports.values() for scene in report["scenes"])
    )
    links = "".join(
        f'<li><a href="{html.escape(link)}">{html.escape(name)}</a></li>'
        for name, (_, link) in reports.items()
    )
    tables, table_lines, files = write_tables(
        out_dir, comparison_tables({name: r for name, (r, _) in reports.items()})
    )
    paths.update({f"table {name}": path for name, path in files.items()})
    sections, lines = (
        [],
        [f"# {len(reports)} methods compared", ""]
        + [f"- {name}: {link}" for name, (_, link) in reports.items()]
        + table_lines,
    )
    for scene in scenes:
        rows = {
            name: {
                **r["scenes"][scene]["metrics"]["layer0"]["all"],
                "seconds": r["scenes"][scene]["seconds"],
            }
            for name, (r, _) in reports.items()
            if scene in r["scenes"]
        }
        table, md = _table(rows, (*SUMMARY, "seconds"))
        curves_figure(
            os.path.join(out_dir, f"{scene}_badpix_methods.png"),
            [(name, m[k.BADPIX_CURVE], "-") for name, m in rows.items()],
            f"{scene}: BadPix against threshold",
        )
        sections.append(
            f"<h2>{html.escape(scene)}</h2>{table}"
            f'<img src="{html.escape(scene)}_badpix_methods.png" '
            f'alt="{html.escape(scene)} curves">'
        )
        lines += ["", f"## {scene}", "", *md]
    with open(paths["summary"], "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
    body = (
        f"<h1>{len(reports)} methods compared</h1><ul>{links}</ul><h2>Tables</h2>{tables}"
        "<h2>Per scene</h2>" + "".join(sections)
    )
    with open(paths["html"], "w", encoding="utf-8") as f:
        f.write(_page("lfsynth evaluate: methods compared", body))
    return paths


#: Deprecated alias (lfsynth 0.1): :func:`eth3d_scores` (not the metric,
#: :func:`lfsynth.analysis.accuracy.accuracy_completeness`).
accuracy_completeness = eth3d_scores
