"""Contact sheet of a light field: centre view, GT disparity, EPIs, masks and extra layers."""

from __future__ import annotations

import os

import numpy as np

from lfsynth.core.lightfield import LightField
from lfsynth.core.outputs import atomic_output


def _stretch(epi: np.ndarray, factor: int) -> np.ndarray:
    """Repeat EPI rows (one per view) so the views are visible next to hundreds of pixels."""
    return np.repeat(epi, factor, axis=0)


def contact_sheet(
    lf: LightField,
    out_path: str | os.PathLike,
    row: int | None = None,
    col: int | None = None,
    dpi: int = 110,
    overwrite: bool = True,
) -> str:
    """Write a PNG contact sheet of ``lf`` to ``out_path``; returns the path.

    The file is written beside ``out_path`` and renamed (the output policy of
    :mod:`lfsynth.core.outputs`: never over the light field itself; an existing file only with
    ``overwrite``).

    Panels: centre view (with the EPI row and column marked), GT disparity with a colour bar,
    horizontal EPI at image row ``row`` (default: middle) of the centre view row, vertical EPI at
    image column ``col`` of the centre view column, the valid and edge masks, the disparity of
    every further depth layer, and the measured noise of the views (the centre view's noise map,
    or every view's 99th percentile), where present.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cam = lf.camera
    row = cam.height // 2 if row is None else row
    col = cam.width // 2 if col is None else col
    panels = _view_panels(lf, row, col) + _gt_panels(lf) + _noise_panels(lf)
    fig = _figure(plt, lf, panels, row, col)
    try:
        with atomic_output(out_path, overwrite=overwrite, inputs=[lf.path]) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return os.fspath(out_path)


def _view_panels(lf: LightField, row: int, col: int) -> list[tuple[str, np.ndarray, dict]]:
    """The centre view, and the horizontal EPI at image ``row`` and vertical EPI at image ``col``
    (each view's line repeated so that the views show), after the GT disparity when stored."""
    cam = lf.camera
    centre = lf.center
    grey = centre.shape[2] == 1
    panels: list[tuple[str, np.ndarray, dict]] = [
        (
            "centre view " + str(cam.center_view),
            centre[..., 0] if grey else centre,
            {"cmap": "gray"} if grey else {},
        )
    ]
    ref = lf.reference_view
    if "disparity" in lf.gt_names():
        panels.append(_disparity_panel(f"GT disparity [px], view {ref}", lf.gt("disparity", *ref)))
    factor = max(1, min(cam.width, cam.height) // (4 * max(cam.grid)))
    epi_h = lf.epi_h(row)
    epi_v = np.swapaxes(lf.epi_v(col), 0, 1)  # [Y, V, C]: views left to right
    panels.append(
        (
            f"horizontal EPI, image row {row}",
            _stretch(epi_h, factor)[..., 0] if grey else _stretch(epi_h, factor),
            {"cmap": "gray", "aspect": "auto"},
        )
    )
    panels.append(
        (
            f"vertical EPI, image column {col}",
            np.repeat(epi_v, factor, axis=1)[..., 0] if grey else np.repeat(epi_v, factor, axis=1),
            {"cmap": "gray", "aspect": "auto"},
        )
    )
    return panels


def _gt_panels(lf: LightField) -> list[tuple[str, np.ndarray, dict]]:
    """The valid and edge masks, and the disparity of every further depth layer, where stored."""
    ref = lf.reference_view
    panels = []
    for name in ("valid", "edges"):
        if name in lf.gt_names():
            panels.append(
                (f"GT {name} mask", lf.gt(name, *ref), {"cmap": "gray", "vmin": 0, "vmax": 1})
            )
    for layer in lf.layers[1:]:
        d = lf.gt("disparity", *ref, layer=layer)
        valid = lf.gt("valid", *ref, layer=layer)
        panels.append(_disparity_panel(f"layer {layer} disparity [px]", np.where(valid, d, np.nan)))
    return panels


def _disparity_panel(title: str, d: np.ndarray) -> tuple[str, np.ndarray, dict]:
    """A disparity map [Y, X] (px, NaN: none) in viridis over its 1st to 99th percentile."""
    finite = d[np.isfinite(d)]
    lo, hi = np.percentile(finite, [1, 99]) if finite.size else (0, 1)
    return (title, d, {"cmap": "viridis", "vmin": lo, "vmax": hi, "colorbar": True})


def _figure(plt, lf: LightField, panels: list, row: int, col: int):
    """The panels three to a row, the EPI row and column marked on the first, with a title."""
    cam = lf.camera
    ncols = 3
    nrows = (len(panels) + ncols - 1) // ncols
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 4.0 * nrows), squeeze=False)
    for ax, (title, image, opts) in zip(axes.flat, panels):
        colorbar = opts.pop("colorbar", False)
        shown = ax.imshow(image, interpolation="nearest", **opts)
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        if colorbar:
            fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.04)
    axes.flat[0].axhline(row, color="red", lw=0.6)
    axes.flat[0].axvline(col, color="cyan", lw=0.6)
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    V, H, Y, X, C = lf.shape
    fig.suptitle(
        f"{lf.scene or os.path.basename(lf.path)}: {V}x{H} views of {Y}x{X} px (height x "
        f"width), baseline {cam.baseline_m[0] * 1000:.4g} mm, f {cam.focal_length_px:.1f} px",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def _noise_panels(lf: LightField) -> list[tuple[str, np.ndarray, dict]]:
    """The measured noise (8-bit sRGB DN): the centre view's map when stored, and the 99th
    percentile of every view, titled with the samples the views got."""
    quality = lf.image_quality()
    if quality is None:
        return []
    lo, hi = quality["spp"]
    spp = f"{lo} spp" if lo == hi else f"{lo}-{hi} spp"
    target = quality.get("noise_target_dn")
    out = []
    if "noise_map" in lf.render_names():
        noise = np.asarray(lf.render_data("noise_map", *lf.camera.center_view), np.float32)
        out.append(
            (
                f"noise [DN], centre view, {spp}",
                noise,
                {"cmap": "magma", "vmin": 0, "colorbar": True},
            )
        )
    if "spp_map" in lf.render_names():
        counts = np.asarray(lf.render_data("spp_map", *lf.camera.center_view), np.float32)
        out.append(
            (
                f"samples per pixel, centre view, mean {counts.mean():.0f}",
                counts,
                {"cmap": "viridis", "vmin": 0, "colorbar": True},
            )
        )
    if "noise_p99" in lf.render_names():
        p99 = np.asarray(lf.render_data("noise_p99"), np.float32)
        title = f"noise p99 per view [DN], {spp}" + (
            f", target {target:g}" if target is not None else ""
        )
        out.append((title, p99, {"cmap": "magma", "vmin": 0, "colorbar": True}))
    return out
