"""Estimator figures: time of each estimator for the centre view of a 9x9x512² light field (and
all 81 views for the structure tensor), and an accuracy table (MSE×100, BadPix 0.07) of every
estimator on the scene library, rendered at 9x9 views (``--size``, ``--spp``) and cached.

Run: ``.venv/bin/python benchmarks/analysis.py [--size 256] [--spp 16] [--write-docs]``;
``--write-docs`` rewrites docs/estimators.md with the table.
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
from lfsynth.render import RenderSettings, render_lightfield
from lfsynth.scene.scripts import build_scene, scene_index

ROOT = Path(__file__).resolve().parents[1]
BACKGAMMON = ROOT.parent / "shared" / "data" / "hci" / "backgammon"
METHODS = ("st", "st-refocus", "double", "stereo")


def timing_lightfield(tmp: str) -> str:
    """A 9x9x512² light field: the HCI backgammon scene when present, else the default scene at 4 spp."""
    out = os.path.join(tmp, "timing.h5")
    if (BACKGAMMON / "parameters.cfg").is_file():
        from lfsynth.interop import import_lightfield

        import_lightfield(str(BACKGAMMON), out, "hci2016")
        return out
    scene = build_scene("default")
    render_lightfield(scene, out, RenderSettings(spp=4, linear="none"), scene.camera.replace(resolution=(512, 512)))
    return out


def timings(path: str) -> None:
    with lfsynth.open(path) as lf:
        views, camera = load(lf)
        scene = lf.scene
    print(f"timings on {scene} ({views.shape[0]}x{views.shape[1]}x{views.shape[2]}x{views.shape[3]}), {os.cpu_count()} cores:")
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


def accuracy(size: int, spp: int, cache: str) -> list[tuple]:
    os.makedirs(cache, exist_ok=True)
    rows = []
    for name in scene_index():
        if name == "random_objects":
            continue
        path = os.path.join(cache, f"{name}_{size}_{spp}.h5")
        if not os.path.exists(path):
            scene = build_scene(name)
            render_lightfield(scene, path, RenderSettings(spp=spp, linear="none"), scene.camera.replace(resolution=(size, size)))
        with lfsynth.open(path) as lf:
            views, camera = load(lf)
            d = lf.gt("disparity")
            lo, hi = float(np.nanmin(d)), float(np.nanmax(d))
            cells = []
            for method in METHODS:
                options = {"disparity_range": (np.floor(lo) - 1, np.ceil(hi) + 1)} if method in ("st-refocus", "stereo") else {}
                est = ESTIMATORS[method](views, camera, **options)
                m = evaluate(lf, est)["layer0"]["all"]
                cells.append((m["mse100"], m["badpix_0.07"]))
            rows.append((name, lf.category, f"{lo:.2f}..{hi:.2f}", cells))
        print(f"  {name:<18} " + "  ".join(f"{mth} {c[0]:7.3f}/{c[1]:5.1f}%" for mth, c in zip(METHODS, cells)))
    return rows


def table(rows: list[tuple], size: int, spp: int) -> str:
    header = "| scene | category | GT disparity (px) | " + " | ".join(f"{m} MSE×100 / BadPix0.07" for m in METHODS) + " |"
    lines = [header, "|" + "---|" * (3 + len(METHODS))]
    for name, category, span, cells in rows:
        lines.append(f"| {name} | {category} | {span} | " + " | ".join(f"{c[0]:.3f} / {c[1]:.1f}%" for c in cells) + " |")
    means = [(np.mean([r[3][i][0] for r in rows]), np.mean([r[3][i][1] for r in rows])) for i in range(len(METHODS))]
    lines.append("| **mean** | | | " + " | ".join(f"**{a:.3f} / {b:.1f}%**" for a, b in means) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256, help="library render size (default 256)")
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "lfsynth-bench-scenes"))
    parser.add_argument("--skip-timings", action="store_true")
    parser.add_argument("--skip-accuracy", action="store_true")
    parser.add_argument("--write-docs", action="store_true", help="rewrite docs/estimators.md with the accuracy table")
    args = parser.parse_args()
    if not args.skip_timings:
        with tempfile.TemporaryDirectory() as tmp:
            timings(timing_lightfield(tmp))
    if args.skip_accuracy:
        return
    print(f"accuracy on the scene library (9x9 x {args.size}², {args.spp} spp; MSE×100 / BadPix 0.07):")
    rows = accuracy(args.size, args.spp, args.cache)
    text = table(rows, args.size, args.spp)
    print(text)
    if args.write_docs:
        doc = ROOT / "docs" / "estimators.md"
        body = doc.read_text().split("<!-- table -->")[0] if doc.exists() else ""
        doc.write_text(body + f"<!-- table -->\n\nScene library at 9×9 × {args.size}², {args.spp} spp (Mitsuba), 15 px border; `benchmarks/analysis.py --write-docs`.\n\n{text}\n")


if __name__ == "__main__":
    main()
