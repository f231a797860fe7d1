"""Estimator figures: time of each estimator for the centre view of a 9x9x512² light field (and
all 81 views for the structure tensor), and an accuracy table (MSE×100, BadPix 0.07) of every
estimator on the scene library, rendered at 9x9 views (``--size``, ``--spp``) and cached, and a
layer-1 table of the ``double`` estimator on the scenes whose ground truth has a layer 1.

Run: ``.venv/bin/python benchmarks/analysis.py [--size 256]
[--spp 16 | --noise-target 0.5 [--max-spp N]] [--denoise] [--write-docs]``; ``--protocol`` times
instead the whole evaluation (the benchmark protocol against 10× GT and region masks included)
of 12 library scenes × 3 methods; ``--write-docs`` rewrites docs/estimators.md with the table.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import lfsynth
from lfsynth.analysis import ESTIMATORS, evaluate, load, tv_l1
from lfsynth.analysis.metrics import border_mask, metrics
from lfsynth.core import regions
from lfsynth.interop import import_lightfield
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene, scene_index

ROOT = Path(__file__).resolve().parents[1]
BACKGAMMON = ROOT.parent / "shared" / "data" / "hci" / "backgammon"
METHODS = ("st", "st-refocus", "double", "stereo")
DOUBLE_SETTINGS = ({}, {"max_null": 0.2})


def timing_lightfield(tmp: str) -> str:
    """A 9x9x512² light field: the HCI backgammon scene when present, else the default scene at
    4 spp."""
    out = os.path.join(tmp, "timing.h5")
    if (BACKGAMMON / "parameters.cfg").is_file():
        import_lightfield(str(BACKGAMMON), out, "hci2016")
        return out
    render_cached("default", out, 512, RenderSettings(spp=4, linear="none"))
    return out


def render_cached(name: str, path: str, size: int, settings: RenderSettings) -> None:
    """Render library scene ``name`` (its camera at ``size`` x ``size`` px) into ``path`` unless
    that file exists."""
    if not os.path.exists(path):
        scene = build_scene(name)
        render_lightfield(scene, path, settings, scene.camera.replace(resolution=(size, size)))


def library_names() -> list[str]:
    """The scene library's scenes, the random one aside."""
    return [n for n in scene_index() if n != "random_objects"]


def search_range(d: np.ndarray) -> tuple[float, float, tuple]:
    """``(lo, hi, span)``: the GT disparity's range [px] and the range an estimator searches,
    widened to whole pixels and one more on each side."""
    lo, hi = float(np.nanmin(d)), float(np.nanmax(d))
    return lo, hi, (np.floor(lo) - 1, np.ceil(hi) + 1)


def timings(path: str) -> None:
    with lfsynth.open(path) as lf:
        views, camera = load(lf)
        scene = lf.scene
    print(
        f"timings on {scene} "
        f"({views.shape[0]}x{views.shape[1]}x{views.shape[2]}x{views.shape[3]}), {os.cpu_count()} "
        "cores:"
    )
    for name in METHODS:
        fn = ESTIMATORS[name]
        fn(views[:, :, :64, :64], camera)  # warm-up
        t = time.perf_counter()
        est = fn(views, camera)
        print(f"  {name:<11} centre view {time.perf_counter() - t:6.2f} s")
    t = time.perf_counter()
    tv_l1(est.disparity, views[4, 4], est.confidence)
    print(f"  tv-l1       post-step   {time.perf_counter() - t:6.2f} s (300 iterations)")
    t = time.perf_counter()
    ESTIMATORS["st"](views, camera, all_views=True)
    print(f"  st          all 81 views {time.perf_counter() - t:5.2f} s")


def layer1_cells(lf, views, camera) -> tuple | None:
    """Layer-1 figures of one file: (share of the image with a GT layer 1 [%], share of it where
    the vertical slope differs from the horizontal by > 0.07 px [%], and per ``double`` setting
    (found [%], median |error| [px], BadPix 0.07 on the found pixels)); None without a GT layer 1.
    The median, not the MSE: where the two patterns' slopes are nearly equal, the estimator's
    second root is unbounded and a few pixels would decide an MSE."""
    if 1 not in lf.layers:
        return None
    gt1 = lf.gt("disparity", layer=1)
    mask = border_mask(gt1.shape) & lf.gt("valid", layer=1) & np.isfinite(gt1)
    if not mask.any():
        return None
    astigmatic = float("nan")
    if "disparity_vertical" in lf.gt_names(layer=1):
        vertical = lf.gt("disparity_vertical", layer=1)
        both = mask & np.isfinite(vertical)
        astigmatic = (
            float(100.0 * np.mean(np.abs(vertical[both] - gt1[both]) > 0.07)) if both.any() else 0.0
        )
    cells = []
    for options in DOUBLE_SETTINGS:
        est = ESTIMATORS["double"](views, camera, **options)
        found = mask & est.layer_valid[1]
        error = np.abs(est.layers[1][found].astype(np.float64) - gt1[found])
        badpix = metrics(est.layers[1], gt1, found)["badpix_0.07"]
        cells.append(
            (
                float(100.0 * found.sum() / mask.sum()),
                float(np.median(error)) if error.size else float("nan"),
                badpix,
            )
        )
    return float(100.0 * mask.mean()), astigmatic, cells


