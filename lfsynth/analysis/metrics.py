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


#: A disparity step between 4-neighbours larger than this (px) is an edge where the file has no
#: edge GT (:func:`disparity_edges`).
EDGE_JUMP_PX = 0.1


def disparity_edges(disparity: np.ndarray, jump: float = EDGE_JUMP_PX) -> np.ndarray:
    """bool [Y, X]: both pixels of every 4-neighbour pair whose disparities differ by more than
    ``jump`` px, or of which one has a surface and the other none: the edges of a light field
    that stores no edge GT (an imported HCI or Stanford scene), so that its discontinuity and
    bumpiness metrics exist as for a rendered one."""
    hit = np.isfinite(disparity)
    d = np.where(hit, disparity, 0.0)
    edges = np.zeros(d.shape, bool)
    for a, b in (
        ((slice(1, None), slice(None)), (slice(None, -1), slice(None))),
        ((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
    ):
        step = ((np.abs(d[a] - d[b]) > jump) & hit[a] & hit[b]) | (hit[a] != hit[b])
        edges[a] |= step
        edges[b] |= step
    return edges


#: An estimate within this many px of a layer's GT is locked onto it (``layer_lock``).
LAYER_LOCK_PX = 0.15
#: The material classes whose pixels have two layers an estimate may lock onto.
TWO_LAYER_CLASSES = ("mirror", "glass")


def layer_lock(
    est: np.ndarray, gt0: np.ndarray, gt1: np.ndarray, mask: np.ndarray, threshold=LAYER_LOCK_PX
) -> dict:
    """Which layer a (layer-0) estimate reports where two layers meet, over ``mask`` (bool
    [Y, X]; both GTs finite): percentages of pixels whose estimate is within ``threshold`` px
    of layer 0 and nearer it than layer 1 (``layer0_pct``), within ``threshold`` of layer 1 and
    nearer it (``layer1_pct``), or within it of neither (``neither_pct``: a non-finite estimate
    too). Pixels whose two layers lie within 2·``threshold`` of each other cannot tell them
    apart and are left out; ``pixels`` counts those scored. All values in px per view step."""
    mask = mask & np.isfinite(gt0) & np.isfinite(gt1) & (np.abs(gt1 - gt0) > 2 * threshold)
    e = est[mask].astype(np.float64)
    with np.errstate(invalid="ignore"):
        d0, d1 = np.abs(e - gt0[mask]), np.abs(e - gt1[mask])
        on0 = (d0 <= threshold) & (d0 <= d1)
        on1 = (d1 <= threshold) & (d1 < d0)
    n = int(mask.sum())

    def pct(flags) -> float:
        return float(100.0 * np.count_nonzero(flags) / n) if n else float("nan")

    return {
        k.LOCK_LAYER0_PCT: pct(on0),
        k.LOCK_LAYER1_PCT: pct(on1),
        k.LOCK_NEITHER_PCT: pct(~(on0 | on1)),
        k.PIXELS: n,
        "threshold_px": float(threshold),
    }


def layer1_scores(est1, gt1, mask1, found) -> dict:
    """Layer-1 metrics of a second-layer estimate (NaN where none was found) with the share of
    ``mask1`` where one was found (``found_pct``, from ``found`` or, without it, the finite
    estimates). A pixel without an estimate is a bad pixel in every mode: the toolkit's rule
    that a NaN counts as good belongs to its layer-0 protocol, and here it would make an
    estimator that finds nothing score 0 % bad."""
    out = metrics(est1, gt1, mask1, hci=False)
    found = np.isfinite(est1) if found is None else (found & np.isfinite(est1))
    out[k.FOUND_PCT] = float(100.0 * found[mask1].mean()) if mask1.any() else float("nan")
    return out


def evaluate(
    lf, estimate, *, border: int = BORDER, hci: bool = False, runtime: float | None = None
) -> dict:
    """Metrics of an :class:`~lfsynth.analysis.estimate.Estimate` (or a centre-view disparity array)
    against an open light field's reference-view GT.

    Returns ``{"layer0": {"all": {...}, "by_material": {class: {...}}}, "layer1": {...},
    "layer_lock": {...}, "benchmark": {...}}``; ``layer1`` (:func:`layer1_scores`) only when both
    the file and the estimate have a layer 1, ``layer_lock`` (:func:`layer_lock` of the layer-0
    estimate on the mirror and glass pixels, ``all`` and by class) when the file has layer 1
    and material classes;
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
    edges = lf.gt("edges") if "edges" in names else disparity_edges(lf.gt("disparity"))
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
    material = lf.gt("material") if "material" in names else None
    classes = lf.material_classes if material is not None else []
    if material is not None:
        out["layer0"]["by_material"] = {
            classes[i]: metrics(disparity, gt, mask & (material == i), hci=hci)
            for i in np.unique(material[mask])
            if i < len(classes)
        }
    if 1 in lf.layers:
        gt1 = lf.gt("disparity", layer=1)
        mask1 = base & lf.gt("valid", layer=1) & np.isfinite(gt1)
        layers = getattr(estimate, "layers", {})
        if 1 in layers:
            found = getattr(estimate, "layer_valid", {}).get(1)
            out["layer1"] = {"all": layer1_scores(np.asarray(layers[1]), gt1, mask1, found)}
        if material is not None:
            out[k.LAYER_LOCK] = _layer_locks(disparity, gt, gt1, mask & mask1, material, classes)
    return out


def _layer_locks(est, gt0, gt1, mask, material, classes) -> dict:
    """``{"all": layer_lock, "<class>": layer_lock}`` over the mirror and glass pixels of
    ``mask``, all of them and by class (classes without pixels left out)."""
    ids = {c: i for i, c in enumerate(classes) if c in TWO_LAYER_CLASSES}
    two = mask & np.isin(material, list(ids.values()))
    out = {"all": layer_lock(est, gt0, gt1, two)}
    for name, i in ids.items():
        if (two & (material == i)).any():
            out[name] = layer_lock(est, gt0, gt1, two & (material == i))
    return out
