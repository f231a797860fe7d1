"""Per-point scan noise from each station's range and incidence angle.

A terrestrial scanner measures range along its ray; its noise grows with range (a weaker
return) and depends on the incidence angle (the spot spreads, the return weakens). Along the
surface normal, which is what moves a ray-cast depth, a point's noise is modelled as

    σ_n(R, c) = (a + b·R) · c^γ,     R: range (m), c = |cos| of the incidence angle,

(``γ = 1`` for pure range noise: a displacement δ along the ray moves the point δ·c off its
surface). ``a, b, γ`` are fitted to each station's own scatter: the residual of every point's
neighbourhood from its least-squares plane, binned by range and incidence. A scan without a
scanner position gets its single noise figure (:func:`.scans.noise_sigma`) for every point.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from lfsynth.groundtruth.scans import Scan, local_scatter, noise_sigma


@dataclass(frozen=True)
class RangeNoise:
    """``σ_n = (a_m + b·R) · c**gamma`` (m), see the module docstring."""

    a_m: float
    b: float
    gamma: float

    def sigma(self, ranges_m: np.ndarray, cos_incidence: np.ndarray) -> np.ndarray:
        """float32 [N] 1-sigma along the normal (m) for ranges (m) and |cos| of incidence."""
        c = np.clip(np.abs(cos_incidence), 0.05, 1.0)
        return ((self.a_m + self.b * np.asarray(ranges_m)) * c**self.gamma).astype(np.float32)

    def report(self) -> dict:
        return {"a_m": self.a_m, "b_m_per_m": self.b, "gamma": self.gamma}


def fit_range_noise(
    scan: Scan, neighbors: int = 16, bins: tuple[int, int] = (5, 3)
) -> RangeNoise | None:
    """The station's :class:`RangeNoise`, fitted to its scatter in ``bins`` (range × incidence)
    quantile bins; None without a scanner position or with too few points (< 500)."""
    from scipy.optimize import least_squares

    if scan.origin is None or len(scan.points) < 500:
        return None
    index, variance, normals = local_scatter(scan.points, neighbors)
    rays = scan.points[index] - scan.origin
    ranges = np.linalg.norm(rays, axis=1)
    cos = np.abs(np.einsum("ij,ij->i", rays, normals)) / np.maximum(ranges, 1e-12)
    r_edges = np.quantile(ranges, np.linspace(0, 1, bins[0] + 1))
    c_edges = np.quantile(cos, np.linspace(0, 1, bins[1] + 1))
    r_bin = np.clip(np.searchsorted(r_edges, ranges, side="right") - 1, 0, bins[0] - 1)
    c_bin = np.clip(np.searchsorted(c_edges, cos, side="right") - 1, 0, bins[1] - 1)
    rows = []
    for i in range(bins[0]):
        for j in range(bins[1]):
            inside = (r_bin == i) & (c_bin == j)
            if inside.sum() >= 50:  # the median is robust to curvature and stray neighbourhoods
                rows.append(
                    (
                        np.median(ranges[inside]),
                        np.median(cos[inside]),
                        np.sqrt(np.median(variance[inside])),
                    )
                )
    if len(rows) < 3:
        return None
    r, c, s = (np.array(col) for col in zip(*rows))
    s = np.maximum(s, 1e-9)

    def residual(p):
        return np.log(np.maximum(p[0] + p[1] * r, 1e-12) * np.clip(c, 0.05, 1.0) ** p[2]) - np.log(
            s
        )

    start = np.array([float(np.median(s)), 0.0, 0.0])
    fit = least_squares(residual, start, bounds=([0.0, 0.0, -1.0], [np.inf, np.inf, 2.0]))
    return RangeNoise(float(fit.x[0]), float(fit.x[1]), float(fit.x[2]))


def with_point_sigma(scan: Scan, model: RangeNoise | None) -> Scan:
    """The point-cloud scan with ``sigma`` per point: ``model`` (:func:`fit_range_noise`) at
    each point's range and incidence from its scanner, or the scan's single noise figure where
    there is no model or no scanner position. Needs unit normals."""
    if scan.is_mesh:
        return scan
    if model is None or scan.origin is None or scan.normals is None:
        return replace(scan, sigma=np.full(len(scan.points), noise_sigma(scan.points), np.float32))
    rays = scan.points - scan.origin
    ranges = np.linalg.norm(rays, axis=1)
    cos = np.einsum("ij,ij->i", rays, scan.normals) / np.maximum(ranges, 1e-12)
    return replace(scan, sigma=model.sigma(ranges, cos))
