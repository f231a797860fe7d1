"""EPI structure-tensor disparity (first order), its refocused variant for large disparities, and
double orientation (second order) for two overlaid layers — mirror reflections and glass.

A scene point seen at centre pixel x appears in view h at ``x - d (h - ch)``, so along a
horizontal EPI I(h, x) = f(x + d (h - ch)) and ``d = I_h / I_x``: the tangent of the gradient's
orientation, which the structure tensor estimates robustly. Vertical EPIs give ``d * by/bx``.
"""

from __future__ import annotations

import numpy as np

from lfsynth.analysis.estimate import Estimate, as_float, baseline_ratio
from lfsynth.analysis.filters import derivative, gaussian_kernels, smooth

INNER_SCALE = 0.8
OUTER_SCALE = 1.0


#: slopes beyond this (px per view step) alias on a 9-view EPI: clipped, coherence set to 0
MAX_SLOPE = 3.0


def epi_orientation(
    stack: np.ndarray,
    view_axis: int,
    space_axis: int,
    inner: float,
    outer: float,
    at: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel slope ``I_view / I_space`` and coherence of a stack of EPIs (slopes beyond
    :data:`MAX_SLOPE` clipped, with coherence 0).

    Args:
        stack: float32 [N, Y, X, C] views along one grid line (axis 0 = views).
        view_axis, space_axis: the EPI's axes in ``stack`` (0 and 2 horizontal, 0 and 1 vertical).
        at: only this view of the stack (the tensor is still smoothed across its neighbours).
    Returns:
        float32 [N, Y, X] (or [Y, X] with ``at``) slope in px per view step, and coherence in
        [0, 1].
    """
    i_view = derivative(stack, inner, view_axis, (space_axis,))
    i_space = derivative(stack, inner, space_axis, (view_axis,))
    tensor = []
    for product in (i_space * i_space, i_space * i_view, i_view * i_view):
        j = smooth(product.sum(-1), outer, (space_axis,))
        if at is None:
            j = smooth(j, outer, (view_axis,))
        else:
            g, _ = gaussian_kernels(outer)  # the view-axis smoothing, evaluated at one view only
            r, n = len(g) // 2, j.shape[view_axis]
            j = sum(
                w * np.take(j, _mirror(at + o, n), axis=view_axis)
                for o, w in zip(range(-r, r + 1), g)
            )
        tensor.append(j)
    j_ss, j_sv, j_vv = tensor
    phi = 0.5 * np.arctan2(2.0 * j_sv, j_ss - j_vv)  # orientation of the dominant gradient
    coherence = np.sqrt((j_ss - j_vv) ** 2 + 4.0 * j_sv**2) / np.maximum(j_ss + j_vv, 1e-12)
    slope = np.tan(phi)
    coherence = np.where(np.abs(slope) > MAX_SLOPE, 0.0, coherence)
    return np.clip(slope, -MAX_SLOPE, MAX_SLOPE).astype(np.float32), np.clip(
        coherence, 0, 1
    ).astype(np.float32)


def _mirror(i: int, n: int) -> int:
    """Index ``i`` reflected into 0..n-1 (even reflection, as the tensor smoothing uses)."""
    i = abs(i)
    return min(2 * (n - 1) - i if i > n - 1 else i, n - 1) if n > 1 else 0


def _merge(estimates: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel the estimate with the highest coherence."""
    d = np.stack([e[0] for e in estimates])
    c = np.stack([e[1] for e in estimates])
    best = np.argmax(c, axis=0)[None]
    return np.take_along_axis(d, best, 0)[0], np.take_along_axis(c, best, 0)[0]


def structure_tensor(
    views,
    camera=None,
    *,
    inner: float = INNER_SCALE,
    outer: float = OUTER_SCALE,
    all_views: bool = False,
    color: bool = False,
) -> Estimate:
    """Disparity from the structure tensor of horizontal and vertical EPIs, merged by coherence.

    Accurate for |d| <= 1 px (beyond, the EPI lines alias); see :func:`structure_tensor_refocus`.
    ``color`` sums the tensors of the colour channels instead of using luma (3× slower).
    """
    V, H = np.shape(views)[:2]
    ratio = baseline_ratio(camera)
    cv, ch = V // 2, H // 2
    if not all_views:  # only the centre row and column of views are needed
        parts = []
        if H > 1:
            parts.append(
                epi_orientation(as_float(views[cv : cv + 1], color)[0], 0, 2, inner, outer, at=ch)
            )
        if V > 1:
            d, c = epi_orientation(
                as_float(views[:, ch : ch + 1], color)[:, 0], 0, 1, inner, outer, at=cv
            )
            parts.append((d / ratio, c))
        d, c = _merge(parts)
        return Estimate(d, c, method="st", options={"inner": inner, "outer": outer, "color": color})
    views = as_float(views, color)
    rows = [epi_orientation(views[v], 0, 2, inner, outer) for v in range(V)]
    cols = [epi_orientation(views[:, h], 0, 1, inner, outer) for h in range(H)]
    d = np.empty(views.shape[:4], np.float32)
    c = np.empty_like(d)
    for v in range(V):
        for h in range(H):
            d[v, h], c[v, h] = _merge(
                [(rows[v][0][h], rows[v][1][h]), (cols[h][0][v] / ratio, cols[h][1][v])]
            )
    return Estimate(d, c, method="st", options={"inner": inner, "outer": outer, "all_views": True})


def _shift_stack(stack: np.ndarray, shift_px: float, ratio: float, axis: str) -> np.ndarray:
    """Resample a stack of views so disparity ``shift_px`` becomes 0 (refocusing), edges
    replicated."""
    import cv2

    n = stack.shape[0]
    centre = n // 2
    out = np.empty_like(stack)
    Y, X = stack.shape[1:3]
    for i in range(n):
        offset = shift_px * (i - centre) * (ratio if axis == "v" else 1.0)
        # out[i](x) = view i at x - offset (h; y for v): a point of disparity d keeps d - shift_px
        m = (
            np.float32([[1, 0, offset], [0, 1, 0]])
            if axis == "h"
            else np.float32([[1, 0, 0], [0, 1, offset]])
        )
        out[i] = cv2.warpAffine(
            stack[i], m, (X, Y), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).reshape(stack[i].shape)
    return out


def structure_tensor_refocus(
    views,
    camera=None,
    *,
    disparity_range: tuple[float, float] = (-4.0, 4.0),
    step: float = 1.0,
    inner: float = INNER_SCALE,
    outer: float = OUTER_SCALE,
    color: bool = False,
) -> Estimate:
    """Structure tensor after refocusing to each candidate disparity D in ``disparity_range``
    (every ``step`` px): residuals r with |r| <= 1 are kept as D + r, merged by coherence."""
    V, H = np.shape(views)[:2]
    ratio = baseline_ratio(camera)
    cv, ch = V // 2, H // 2
    views = as_float(views, color)
    lo, hi = disparity_range
    candidates = np.arange(np.floor(lo), np.ceil(hi) + 1e-9, step)
    best_d = np.full(views.shape[2:4], np.nan, np.float32)
    best_c = np.full(views.shape[2:4], -1.0, np.float32)
    for shift in candidates:
        parts = []
        if H > 1:
            dh, chh = epi_orientation(
                _shift_stack(views[cv], shift, ratio, "h"), 0, 2, inner, outer, at=ch
            )
            parts.append((dh + shift, chh, dh))
        if V > 1:
            dv, cvv = epi_orientation(
                _shift_stack(views[:, ch], shift, ratio, "v"), 0, 1, inner, outer, at=cv
            )
            parts.append((dv / ratio + shift, cvv, dv / ratio))
        for d, c, residual in parts:
            better = (np.abs(residual) <= 1.0) & (c > best_c)
            best_d[better] = d[better]
            best_c[better] = c[better]
    return Estimate(
        best_d,
        np.clip(best_c, 0, 1),
        method="st-refocus",
        options={
            "disparity_range": list(disparity_range),
            "step": step,
            "inner": inner,
            "outer": outer,
        },
    )


def _double_epi(
    stack: np.ndarray,
    view_axis: int,
    space_axis: int,
    inner: float,
    outer: float,
    view_outer: float,
):
    """Both slopes of two overlaid EPI patterns from the second-order structure tensor.

    For I = f1(x + d1 h) + f2(x + d2 h): I_hh - (d1 + d2) I_xh + d1 d2 I_xx = 0, so the smallest
    eigenvector (e0, e1, e2) of the tensor of m = (I_xx, I_xh, I_hh) gives d1 d2 = e0/e2 and
    d1 + d2 = -e1/e2. Two overlaid patterns make the tensor rank 2 (λ1 ≈ 0 < λ2 ≤ λ3), one pattern
    rank 1 (λ1 ≈ λ2 ≈ 0). Returns (front, back, λ2/λ3, λ1/λ2) float32 [N, Y, X] (front >= back).
    """
    i_s = derivative(stack, inner, space_axis, (view_axis,))
    i_v = derivative(stack, inner, view_axis, (space_axis,))
    i_ss = derivative(i_s, inner, space_axis)
    i_sv = derivative(i_s, inner, view_axis)
    i_vv = derivative(i_v, inner, view_axis)
    m = [i_ss, i_sv, i_vv]
    tensor = np.empty(stack.shape[:3] + (3, 3), np.float32)
    for a in range(3):
        for b in range(a, 3):
            t = smooth((m[a] * m[b]).sum(-1), outer, (space_axis,))
            t = smooth(t, view_outer, (view_axis,))
            tensor[..., a, b] = tensor[..., b, a] = t
    values, vectors = np.linalg.eigh(tensor.reshape(-1, 3, 3).astype(np.float64))
    e = vectors[:, :, 0]  # eigenvector of the smallest eigenvalue
    with np.errstate(divide="ignore", invalid="ignore"):
        product = e[:, 0] / e[:, 2]
        total = -e[:, 1] / e[:, 2]
        root = np.sqrt(total**2 - 4.0 * product)
        second = values[:, 1] / np.maximum(values[:, 2], 1e-30)
        null = values[:, 0] / np.maximum(values[:, 1], 1e-30)
    shape = stack.shape[:3]
    front = ((total + root) / 2).reshape(shape).astype(np.float32)
    back = ((total - root) / 2).reshape(shape).astype(np.float32)
    return (
        front,
        back,
        second.reshape(shape).astype(np.float32),
        null.reshape(shape).astype(np.float32),
    )


def double_orientation(
    views,
    camera=None,
    *,
    inner: float = INNER_SCALE,
    outer: float = 1.5,
    view_outer: float = 0.5,
    min_second: float = 1e-3,
    max_null: float = 1e-2,
    color: bool = False,
) -> Estimate:
    """Two-layer disparity: layer 0 = the front pattern (mirror or glass surface), layer 1 = the
    pattern behind (the reflection or what the glass shows).

    A second layer is reported where the second-order tensor has rank 2: λ2/λ3 >= ``min_second``
    and λ1/λ2 <= ``max_null``, with real roots. Elsewhere layer 1 is invalid (NaN) and layer 0
    is the first-order structure-tensor estimate. Horizontal and vertical EPIs are merged by the
    smaller λ1/λ2. Centre view only; the smoothing along the 9 views is kept small
    (``view_outer``).
    """
    views = as_float(views, color)
    V, H = views.shape[:2]
    ratio = baseline_ratio(camera)
    cv, ch = V // 2, H // 2
    parts = []
    if H > 1:
        f, b, second, null = _double_epi(views[cv], 0, 2, inner, outer, view_outer)
        parts.append((f[ch], b[ch], second[ch], null[ch]))
    if V > 1:
        f, b, second, null = _double_epi(views[:, ch], 0, 1, inner, outer, view_outer)
        parts.append((f[cv] / ratio, b[cv] / ratio, second[cv], null[cv]))
    nulls = np.stack([np.nan_to_num(p[3], nan=np.inf) for p in parts])
    best = np.argmin(nulls, axis=0)[None]
    pick = lambda k: np.take_along_axis(np.stack([p[k] for p in parts]), best, 0)[0]  # noqa: E731
    front, back, second, null = pick(0), pick(1), pick(2), pick(3)
    valid = (second >= min_second) & (null <= max_null) & np.isfinite(front) & np.isfinite(back)
    single = structure_tensor(views, camera, inner=inner)
    confidence = np.clip(1.0 - null / max_null, 0, 1)
    layer0 = np.where(valid, front, single.disparity).astype(np.float32)
    layer1 = np.where(valid, back, np.nan).astype(np.float32)
    options = {
        "inner": inner,
        "outer": outer,
        "view_outer": view_outer,
        "min_second": min_second,
        "max_null": max_null,
    }
    return Estimate(
        layer0,
        np.where(valid, confidence, single.confidence).astype(np.float32),
        layers={1: layer1},
        layer_valid={1: valid},
        method="double",
        options=options,
    )
