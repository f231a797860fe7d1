"""Micro-lens lattices re-fitted on the raw by ring folds: where the micro-images really are.

A calibration file gives the lattice of the sensor it was made for; a crop of that sensor, a
file in another convention or a lens array that moved since need the lattice re-fitted from
the image. The micro-image borders carry edge energy in every raw, devignetted or not (the
image jumps from one micro-image to the next; a vignetted rim or a white image falls off
there), so the edge energy averaged over a window around every assumed lens centre — the
*fold* — shows a ring of the micro-image diameter wherever the lattice is right (with its
neighbours' rings around it), displaced by the lattice's error where it is not. The same pattern
of rings matched against the fold (normalised cross-correlation, sub-pixel by a parabola through
the peak) gives that displacement; folds of
``tiles × tiles`` parts of the image give it locally, and a least-squares affine fit of the
local displacements refines the bases (pitch, rotation, shear) as well as the origin. The
residual is the RMS of the local displacements that the fitted lattice leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lfsynth.capture.lattice import lattice_points

#: Most lens windows averaged into one fold (a random, seeded subset beyond it).
MAX_FOLDED_LENSES = 1500
#: Fewest lenses a tile's fold averages (fewer tiles otherwise): a real raw's texture inside the
#: micro-images averages out only over about a hundred (the R42 crop's 530 lenses make 2×2 tiles).
MIN_TILE_LENSES = 100


@dataclass(frozen=True)
class GridFit:
    """A lattice fitted to a raw.

    Attributes:
        origin_xy: float64 [2] centre (x, y) of lens (0, 0) (px, image frame).
        basis: float64 [2, 2] columns: the sensor vectors (px) of one lattice step in a and b.
        shift_px: float64 [2] the fitted origin minus the initial one (px).
        residual_px: RMS of the local displacements the fitted lattice leaves (px).
        score: normalised cross-correlation of the whole fold with the ring (0-1; a real R42
            raw gives about 0.65, a wrong lattice below 0.3).
        tiles: local folds used for the fit.
    """

    origin_xy: np.ndarray
    basis: np.ndarray
    shift_px: np.ndarray
    residual_px: float
    score: float
    tiles: int

    def to_dict(self) -> dict:
        return {
            "origin_xy": self.origin_xy.tolist(),
            "basis_px": self.basis.tolist(),
            "shift_px": self.shift_px.tolist(),
            "residual_px": self.residual_px,
            "score": self.score,
            "tiles": self.tiles,
            "pitch_px": [
                float(np.linalg.norm(self.basis[:, 0])),
                float(np.linalg.norm(self.basis[:, 1])),
            ],
            "rotation_deg": math.degrees(math.atan2(self.basis[1, 0], self.basis[0, 0])),
        }


def edge_energy(gray: np.ndarray) -> np.ndarray:
    """float32 [H, W] gradient magnitude (Sobel of the image smoothed by σ = 1 px)."""
    import cv2

    smooth = cv2.GaussianBlur(np.asarray(gray, np.float32), (0, 0), 1.0)
    return np.hypot(cv2.Sobel(smooth, cv2.CV_32F, 1, 0), cv2.Sobel(smooth, cv2.CV_32F, 0, 1))


def fold(energy: np.ndarray, centres: np.ndarray, half: int, seed: int = 0) -> np.ndarray:
    """float32 [2·half + 1, 2·half + 1] mean of ``energy`` over windows centred on ``centres``
    ([K, 2] x, y; bilinear, so sub-pixel centres fold exactly)."""
    from scipy.ndimage import map_coordinates

    if len(centres) > MAX_FOLDED_LENSES:
        centres = centres[
            np.random.default_rng(seed).choice(len(centres), MAX_FOLDED_LENSES, replace=False)
        ]
    oy, ox = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float64)
    total = np.zeros(oy.shape)
    for chunk in np.array_split(centres, max(1, len(centres) // 200)):
        ys = chunk[:, 1, None, None] + oy[None]
        xs = chunk[:, 0, None, None] + ox[None]
        total += (
            map_coordinates(energy, [ys.ravel(), xs.ravel()], order=1, mode="nearest")
            .reshape(len(chunk), *oy.shape)
            .sum(axis=0)
        )
    return (total / max(len(centres), 1)).astype(np.float32)


def ring_template(
    radius: float, half: int, basis: np.ndarray | None = None, width: float = 1.5
) -> np.ndarray:
    """float32 [2·half + 1]² zero-mean pattern of rings of ``radius`` px (Gaussian profile of
    σ = ``width``): one at the centre, and one at every lattice point of ``basis`` (columns, px)
    whose ring reaches the window — micro-images touch, so the neighbours' rings are part of the
    pattern a fold shows (a lone ring would be pulled towards them)."""
    oy, ox = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float64)
    pattern = np.zeros(oy.shape)
    steps = (
        [np.zeros(2)]
        if basis is None
        else [basis @ np.array([a, b], float) for a in range(-3, 4) for b in range(-3, 4)]
    )
    for p in steps:
        if np.abs(p).max() <= half + radius + 3 * width:
            pattern = np.maximum(
                pattern, np.exp(-((np.hypot(ox - p[0], oy - p[1]) - radius) ** 2) / (2 * width**2))
            )
    return (pattern - pattern.mean()).astype(np.float32)


def ring_offset(
    folded: np.ndarray, radius: float, basis: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Where the ring pattern (:func:`ring_template`) sits in a fold, from its centre: float64 [2]
    (dx, dy) px, sub-pixel, and the correlation score at the peak."""
    import cv2

    half = int(math.ceil(radius + 4.5))
    template = ring_template(radius, half, basis)
    scores = cv2.matchTemplate(folded, template, cv2.TM_CCOEFF_NORMED)
    iy, ix = np.unravel_index(int(np.argmax(scores)), scores.shape)

    def vertex(a, b, c):
        denominator = a - 2 * b + c
        return 0.0 if denominator >= 0 else 0.5 * (a - c) / denominator

    fx = (
        vertex(scores[iy, ix - 1], scores[iy, ix], scores[iy, ix + 1])
        if 0 < ix < scores.shape[1] - 1
        else 0.0
    )
    fy = (
        vertex(scores[iy - 1, ix], scores[iy, ix], scores[iy + 1, ix])
        if 0 < iy < scores.shape[0] - 1
        else 0.0
    )
    centre = (np.array(scores.shape[::-1], np.float64) - 1) / 2
    return np.array([ix + fx, iy + fy]) - centre, float(scores[iy, ix])


