"""Pictures of registration: the picks overlay and the registered ground truth."""

from __future__ import annotations

import numpy as np

from lfsynth.core.outputs import atomic_output


def picks_overlay(
    path: str,
    view: np.ndarray,
    pixels: np.ndarray,
    names,
    reprojected: np.ndarray | None = None,
    scan_pixels: np.ndarray | None = None,
    scan_depth: np.ndarray | None = None,
) -> str:
    """Write a PNG: the view with the picks (numbered circles), their reprojections under the
    estimated pose (crosses joined to the picks), and scan points projected as dots coloured by
    depth. Arrays are pixels (x, y) [N, 2]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    Y, X = view.shape[:2]
    fig, ax = plt.subplots(figsize=(max(6.0, X / 100), max(6.0, X / 100) * Y / X), dpi=100)
    ax.imshow(view, interpolation="nearest")
    if scan_pixels is not None and len(scan_pixels):
        ax.scatter(
            scan_pixels[:, 0],
            scan_pixels[:, 1],
            s=0.3,
            c=scan_depth,
            cmap="viridis",
            alpha=0.5,
            linewidths=0,
        )
    ax.scatter(
        pixels[:, 0], pixels[:, 1], s=60, facecolors="none", edgecolors="lime", linewidths=1.2
    )
    for (x, y), name in zip(pixels, names):
        ax.annotate(
            str(name),
            (x, y),
            xytext=(5, -5),
            textcoords="offset points",
            color="yellow",
            fontsize=7,
        )
    if reprojected is not None:
        ax.scatter(reprojected[:, 0], reprojected[:, 1], s=40, marker="+", c="red", linewidths=1.0)
        for a, b in zip(pixels, reprojected):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="red", linewidth=0.8)
    ax.set_xlim(-0.5, X - 0.5)
    ax.set_ylim(Y - 0.5, -0.5)
    ax.set_axis_off()
    fig.tight_layout(pad=0)
    _save(fig, path)
    return path


def groundtruth_figure(
    path: str,
    view: np.ndarray,
    depth: np.ndarray,
    valid: np.ndarray,
    sigma: np.ndarray,
    layer1: np.ndarray | None = None,
) -> str:
    """Write a PNG of the reference view's registered GT: view, depth (m), validity, depth
    1-sigma (mm) and, with two layers, the layer-1 depth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = 5 if layer1 is not None else 4
    fig, axes = plt.subplots(
        1, panels, figsize=(4 * panels, 4 * view.shape[0] / view.shape[1] + 0.6)
    )
    axes[0].imshow(view)
    axes[0].set_title("reference view")
    shown = np.where(valid, depth, np.nan)
    im = axes[1].imshow(shown, cmap="viridis")
    axes[1].set_title("registered depth (m), valid pixels")
    fig.colorbar(im, ax=axes[1], fraction=0.046)
    axes[2].imshow(valid, cmap="gray", vmin=0, vmax=1)
    axes[2].set_title(f"valid ({100 * valid.mean():.1f}% of pixels)")
    im = axes[3].imshow(sigma * 1e3, cmap="magma")
    axes[3].set_title("depth 1-sigma (mm)")
    fig.colorbar(im, ax=axes[3], fraction=0.046)
    if layer1 is not None:
        im = axes[4].imshow(layer1, cmap="viridis")
        axes[4].set_title("layer 1 depth (m)")
        fig.colorbar(im, ax=axes[4], fraction=0.046)
    for ax in axes:
        ax.set_axis_off()
    fig.tight_layout()
    _save(fig, path, dpi=100)
    return path


def evaluation_figure(path: str, result: dict, valid: np.ndarray) -> str:
    """Write a PNG: accuracy, completeness and F1 against the tolerance, and (for a depth map)
    the absolute depth error over the valid pixels (``result`` from
    :func:`.evaluate.evaluate_depth` or ``evaluate_points``; ``valid`` bool [Y, X] the GT mask)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    error = result.get("error_m")
    fig, axes = plt.subplots(
        1,
        2 if error is not None else 1,
        figsize=(11 if error is not None else 5.5, 4),
        dpi=100,
        squeeze=False,
    )
    ax = axes[0, 0]
    tau = [r["tolerance_m"] * 1e3 for r in result["tolerances"]]
    for key in ("accuracy", "completeness", "f1"):
        ax.plot(tau, [r[key] for r in result["tolerances"]], marker="o", label=key)
    ax.set_xscale("log")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("tolerance (mm)")
    ax.set_title(
        f"view {result['view'][0]},{result['view'][1]}: {result['points']} points, "
        f"{result['truth_points']} GT points"
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    if error is not None:
        ax = axes[0, 1]
        top = (
            float(np.nanpercentile(error, 90)) * 1e3 if np.isfinite(error).any() else 1.0
        )  # strays would flatten the rest
        shown = ax.imshow(
            error * 1e3, cmap="magma", vmin=0, vmax=max(top, 1e-3), interpolation="nearest"
        )
        ax.imshow(
            np.where(valid, np.nan, 1.0), cmap="gray", vmin=0, vmax=2, interpolation="nearest"
        )
        fig.colorbar(shown, ax=ax, label="|depth error| (mm)")
        ax.set_title("depth error where the GT is valid (grey: invalid)")
        ax.set_axis_off()
    fig.tight_layout()
    _save(fig, path)
    return path


def _save(fig, path: str, **options) -> None:
    """Save ``fig`` as PNG beside ``path``, then rename (the caller checked the output policy)."""
    import matplotlib.pyplot as plt

    try:
        with atomic_output(path, overwrite=True) as tmp:
            fig.savefig(tmp, format="png", **options)
    finally:
        plt.close(fig)