def library_settings(args) -> tuple[RenderSettings, str]:
    """The library's render settings from the options (a named ``--quality``, or ``--spp``,
    ``--noise-target``, ``--max-spp``, ``--denoise``), and their cache label."""
    if args.quality:
        settings = RenderSettings.at_quality(args.quality, linear="none")
    else:
        settings = RenderSettings(
            spp=args.spp,
            noise_target=args.noise_target,
            max_spp=args.max_spp,
            denoise=args.denoise,
            linear="none",
        )
    label = (
        f"{settings.spp}"
        if settings.noise_target is None
        else f"{settings.spp}-to-{settings.noise_target:g}dn-max{settings.max_spp}"
    ) + ("_denoised" if settings.denoise else "")
    return settings, label


def accuracy(
    size: int, settings: RenderSettings, label: str, cache: str
) -> tuple[list[tuple], list[tuple]]:
    os.makedirs(cache, exist_ok=True)
    rows, layer1_rows = [], []
    for name in library_names():
        path = os.path.join(cache, f"{name}_{size}_{label}.h5")
        render_cached(name, path, size, settings)
        with lfsynth.open(path) as lf:
            views, camera = load(lf)
            lo, hi, span = search_range(lf.gt("disparity"))
            cells = []
            for method in METHODS:
                options = {"disparity_range": span} if method in ("st-refocus", "stereo") else {}
                est = ESTIMATORS[method](views, camera, **options)
                m = evaluate(lf, est)["layer0"]["all"]
                cells.append((m["mse100"], m["badpix_0.07"]))
            rows.append((name, lf.category, f"{lo:.2f}..{hi:.2f}", cells))
            layer1 = layer1_cells(lf, views, camera)
        print(
            f"  {name:<18} "
            + "  ".join(f"{mth} {c[0]:7.3f}/{c[1]:5.1f}%" for mth, c in zip(METHODS, cells))
        )
        if layer1 is not None:
            layer1_rows.append((name, *layer1))
            print(
                f"  {'':<18} layer 1 on {layer1[0]:.1f}% (astigmatic {layer1[1]:.1f}%): "
                + "  ".join(
                    f"found {c[0]:.1f}% median {c[1]:.3f} px / {c[2]:.1f}%" for c in layer1[2]
                )
            )
    return rows, layer1_rows


PROTOCOL_METHODS = ("st", "st-refocus", "stereo")


def protocol_timing(size: int, spp: int, cache: str, scenes: int = 12) -> None:
    """Time of the whole evaluation (every metric block, the benchmark protocol against the 10×
    GT and region masks included) of ``scenes`` library scenes × 3 methods; the estimates are
    made first and not timed."""
    os.makedirs(cache, exist_ok=True)
    names = library_names()[:scenes]
    total, count = 0.0, 0
    print(
        f"evaluation with the benchmark protocol, {len(names)} scenes x {len(PROTOCOL_METHODS)} "
        f"methods (9x9 x {size}², 10x GT):"
    )
    for name in names:
        path = os.path.join(cache, f"{name}_{size}_{spp}_highres.h5")
        render_cached(name, path, size, RenderSettings(spp=spp, linear="none"))
        with lfsynth.open(path) as lf:
            views, camera = load(lf)
            span = search_range(lf.gt("disparity"))[2]
            estimates = [
                ESTIMATORS[m](views, camera, **({"disparity_range": span} if m != "st" else {}))
                for m in PROTOCOL_METHODS
            ]
            data = regions.read(lf)
            seconds, shown = [], []
            for est in estimates:
                t = time.perf_counter()
                block = evaluate(lf, est, runtime=1.0)["benchmark"]
                seconds.append(time.perf_counter() - t)
                shown.append(block)
        total += sum(seconds)
        count += len(seconds)
        ids = [
            k
            for k in shown[0]
            if k not in ("resolution", "runtime", "runtime_log")
            and not k.startswith(("mse_", "badpix_", "q_"))
        ]
        print(
            f"  {name:<18} {data.scale}x GT "
            f"{data.highres['gt_disp'].shape[0]}x{data.highres['gt_disp'].shape[1]}, "
            f"{len(data.mask_names())} masks, "
            f"{data.stratified or 'photorealistic'}: "
            + " ".join(f"{s:.2f}" for s in seconds)
            + " s; "
            + ", ".join(f"{k} {shown[0][k]:.2f}" for k in ids[:4])
        )
    print(f"  total {total:.1f} s for {count} evaluations ({total / max(count, 1):.2f} s each)")