def _tile_count(centres: np.ndarray, tiles: int) -> int:
    """Local folds per axis: ``tiles``, fewer where a tile would hold fewer than
    :data:`MIN_TILE_LENSES` lenses."""
    n = tiles
    while n > 1 and len(centres) / (n * n) < MIN_TILE_LENSES:
        n -= 1
    return n


def _local_offsets(
    energy: np.ndarray, centres: np.ndarray, n: int, half: int, radius: float, basis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The ring's displacement in the fold of each of ``n × n`` tiles of the image (tiles with
    fewer than 5 lenses are skipped): float64 [T, 2] tile centres (x, y) and [T, 2] offsets."""
    H, W = energy.shape
    points, offsets = [], []
    edges_x, edges_y = np.linspace(0, W, n + 1), np.linspace(0, H, n + 1)
    for i in range(n):
        for j in range(n):
            inside = (
                (centres[:, 0] >= edges_x[j])
                & (centres[:, 0] < edges_x[j + 1])
                & (centres[:, 1] >= edges_y[i])
                & (centres[:, 1] < edges_y[i + 1])
            )
            if inside.sum() < 5:
                continue
            local, _ = ring_offset(fold(energy, centres[inside], half), radius, basis)
            points.append(centres[inside].mean(axis=0))
            offsets.append(local)
    return np.array(points), np.array(offsets)


def _affine_correction(
    points: np.ndarray, offsets: np.ndarray, origin: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares ``δ = t + A (x - origin)`` of the local displacements: t [2], A [2, 2]
    and the RMS of what it leaves (px)."""
    design = np.column_stack([np.ones(len(points)), points - origin])
    solution, *_ = np.linalg.lstsq(design, offsets, rcond=None)
    t, A = solution[0], solution[1:].T
    residual = float(np.sqrt(np.mean(np.sum((offsets - design @ solution) ** 2, axis=1))))
    return t, A, residual


def fit_lattice(
    gray: np.ndarray,
    origin_xy,
    basis: np.ndarray,
    *,
    ring_radius: float | None = None,
    tiles: int = 3,
    iterations: int = 3,
) -> GridFit:
    """Refine a lattice (lens (0, 0) at ``origin_xy``, bases ``basis`` [2, 2] columns, px) on a
    grey image ``gray`` float [H, W] (see the module docstring). The initial origin may be off by
    any amount: the global fold finds the nearest ring; the bases must be within a few per cent.

    Args:
        ring_radius: radius of a micro-image (px); default half the shorter basis vector.
        tiles: local folds per axis for the bases (fewer where a tile would hold fewer than
            :data:`MIN_TILE_LENSES` lenses).
    """
    H, W = gray.shape
    energy = edge_energy(gray)
    basis = np.asarray(basis, np.float64).copy()
    origin = np.asarray(origin_xy, np.float64).copy()
    pitch = float(min(np.linalg.norm(basis[:, 0]), np.linalg.norm(basis[:, 1])))
    radius = 0.5 * pitch if ring_radius is None else float(ring_radius)
    ring_half = int(math.ceil(radius + 4.5))
    local_half = ring_half + int(math.ceil(0.2 * pitch))
    start = origin.copy()
    score = 0.0
    residual = float("nan")
    per_tile = max(1, tiles)
    for iteration in range(iterations):
        search = int(math.ceil(0.6 * pitch)) if iteration == 0 else int(math.ceil(0.2 * pitch))
        centres, _ = lattice_points(origin, basis, H, W, ring_half + search + 1)
        if len(centres) < 3:
            raise ValueError(
                f"only {len(centres)} micro-images of the calibration lie on the {W}x{H} raw: "
                "calibration and image do not match"
            )
        shift, score = ring_offset(fold(energy, centres, ring_half + search), radius, basis)
        origin = origin + shift
        # local displacements over tiles -> affine correction of origin and bases
        centres, _ = lattice_points(origin, basis, H, W, local_half + 1)
        n = _tile_count(centres, per_tile)
        if n < 2:
            residual = 0.0
            break
        points, offsets = _local_offsets(energy, centres, n, local_half, radius, basis)
        if len(points) < 3:
            residual = 0.0
            break
        t, A, residual = _affine_correction(points, offsets, origin)
        origin = origin + t
        basis = (np.eye(2) + A) @ basis
        per_tile = n
        if np.abs(t).max() < 0.01 and np.abs(A).max() < 1e-5:
            break
    return GridFit(origin, basis, origin - start, residual, score, per_tile * per_tile)
