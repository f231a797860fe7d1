"""Per micro-lens virtual depth of a focused plenoptic raw, and which lenses are which type.

**Patch size from neighbouring micro-images.** A point at virtual depth ν is imaged by lens k
(centre ``c_k``, pitch ``D``) at ``s = c_k ∓ (X − c_k)/ν``: inverted (``−``) when the main
lens's image lies in front of the micro-lens array (Keplerian), upright (``+``) when it would
lie behind it (Galilean, as in Raytrix cameras: the real R42 raw shows it). The neighbour
``j = k + D·e`` (``e`` a unit lattice direction) then shows the point ``P = D/ν`` px further
along ``±e`` relative to its own centre. Which of the two the camera is is decided from the
raw: the sign whose neighbour comparisons match better (:func:`micro_image_orientation`).
For every candidate ``P`` each pair of neighbours is compared over a disc of points half-way
between the two positions (``c_k − σ·P·e/2 + w`` against ``c_j + σ·P·e/2 + w``, σ = ±1): one minus
their normalised cross-correlation, which neither a lens type's sharpness, vignetting nor gain
changes. A lens takes the ``P`` of the lowest mean cost over its textured pairs (refined by a
parabola); lenses without texture or without a clear minimum are filled from their neighbours,
and a median over each lens and its six neighbours smooths the map.

**Lens types from the data.** Each type of micro-lens is sharp over its own virtual-depth range.
The relative sharpness of a lens (Laplacian energy over contrast, against its neighbours, which
are of the other types) is averaged per lattice class ``(a − b) mod 3`` and per type's depth
range; the assignment of classes to types that makes each type sharpest in its own range wins.
A crop's calibration cannot say which class is which, since its offset belongs to the full
sensor.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np

#: Neighbour steps (a, b) compared: one of each opposite pair (the cost is symmetric).
PAIR_STEPS = ((1, 0), (0, 1), (-1, 1))
#: Most points per comparison window (a regular subset beyond it).
MAX_WINDOW_POINTS = 64
#: Grey-level standard deviation below which a window holds no texture (0-1 image, σ = 1 px blur).
TEXTURE_STD = 0.004


@dataclass(frozen=True)
class LensSet:
    """The lenses compared.

    Attributes:
        centres: float64 [K, 2] lens centres (x, y, px).
        lattice: int64 [K, 2] their lattice indices (a, b).
        basis: float64 [2, 2] columns: the sensor vectors (px) of one lattice step in a and b.
        usable_radius: radius (px) of the part of a micro-image that holds image.
    """

    centres: np.ndarray
    lattice: np.ndarray
    basis: np.ndarray
    usable_radius: float

    def subset(self, index: np.ndarray) -> LensSet:
        return LensSet(self.centres[index], self.lattice[index], self.basis, self.usable_radius)


def neighbours(lattice: np.ndarray) -> np.ndarray:
    """int64 [K, 6] indices of each lens's six lattice neighbours (-1 where absent)."""
    index = {tuple(ab): k for k, ab in enumerate(lattice.tolist())}
    steps = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, -1), (-1, 1))
    return np.array(
        [[index.get((a + da, b + db), -1) for da, db in steps] for a, b in lattice.tolist()],
        np.int64,
    ).reshape(len(lattice), 6)


def _window(radius: float) -> np.ndarray:
    """float64 [N, 2] points of a disc of ``radius`` px (1 px grid, thinned to at most
    :data:`MAX_WINDOW_POINTS`)."""
    r = max(radius, 1.0)
    step = max(1.0, math.sqrt(math.pi * r * r / MAX_WINDOW_POINTS))
    ticks = np.arange(-r, r + 1e-9, step)
    xs, ys = np.meshgrid(ticks - ticks.mean(), ticks - ticks.mean())
    keep = xs**2 + ys**2 <= r * r
    return np.stack([xs[keep], ys[keep]], 1)