def markdown(header: list[str], rows: list[list[str]]) -> list[str]:
    """The lines of a markdown table: the header, its rule, the rows."""

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(cells) + " |"

    return [line(header), "|" + "---|" * len(header), *map(line, rows)]


def table(rows: list[tuple], size: int, spp: int) -> str:
    header = [
        "scene",
        "category",
        "GT disparity (px)",
        *(f"{m} MSE×100 / BadPix0.07" for m in METHODS),
    ]
    body = [
        [name, category, span, *(f"{c[0]:.3f} / {c[1]:.1f}%" for c in cells)]
        for name, category, span, cells in rows
    ]
    lines = markdown(header, body)
    means = [
        (np.mean([r[3][i][0] for r in rows]), np.mean([r[3][i][1] for r in rows]))
        for i in range(len(METHODS))
    ]
    lines.append(
        "| **mean** | | | " + " | ".join(f"**{a:.3f} / {b:.1f}%**" for a, b in means) + " |"
    )
    return "\n".join(lines)


def layer1_table(rows: list[tuple]) -> str:
    settings = [", ".join(f"{k}={v}" for k, v in o.items()) or "defaults" for o in DOUBLE_SETTINGS]
    header = [
        "scene",
        "GT layer 1 (% of image)",
        "astigmatic (% of it)",
        *(f"double ({s}) found / median abs. error (px) / BadPix0.07" for s in settings),
    ]
    body = [
        [
            name,
            f"{share:.1f}",
            f"{astigmatic:.1f}",
            *(
                f"{c[0]:.1f}% / {c[1]:.3f} / {c[2]:.1f}%" if c[0] > 0 else f"{c[0]:.1f}% / — / —"
                for c in cells
            ),
        ]
        for name, share, astigmatic, cells in rows
    ]
    return "\n".join(markdown(header, body))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256, help="library render size (default 256)")
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument(
        "--noise-target",
        type=float,
        help="render the library to this noise (8-bit DN; 0.5: benchmark quality) instead of a "
        "fixed --spp (its first round)",
    )
    parser.add_argument(
        "--max-spp", type=int, default=4096, help="sample cap with --noise-target (default 4096)"
    )
    parser.add_argument("--denoise", action="store_true", help="render the library with --denoise")
    parser.add_argument(
        "--quality",
        choices=["draft", "benchmark"],
        help="render the library at this named quality instead (lfsynth render --quality)",
    )
    parser.add_argument(
        "--cache", default=os.path.join(tempfile.gettempdir(), "lfsynth-bench-scenes")
    )
    parser.add_argument("--skip-timings", action="store_true")
    parser.add_argument("--skip-accuracy", action="store_true")
    parser.add_argument(
        "--protocol",
        action="store_true",
        help="only time the evaluation with the benchmark protocol (12 library scenes x 3 "
        "methods, 10x GT and masks)",
    )
    parser.add_argument(
        "--write-docs",
        action="store_true",
        help="rewrite docs/estimators.md with the accuracy table",
    )
    args = parser.parse_args()
    if args.protocol:
        protocol_timing(args.size, args.spp, args.cache)
        return
    if not args.skip_timings:
        with tempfile.TemporaryDirectory() as tmp:
            timings(timing_lightfield(tmp))
    if args.skip_accuracy:
        return
    settings, label = library_settings(args)
    quality = (
        f"{settings.spp} spp"
        if settings.noise_target is None
        else f"rendered to {settings.noise_target:g} DN noise (at most {settings.max_spp} spp)"
    ) + (", denoised" if settings.denoise else "")
    if settings.quality:
        quality = f"{settings.quality} quality ({quality})"
    print(f"accuracy on the scene library (9x9 x {args.size}², {quality}; MSE×100 / BadPix 0.07):")
    rows, layer1_rows = accuracy(args.size, settings, label, args.cache)
    text = table(rows, args.size, settings.spp)
    text1 = layer1_table(layer1_rows)
    print(text)
    print(text1)
    if args.write_docs:
        doc = ROOT / "docs" / "estimators.md"
        body = doc.read_text().split("<!-- table -->")[0] if doc.exists() else ""
        doc.write_text(
            body + f"<!-- table -->\n\nScene library at 9×9 × {args.size}², {quality} (Mitsuba), "
            f"15 px border; `benchmarks/analysis.py --write-docs`.\n\n{text}\n\n"
            "Layer 1 of the same renders: where the GT has a layer 1 (EPI slope of the reflected "
            "or refracted image), the share of it that the `double` estimator finds, and its "
            f"error there.\n\n{text1}\n"
        )


if __name__ == "__main__":
    main()
