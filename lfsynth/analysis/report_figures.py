"""The figures of an evaluation report: per scene the estimate against the GT, the region
masks and the BadPix curves (matplotlib, drawn off screen)."""

from __future__ import annotations

import numpy as np

from lfsynth.analysis import keys as k
from lfsynth.core import regions


def _pyplot():
    """matplotlib's pyplot on the off-screen Agg backend (imported when a figure is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def scene_figure(
    path: str, lf, estimate, scores: dict, threshold: float = 0.07, border: int = 15
) -> None:
    """centre view, GT disparity, estimate, error map coloured by BadPix(threshold), the
    evaluation border (``border`` px, left out of every metric) drawn on the error map."""
    plt = _pyplot()
    from matplotlib.patches import Rectangle

    gt = lf.gt("disparity")
    est = (
        estimate.disparity
        if estimate.disparity.ndim == 2
        else estimate.disparity[lf.reference_view]
    )
    finite = gt[np.isfinite(gt)]
    lo, hi = np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0)
    err = est - gt
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.6), dpi=90)
    axes[0].imshow(lf.center)
    axes[0].set_title("centre view")
    for ax, data, title in (
        (axes[1], gt, "GT disparity [px]"),
        (axes[2], est, f"estimate\n{estimate.method}"),
    ):
        shown = ax.imshow(data, cmap="viridis", vmin=lo, vmax=hi)
        ax.set_title(title)
        fig.colorbar(shown, ax=ax, fraction=0.046)
    limit = 3 * threshold
    shown = axes[3].imshow(np.clip(err, -limit, limit), cmap="RdBu_r", vmin=-limit, vmax=limit)
    bad = ~(np.abs(err) <= threshold) & np.isfinite(gt)
    overlay = np.zeros(gt.shape + (4,))
    overlay[bad] = (0, 0, 0, 0.35)
    axes[3].imshow(overlay)
    Y, X = gt.shape
    if 2 * border < min(Y, X):
        axes[3].add_patch(
            Rectangle(
                (border - 0.5, border - 0.5),
                X - 2 * border,
                Y - 2 * border,
                fill=False,
                edgecolor="black",
                linestyle="--",
                linewidth=1.0,
            )
        )
    m = scores["layer0"]["all"]
    axes[3].set_title(
        f"error, shaded > {threshold} px; {border} px border dashed\n"
        f"BadPix {m[k.badpix_key(0.07)]:.1f}%, MSE×100 {m[k.MSE100]:.3g}",
        fontsize="medium",
    )
    fig.colorbar(shown, ax=axes[3], fraction=0.046)
    for ax in axes:
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def regions_figure(path: str, lf) -> bool:
    """The light field's region masks (``/benchmark``, :mod:`lfsynth.core.regions`) over its centre
    view, one panel per mask (the low-resolution mask, else the high-resolution one sampled at
    the pixel centres; labels coloured by value); False, and nothing written, when it has none."""
    plt = _pyplot()

    data = lf.benchmark
    names = data.mask_names() if data is not None else []
    if not names:
        return False
    grey = lf.center.astype(np.float64).mean(axis=2) / 255.0
    cols = min(4, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.6 * rows), dpi=80, squeeze=False)
    for ax, name in zip(axes.ravel(), names):
        mask = data.mask(name, highres=False)
        ax.imshow(grey, cmap="gray", vmin=0, vmax=1)
        shown = np.ma.masked_equal(mask.astype(np.float64), 0)
        ax.imshow(
            shown,
            cmap="tab10" if name in regions.LABEL_MASKS else "autumn",
            alpha=0.6,
            interpolation="nearest",
        )
        ax.set_title(f"{name} ({int(np.count_nonzero(mask))} px)", fontsize=9)
    for ax in axes.ravel():
        ax.set_axis_off()
    fig.suptitle(
        f"{lf.scene}: region masks"
        + (f" (stratified: {data.stratified})" if data.stratified else "")
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def curve_figure(path: str, scores: dict, title: str = "") -> None:
    """BadPix against its threshold (log scale) for all pixels, each material class and layer 1
    of one scene's scores (:func:`.metrics.badpix_curve`)."""
    lines = [("all pixels", scores["layer0"]["all"], "-")]
    lines += [(name, m, "--") for name, m in scores["layer0"].get("by_material", {}).items()]
    if "layer1" in scores:
        lines.append(("layer 1", scores["layer1"]["all"], ":"))
    curves_figure(
        path,
        [(label, m[k.BADPIX_CURVE], style) for label, m, style in lines if m.get(k.BADPIX_CURVE)],
        title or "BadPix against threshold",
    )


def curves_figure(path: str, curves: list[tuple[str, dict, str]], title: str) -> None:
    """A figure of BadPix curves (``(label, badpix_curve, line style)``) over a log threshold
    axis."""
    plt = _pyplot()

    fig, ax = plt.subplots(figsize=(6, 4), dpi=90)
    for label, curve, style in curves:
        ax.plot(curve["threshold_px"], curve["percent"], style, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("threshold [px]")
    ax.set_ylabel("BadPix [%]")
    ax.set_ylim(0, 100)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
