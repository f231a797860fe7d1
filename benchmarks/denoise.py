"""Denoiser fidelity: light fields rendered with few samples, with and without ``--denoise``,
against a reference of the same views with many more samples (the Monte Carlo truth).

Per scene it prints, for the plain and the denoised render:

- PSNR (dB, 8-bit ``/views``) against the reference: all pixels, mirror and glass pixels (which the
  denoiser leaves alone), and fine texture (the 10% of pixels where the reference's gradient is
  largest);
- photo-consistency: PSNR of every view warped onto the centre view with the GT disparity, over
  valid, non-edge, non-specular pixels, and its difference to the reference's;
- the ``st`` and ``stereo`` estimators' MSE×100 and BadPix0.07, and their relative change from the
  reference's;
- seconds per view of the whole job (render, noise, denoising), and the noise each measured.

Targets (docs/rendering.md, "Image quality"): PSNR >= 40 dB, photo-consistency within 0.5 dB,
the metrics within 10% relative. Run: ``.venv/bin/python benchmarks/denoise.py [--scenes ...]
[--grid 5x5] [--size 128] [--spp 32] [--reference-spp 2048]``; renders are cached in ``--cache``.
``--noise-target 0.5`` renders at benchmark quality instead of ``--spp`` and the reference with 16×
the samples the noisiest view needed (``--reference-factor``).
"""

from __future__ import annotations

import argparse
import os

import cv2
import numpy as np

import lfsynth
from lfsynth.analysis import ESTIMATORS, evaluate, load
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene

METHODS = ("st", "stereo")


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR (dB) of two 8-bit images over ``mask`` (all pixels when None)."""
    d = (a.astype(np.float64) - b.astype(np.float64)) ** 2
    d = d.mean(axis=-1) if d.ndim == 3 else d
    mse = d[mask].mean() if mask is not None else d.mean()
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def photo_consistency(lf) -> float:
    """PSNR (dB) of every view warped onto the centre view with the GT disparity, over valid,
    non-edge, diffuse or glossy pixels of the centre view (3x3 eroded)."""
    cam = lf.camera
    cv, ch = cam.center_view
    d = np.nan_to_num(lf.gt("disparity", cv, ch))
    classes = lf.material_classes
    material = lf.gt("material", cv, ch)
    mask = (
        lf.gt("valid", cv, ch)
        & ~lf.gt("edges", cv, ch)
        & np.isin(material, [classes.index("diffuse"), classes.index("glossy")])
    )
    mask = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    centre = lf.view(cv, ch).astype(np.float32)
    ys, xs = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float32)
    errors = []
    for v, h in cam.views():
        if (v, h) == (cv, ch):
            continue
        map_x = (xs - d * (h - ch)).astype(np.float32)
        map_y = (ys - d * (v - cv)).astype(np.float32)
        warped = cv2.remap(
            lf.view(v, h).astype(np.float32),
            map_x,
            map_y,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT,
        )
        errors.append(((warped - centre)[mask] ** 2).mean())
    return float(10 * np.log10(255.0**2 / np.mean(errors)))


def estimator_metrics(lf, methods=METHODS) -> dict[str, tuple[float, float]]:
    """Per method, (MSE×100, BadPix0.07) on layer 0, all pixels (``stereo`` searching the GT's
    disparity range)."""
    views, camera = load(lf)
    d = lf.gt("disparity")
    lo, hi = float(np.nanmin(d)), float(np.nanmax(d))
    out = {}
    for method in methods:
        options = (
            {"disparity_range": (np.floor(lo) - 1, np.ceil(hi) + 1)} if method == "stereo" else {}
        )
        m = evaluate(lf, ESTIMATORS[method](views, camera, **options))["layer0"]["all"]
        out[method] = (m["mse100"], m["badpix_0.07"])
    return out


def rendered(scene, camera, settings: RenderSettings, path: str) -> str:
    if not os.path.exists(path):
        render_lightfield(scene, path, settings, camera)
    return path


def _seconds_per_view(lf, camera) -> float:
    """Render seconds per view of a light field, from its provenance."""
    timings = lf.meta("provenance")["job"]["timings_s"]
    return timings.get("render_s", float("nan")) / camera.V / camera.H


def _reference_spp_for_target(scene, camera, stem, noise_target, reference_factor) -> int:
    """Render to the noise target (plain and denoised); the reference gets ``reference_factor``
    times the most samples any of their views needed."""
    most = 0
    for denoise in (False, True):
        settings = RenderSettings(
            spp=16, noise_target=noise_target, max_spp=1 << 20, denoise=denoise, linear="none"
        )
        path = rendered(
            scene,
            camera,
            settings,
            f"{stem}_to{noise_target:g}dn{'_denoised' if denoise else ''}.h5",
        )
        with lfsynth.open(path) as lf:
            most = max(most, lf.image_quality()["spp"][1])
    return reference_factor * most


def _reference(path, camera) -> dict:
    """What each render is compared with: the reference's views, photo-consistency, estimator
    metrics, its mirror/glass and fine-texture pixels, and its seconds per view."""
    with lfsynth.open(path) as ref:
        views = ref.views()
        classes = ref.material_classes
        material = ref.gt_all("material")
        specular = np.isin(
            material, [classes.index(c) for c in ("mirror", "glass") if c in classes]
        )
        grey = views.astype(np.float32).mean(axis=-1)
        gradient = np.hypot(np.gradient(grey, axis=-1), np.gradient(grey, axis=-2))
        return {
            "views": views,
            "pc": photo_consistency(ref),
            "metrics": estimator_metrics(ref),
            "specular": specular,
            "fine": gradient >= np.quantile(gradient, 0.9),
            "seconds": _seconds_per_view(ref, camera),
        }


def _compare_one(path, camera, ref, label) -> None:
    """Print one render's line against the reference."""
    with lfsynth.open(path) as lf:
        views = lf.views()
        quality = lf.image_quality()
        pc = photo_consistency(lf)
        met = estimator_metrics(lf)
        seconds = _seconds_per_view(lf, camera)
    ref_views, specular = ref["views"], ref["specular"]
    label = label(quality)
    regions = (
        f"PSNR all {psnr(views, ref_views):.2f} dB, mirror/glass "
        f"{psnr(views, ref_views, specular) if specular.any() else float('nan'):.2f}, "
        f"fine texture {psnr(views, ref_views, ref['fine']):.2f}"
    )
    change = ", ".join(
        f"{m} {a:.3f}/{b:.1f}% ({100 * (a / ref['metrics'][m][0] - 1):+.0f}% / "
        f"{100 * (b / ref['metrics'][m][1] - 1):+.0f}%)"
        for m, (a, b) in met.items()
    )
    print(
        f"  {label:<30} {seconds:.2f} s/view, noise p99 "
        f"{quality['noise_p99_dn'][0]:.2f}-{quality['noise_p99_dn'][1]:.2f} DN | {regions} | "
        f"photo-consistency {pc:.2f} dB ({pc - ref['pc']:+.2f}) | {change}"
    )