def pair_costs(
    gray: np.ndarray, lenses: LensSet, candidates: np.ndarray, sign: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Cost of every candidate patch size for every lens: float64 [C, K] mean of ``1 − NCC``
    over the lens's textured neighbour pairs (NaN without one), and int64 [K] their count.
    ``sign`` +1: micro-images inverted (Keplerian), −1: upright (Galilean)."""
    import cv2
    from scipy.ndimage import map_coordinates

    centres, lattice, basis = lenses.centres, lenses.lattice, lenses.basis
    usable_radius = lenses.usable_radius
    smooth = cv2.GaussianBlur(np.asarray(gray, np.float32), (0, 0), 1.0)
    index = {tuple(ab): k for k, ab in enumerate(lattice.tolist())}
    total = np.zeros((len(candidates), len(centres)))
    count = np.zeros((len(candidates), len(centres)))
    pairs_per_lens = np.zeros(len(centres), np.int64)
    for step in PAIR_STEPS:
        k = np.array(
            [i for i, (a, b) in enumerate(lattice.tolist()) if (a + step[0], b + step[1]) in index],
            np.int64,
        )
        if not len(k):
            continue
        j = np.array([index[(a + step[0], b + step[1])] for a, b in lattice[k].tolist()], np.int64)
        vector = basis @ np.asarray(step, np.float64)
        e = sign * vector / np.linalg.norm(vector)
        for ci, P in enumerate(candidates):
            w = _window(min(usable_radius - P / 2.0, 0.3 * np.linalg.norm(vector)))
            here = centres[k, None, :] - P / 2.0 * e + w[None]
            there = centres[j, None, :] + P / 2.0 * e + w[None]
            a = map_coordinates(
                smooth, [here[..., 1].ravel(), here[..., 0].ravel()], order=1, mode="nearest"
            ).reshape(len(k), len(w))
            b = map_coordinates(
                smooth, [there[..., 1].ravel(), there[..., 0].ravel()], order=1, mode="nearest"
            ).reshape(len(k), len(w))
            a = a - a.mean(axis=1, keepdims=True)
            b = b - b.mean(axis=1, keepdims=True)
            sa, sb = np.sqrt((a * a).mean(axis=1)), np.sqrt((b * b).mean(axis=1))
            textured = (sa > TEXTURE_STD) & (sb > TEXTURE_STD)
            cost = 1.0 - (a * b).mean(axis=1) / np.maximum(sa * sb, 1e-12)
            for lens in (k, j):
                np.add.at(total[ci], lens[textured], cost[textured])
                np.add.at(count[ci], lens[textured], 1)
        pairs_per_lens[k] += 1
        pairs_per_lens[j] += 1
    with np.errstate(invalid="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return mean, count.min(axis=0).astype(np.int64)


def micro_image_orientation(
    gray: np.ndarray, lenses: LensSet, candidates: np.ndarray, most: int = 400
) -> tuple[int, dict]:
    """+1 when the micro-images are inverted (Keplerian), −1 when upright (Galilean): the sign
    whose best neighbour comparisons cost less, over at most ``most`` lenses near the image
    centre (1 px candidate steps); and the two median costs."""
    centres = lenses.centres
    order = np.argsort(np.linalg.norm(centres - centres.mean(axis=0), axis=1))[:most]
    coarse = np.arange(np.min(candidates), np.max(candidates) + 1e-9, 1.0)
    medians = {}
    for sign in (1, -1):
        costs, _ = pair_costs(gray, lenses.subset(order), coarse, sign)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            medians[sign] = float(np.nanmedian(np.nanmin(costs, axis=0)))
    sign = 1 if not medians[-1] < medians[1] else -1
    return sign, {"keplerian_cost": round(medians[1], 4), "galilean_cost": round(medians[-1], 4)}


def estimate_patch_sizes(
    gray: np.ndarray,
    lenses: LensSet,
    candidates: np.ndarray,
    sign: int = 1,
    min_pairs: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """float64 [K] patch size per lens (px) and bool [K] where it was measured (the rest are
    filled from neighbours); see the module docstring."""
    candidates = np.asarray(candidates, np.float64)
    costs, pairs = pair_costs(gray, lenses, candidates, sign)
    best = np.nanargmin(np.where(np.isnan(costs), np.inf, costs), axis=0)
    K = len(lenses.centres)
    rows = np.arange(K)
    lowest = costs[best, rows]
    # parabola through the minimum and its neighbours
    refined = candidates[best].copy()
    inner = (best > 0) & (best < len(candidates) - 1)
    a, b, c = (
        costs[np.maximum(best - 1, 0), rows],
        lowest,
        costs[np.minimum(best + 1, len(candidates) - 1), rows],
    )
    denominator = a - 2 * b + c
    ok = inner & np.isfinite(denominator) & (denominator > 1e-9)
    step = np.diff(candidates).mean() if len(candidates) > 1 else 0.0
    refined[ok] += step * np.clip(0.5 * (a[ok] - c[ok]) / denominator[ok], -0.5, 0.5)
    # a clear minimum: well below the lens's median cost
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # lenses without a textured pair
        typical = np.nanmedian(costs, axis=0)
    measured = (
        (pairs >= min_pairs) & np.isfinite(lowest) & (typical - lowest > 0.1) & (lowest < 0.5)
    )
    return fill_and_smooth(refined, measured, neighbours(lenses.lattice)), measured


def fill_and_smooth(
    values: np.ndarray, measured: np.ndarray, neighbour_index: np.ndarray, rounds: int = 50
) -> np.ndarray:
    """``values`` with unmeasured lenses filled by the median of measured (then filled)
    neighbours, round by round, then a median over each lens and its six neighbours. Lenses no
    round reaches take the median of all measured values."""
    out = np.where(measured, values, np.nan)
    for _ in range(rounds):
        missing = np.isnan(out)
        if not missing.any():
            break
        around = np.where(neighbour_index >= 0, out[np.maximum(neighbour_index, 0)], np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # lenses with no filled neighbour yet
            fill = np.nanmedian(np.where(missing[:, None], around, np.nan), axis=1)
        newly = missing & np.isfinite(fill)
        if not newly.any():
            break
        out[newly] = fill[newly]
    out[np.isnan(out)] = np.nanmedian(values[measured]) if measured.any() else np.nanmedian(values)
    stacked = np.concatenate(
        [out[:, None], np.where(neighbour_index >= 0, out[np.maximum(neighbour_index, 0)], np.nan)],
        axis=1,
    )
    return np.nanmedian(stacked, axis=1)


def sharpness(gray: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """float64 [K] Laplacian energy over contrast in the central disc of each micro-image."""
    import cv2
    from scipy.ndimage import map_coordinates

    image = np.asarray(gray, np.float32)
    laplacian = np.abs(cv2.Laplacian(image, cv2.CV_32F, ksize=3))
    w = _window(radius)
    ys, xs = (
        (centres[:, None, 1] + w[None, :, 1]).ravel(),
        (centres[:, None, 0] + w[None, :, 0]).ravel(),
    )
    lap = map_coordinates(laplacian, [ys, xs], order=1, mode="nearest").reshape(
        len(centres), len(w)
    )
    values = map_coordinates(image, [ys, xs], order=1, mode="nearest").reshape(len(centres), len(w))
    return lap.mean(axis=1) / np.maximum(values.std(axis=1), 1e-6)


def identify_types(
    gray: np.ndarray,
    centres: np.ndarray,
    lattice: np.ndarray,
    virtual_depth: np.ndarray,
    measured: np.ndarray,
    depth_ranges: list[tuple[float, float]],
    radius: float,
    min_lenses: int = 10,
    min_z: float = 3.0,
) -> tuple[list[int] | None, dict]:
    """Which lattice class ``(a − b) mod 3`` each lens type is: ``classes[t]`` for type ``t``, or
    None where the raw cannot tell; and the evidence (mean relative log-sharpness per class and
    type range, the margin of the best assignment over the second and its z-score).

    In the depth range of type ``t`` the lenses of type ``t`` should be the sharpest and those of
    the type whose range lies furthest (types ordered by depth) the least sharp: an assignment
    scores ``Σ (1 − |t' − t|) · sharpness[class of t', range t]`` over the ranges that hold
    ``min_lenses`` measured lenses of every class. It is taken only when it beats the second best
    by ``min_z`` standard errors."""
    n = len(depth_ranges)
    if n != 3:
        return None, {"reason": f"{n} lens type(s)"}
    log_sharp = np.log(np.maximum(sharpness(gray, centres, radius), 1e-9))
    around = neighbours(lattice)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # lenses without neighbours
        relative = log_sharp - np.nanmean(
            np.where(around >= 0, log_sharp[np.maximum(around, 0)], np.nan), axis=1
        )
    cls = np.mod(lattice[:, 0] - lattice[:, 1], 3)
    rank = np.argsort(
        np.argsort([lo for lo, _ in depth_ranges])
    )  # type -> its place in depth order
    table = np.full((3, n), np.nan)
    error = np.full((3, n), np.nan)
    for t, (lo, hi) in enumerate(depth_ranges):
        band = measured & (virtual_depth >= lo) & (virtual_depth <= hi) & np.isfinite(relative)
        members = [relative[band & (cls == c)] for c in range(3)]
        if min(len(m) for m in members) >= min_lenses:
            table[:, t] = [m.mean() for m in members]
            error[:, t] = [m.std(ddof=1) / math.sqrt(len(m)) for m in members]
    usable = np.flatnonzero(np.isfinite(table).all(axis=0))
    evidence = {
        "relative_log_sharpness": [
            [None if not np.isfinite(v) else round(float(v), 4) for v in row] for row in table
        ],
        "ranges_used": usable.tolist(),
    }
    if not len(usable):
        evidence["reason"] = "no lens type's depth range holds enough textured lenses"
        return None, evidence

    def weights(p) -> np.ndarray:
        w = np.zeros((3, n))
        for t in usable:
            for other in range(n):
                w[p[other], t] += 1.0 - abs(int(rank[other]) - int(rank[t]))
        return w

    scored = sorted(
        ((float(np.nansum(weights(p) * table)), p) for p in itertools.permutations(range(3))),
        reverse=True,
    )
    margin = scored[0][0] - scored[1][0]
    spread = math.sqrt(
        float(np.nansum((weights(scored[0][1]) - weights(scored[1][1])) ** 2 * error**2))
    )
    z = margin / max(spread, 1e-12)
    evidence.update(
        {"margin": round(margin, 4), "z": round(z, 2), "classes_of_types": list(scored[0][1])}
    )
    if z < min_z:
        evidence["reason"] = (
            f"the best assignment of lens types is only {z:.1f} standard errors ahead of the next "
            f"(at least {min_z:g} needed)"
        )
        return None, evidence
    return list(scored[0][1]), evidence
