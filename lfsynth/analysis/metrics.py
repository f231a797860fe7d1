"""The benchmark metrics (docs/estimators.md: the HCI 4D benchmark definitions,
reimplemented) and more.

All metrics compare an estimated disparity map with the ground truth on an evaluation mask:
valid GT, minus a border of 15 px. ``lfsynth`` mode counts NaN/inf estimates as bad pixels
(BadPix, Q25) and reports their share; ``hci`` mode reproduces the toolkit's treatment (NaN
counts as good in BadPix; ±inf is bad in BadPix; both are left out of MSE, Q25 and
bumpiness). Masks derived from the GT ``edges``:
discontinuities = edges dilated by 1 px; smooth = valid minus edges dilated by 5 px.
The per-pixel measures live in :mod:`lfsynth.analysis.measures` (re-exported here); the keys
in :mod:`lfsynth.analysis.keys`.
"""

from __future__ import annotations

import numpy as np

from lfsynth.analysis import benchmark
from lfsynth.analysis import keys as k
from lfsynth.analysis.measures import (  # noqa: F401  (the metrics' documented home)
    BADPIX_THRESHOLDS,
    BORDER,
    BUMPINESS_CLIP,
    CURVE_THRESHOLDS,
    abs_error,
    badpix,
    badpix_curve,
    border_mask,
    bumpiness,
    mse100,
    q25,
)


def _dilate_disk(mask: np.ndarray, radius: int) -> np.ndarray:
    """``mask`` dilated by a disk (an elliptic kernel) of ``radius`` px."""
    import cv2

    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def metrics(
    est: np.ndarray,
    gt: np.ndarray,
    mask: np.ndarray,
    *,
    edges=None,
    depth_gt=None,
    camera=None,
    hci: bool = False,
) -> dict:
    """All metrics of one disparity map on ``mask`` (bool [Y, X]); keys are stable names."""
    out = {k.MSE100: mse100(est, gt, mask, hci), k.Q25: q25(est, gt, mask, hci)}
    for t in BADPIX_THRESHOLDS:
        out[k.badpix_key(t)] = badpix(est, gt, mask, t, hci)
    out[k.BADPIX_CURVE] = badpix_curve(est, gt, mask, hci=hci)
    out[k.INVALID_PCT] = (
        float(100.0 * np.mean(~np.isfinite(est[mask]))) if mask.any() else float("nan")
    )
    out[k.PIXELS] = int(mask.sum())
    if edges is not None:
        discontinuity = mask & _dilate_disk(edges, 1)
        smooth = mask & ~_dilate_disk(edges, 5)
        out[k.DISCONTINUITIES] = badpix(est, gt, discontinuity, 0.07, hci)
        out[k.BUMPINESS] = bumpiness(est, gt, smooth, hci=hci)
    if depth_gt is not None and camera is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            depth_est = camera.depth_from_disparity(est.astype(np.float64))
            rel = np.abs(depth_est - depth_gt) / depth_gt
        rel = np.where(np.isfinite(rel), rel, np.inf)[mask]
        out[k.REL_DEPTH_UNDER_1PCT] = (
            float(100.0 * np.mean(rel < 0.01)) if rel.size else float("nan")
        )
    return out


def evaluate(
    lf, estimate, *, border: int = BORDER, hci: bool = False, runtime: float | None = None
) -> dict:
    """Metrics of an :class:`~lfsynth.analysis.estimate.Estimate` (or a centre-view disparity array)
    against an open light field's reference-view GT.

    Returns ``{"layer0": {"all": {...}, "by_material": {class: {...}}}, "layer1": {...},
    "benchmark": {...}}``; layer 1 only when both the file and the estimate have it;
    ``benchmark``: the HCI benchmark's protocol by its metric ids
    (:func:`lfsynth.analysis.benchmark.scores`, with the file's high-resolution GT and region
    masks where it has them, and ``runtime`` in s when given).
    """
    disparity = estimate.disparity if hasattr(estimate, "disparity") else np.asarray(estimate)
    if disparity.ndim == 4:
        v, h = lf.reference_view
        disparity = disparity[v, h]
    gt = lf.gt("disparity")
    if disparity.shape != gt.shape:
        raise ValueError(f"estimate has shape {disparity.shape}, the GT {gt.shape}")
    names = lf.gt_names()
    valid = lf.gt("valid") if "valid" in names else np.isfinite(gt)
    edges = lf.gt("edges") if "edges" in names else None
    depth = lf.gt("depth") if "depth" in names else None
    base = border_mask(gt.shape, border)
    mask = base & valid & np.isfinite(gt)
    out = {
        "layer0": {
            "all": metrics(
                disparity, gt, mask, edges=edges, depth_gt=depth, camera=lf.camera, hci=hci
            )
        }
    }
    out["benchmark"] = benchmark.scores(
        disparity, gt, valid, lf.camera, lf.benchmark, runtime=runtime, hci=hci, border=border
    )
    if "material" in names:
        material = lf.gt("material")
        classes = lf.material_classes
        out["layer0"]["by_material"] = {
            classes[i]: metrics(disparity, gt, mask & (material == i), hci=hci)
            for i in np.unique(material[mask])
            if i < len(classes)
        }
    layers = getattr(estimate, "layers", {})
    if 1 in layers and 1 in lf.layers:
        gt1 = lf.gt("disparity", layer=1)
        mask1 = base & lf.gt("valid", layer=1) & np.isfinite(gt1)
        out["layer1"] = {"all": metrics(layers[1], gt1, mask1, hci=hci)}
        found = estimate.layer_valid.get(1)
        if found is not None and mask1.any():
            out["layer1"]["all"][k.FOUND_PCT] = float(100.0 * found[mask1].mean())
    return out