def compare(
    name: str,
    grid: tuple[int, int],
    size: int,
    spp: int,
    reference_spp: int,
    cache: str,
    noise_target: float | None = None,
    reference_factor: int = 16,
) -> None:
    scene = build_scene(name)
    camera = scene.camera.replace(grid=grid, resolution=(size, size))
    stem = os.path.join(cache, f"{name}_{grid[0]}x{grid[1]}_{size}")
    if noise_target is not None:
        reference_spp = _reference_spp_for_target(
            scene, camera, stem, noise_target, reference_factor
        )
    ref_path = rendered(
        scene,
        camera,
        RenderSettings(spp=reference_spp, max_spp=max(4096, reference_spp), linear="none"),
        f"{stem}_{reference_spp}.h5",
    )
    ref = _reference(ref_path, camera)
    print(
        f"scene {name!r}, {grid[0]}x{grid[1]} views of {size}², reference {reference_spp} spp "
        f"({ref['seconds']:.2f} s/view): photo-consistency {ref['pc']:.2f} dB, "
        + ", ".join(f"{m} {a:.3f}/{b:.1f}%" for m, (a, b) in ref["metrics"].items())
        + f"; mirror/glass {100 * ref['specular'].mean():.1f}% of pixels"
    )
    for denoise in (False, True):
        suffix = "_denoised" if denoise else ""
        if noise_target is None:
            settings = RenderSettings(spp=spp, denoise=denoise, linear="none")
            path = rendered(scene, camera, settings, f"{stem}_{spp}{suffix}.h5")
        else:
            path = f"{stem}_to{noise_target:g}dn{suffix}.h5"

        def label(quality, denoise=denoise):
            plain = (
                f"{spp} spp"
                if noise_target is None
                else f"to {noise_target:g} DN ({quality['spp'][0]}-{quality['spp'][1]} spp)"
            )
            return plain + (" + denoise" if denoise else "")

        _compare_one(path, camera, ref, label)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["lambertian_small", "default"])
    parser.add_argument("--grid", default="5x5", help="views VxH (default 5x5)")
    parser.add_argument("--size", type=int, default=128, help="image size in px (default 128)")
    parser.add_argument(
        "--spp", type=int, default=32, help="samples of the plain and denoised renders (default 32)"
    )
    parser.add_argument(
        "--reference-spp",
        type=int,
        default=2048,
        help="samples of the reference (default 2048: halves of 32², stratified)",
    )
    parser.add_argument(
        "--noise-target",
        type=float,
        help="render to this noise (8-bit DN; 0.5: benchmark quality) instead of --spp; the "
        "reference gets --reference-factor times the most samples a view needed",
    )
    parser.add_argument(
        "--reference-factor",
        type=int,
        default=16,
        help="reference samples over the noise-target renders' (default 16)",
    )
    parser.add_argument(
        "--cache",
        default=os.path.join("benchmarks", ".cache", "denoise"),
        help="folder of the cached renders",
    )
    args = parser.parse_args()
    os.makedirs(args.cache, exist_ok=True)
    grid = tuple(int(n) for n in args.grid.lower().split("x"))
    for name in args.scenes:
        compare(
            name,
            grid,
            args.size,
            args.spp,
            args.reference_spp,
            args.cache,
            args.noise_target,
            args.reference_factor,
        )


if __name__ == "__main__":
    main()
