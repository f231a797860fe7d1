"""The one micro-lens lattice model of lfsynth: Lytro (hexagonal), square-array and Raytrix
lens grids, and its calibration from the micro-image centres of a white image.

A lattice is an origin and two basis vectors on the sensor (px, OpenCV convention: pixel centre
at 0.0). :class:`LensLattice` parameterises it by pitch, rotation and tiling and labels its
lenses by row and column (``(i, j)``). Hexagonal (Lytro's ``hexUniformRowMajor``): rows of
lenslets run along the lattice's x axis, alternate rows shifted by half a pitch. The centre of
lenslet ``(i, j)`` is

    c(i, j) = offset + R(rotation) · [pitch · (j + ½·parity(i)), pitch · (√3/2) · i]

with ``parity(i) = (i + row_shift) mod 2``. Square (lab cameras, e.g. a 300 µm array on
6.45 µm pixels): ``c(i, j) = offset + R(rotation) · [pitch · j, pitch · i]``.

:func:`lattice_points` enumerates any lattice given as origin and basis (columns, px) in its
axial indices ``(a, b)``: lens ``(a, b)`` sits at ``origin + a·basis[:, 0] + b·basis[:, 1]``;
:meth:`LensLattice.basis` gives those vectors of a :class:`LensLattice`, and the Raytrix
calibration (:mod:`.raytrix_calibration`) and the ring-fold fit on a raw (:mod:`.ring_fold`)
use the same form (their bases may be sheared by the fit).

Calibration (:func:`calibrate_white`) finds the micro-image centres of a white image (peaks of
the smoothed image, refined to sub-pixel by intensity centroids), tells the tiling from the
nearest-neighbour directions (six-fold or four-fold symmetry), takes the rotation and pitch
from them, indexes every centre on the lattice and fits offset, rotation and pitch by least
squares, dropping centres off by more than 0.3 pitch.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import StrEnum

import numpy as np

from lfsynth.core.errors import InputError

SQRT3_2 = math.sqrt(3.0) / 2.0


class Tiling(StrEnum):
    """How the micro-lenses tile the sensor (the text written to provenance)."""

    HEX = "hex"
    SQUARE = "square"


@dataclass(frozen=True)
class LensLattice:
    """A hexagonal or square micro-lens lattice on a ``height × width`` sensor.

    Attributes:
        pitch_px: lens spacing along a row (px).
        rotation_rad: angle of the rows against the sensor x axis.
        offset_xy: the lattice origin in sensor pixels: the centre of lens (0, 0) when row 0 is
            unshifted (``row_shift`` 0), else half a pitch along the row before it.
        rows, cols: lenses per column and per row.
        row_shift: 0 if row 0 is unshifted, 1 if row 0 is shifted by half a pitch (calibration
            labels so that lens (0, 0) is the leftmost of the top two rows, in an unshifted row
            — row 0 or row 1).
        height, width: sensor size (px).
        tiling: :class:`Tiling` (``"hex"`` or ``"square"``; ``row_shift`` is 0 and unused for
            square lattices).
    """

    pitch_px: float
    rotation_rad: float
    offset_xy: tuple
    rows: int
    cols: int
    row_shift: int = 0
    height: int = 0
    width: int = 0
    tiling: Tiling = Tiling.HEX

    def __post_init__(self):
        object.__setattr__(self, "tiling", Tiling(self.tiling))

    def to_dict(self) -> dict:
        doc = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}
        doc["tiling"] = str(self.tiling)
        return doc

    @classmethod
    def from_dict(cls, doc: dict) -> LensLattice:
        return cls(
            float(doc["pitch_px"]),
            float(doc["rotation_rad"]),
            tuple(float(v) for v in doc["offset_xy"]),
            int(doc["rows"]),
            int(doc["cols"]),
            int(doc.get("row_shift", 0)),
            int(doc.get("height", 0)),
            int(doc.get("width", 0)),
            str(doc.get("tiling", "hex")),
        )

    @property
    def row_spacing(self) -> float:
        """Distance between lens rows (px): pitch·√3/2 (hexagonal) or the pitch (square)."""
        return self.pitch_px * (SQRT3_2 if self.tiling == Tiling.HEX else 1.0)

    @property
    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        return np.array([[c, -s], [s, c]])

    def basis(self) -> np.ndarray:
        """float64 [2, 2] whose columns are the sensor vectors (px) of one axial step: along a
        row, and to the next row (half a pitch on, for hexagonal lattices)."""
        half, rise = (0.5, SQRT3_2) if self.tiling == Tiling.HEX else (0.0, 1.0)
        return self.rotation @ (self.pitch_px * np.array([[1.0, half], [0.0, rise]]))

    def lattice(self, i, j) -> np.ndarray:
        """float64 [..., 2] lattice-frame position (px, unrotated) of lens (i, j)."""
        i, j = np.asarray(i, np.float64), np.asarray(j, np.float64)
        if self.tiling == Tiling.SQUARE:
            return np.stack([self.pitch_px * j, self.pitch_px * i], axis=-1)
        parity = np.mod(i + self.row_shift, 2)
        return np.stack([self.pitch_px * (j + 0.5 * parity), self.pitch_px * SQRT3_2 * i], axis=-1)

    def centres(self, i=None, j=None) -> np.ndarray:
        """float64 [rows, cols, 2] sensor positions (x, y) of all lens centres (or of ``i, j``)."""
        if i is None:
            i, j = np.meshgrid(np.arange(self.rows), np.arange(self.cols), indexing="ij")
        return self.lattice(i, j) @ self.rotation.T + np.asarray(self.offset_xy)

    def nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For sensor points [N, 2]: the nearest lens's (i, j) (int64, may lie outside the grid)
        and the offset from its centre in the lattice frame (float64 [N, 2], px)."""
        q = (np.asarray(xy, np.float64) - np.asarray(self.offset_xy)) @ self.rotation
        if self.tiling == Tiling.SQUARE:
            i = np.round(q[:, 1] / self.pitch_px).astype(np.int64)
            j = np.round(q[:, 0] / self.pitch_px).astype(np.int64)
            return i, j, q - self.lattice(i, j)
        i0 = np.floor(q[:, 1] / (self.pitch_px * SQRT3_2)).astype(np.int64)
        best_d = np.full(len(q), np.inf)
        best = np.zeros((len(q), 2), np.int64)
        best_off = np.zeros((len(q), 2))
        for di in (0, 1):
            i = i0 + di
            parity = np.mod(i + self.row_shift, 2)
            j = np.round(q[:, 0] / self.pitch_px - 0.5 * parity).astype(np.int64)
            off = q - self.lattice(i, j)
            d = np.einsum("nk,nk->n", off, off)
            better = d < best_d
            best_d[better], best[better] = d[better], np.stack([i, j], 1)[better]
            best_off[better] = off[better]
        return best[:, 0], best[:, 1], best_off

    def points_inside(
        self, height: int, width: int, margin_px: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """:func:`lattice_points` of this lattice (axial indices, lens (0, 0) at the origin)."""
        origin = np.asarray(self.offset_xy, np.float64)
        if self.tiling == Tiling.HEX and self.row_shift:
            origin = origin + self.rotation @ [0.5 * self.pitch_px, 0.0]
        return lattice_points(origin, self.basis(), height, width, margin_px)


def lattice_points(
    origin_xy, basis: np.ndarray, height: int, width: int, margin_px: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Lattice points at least ``margin_px`` inside a ``height × width`` image: float64 [K, 2]
    centres (x, y) and int64 [K, 2] lattice indices (a, b) of the lattice with lens (0, 0) at
    ``origin_xy`` and bases ``basis`` (columns, px)."""
    origin = np.asarray(origin_xy, np.float64)
    corners = np.array([[0, 0], [width, 0], [0, height], [width, height]], float) - origin
    ab = np.linalg.solve(basis, corners.T).T
    lo, hi = np.floor(ab.min(axis=0)) - 1, np.ceil(ab.max(axis=0)) + 1
    a, b = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    lattice = np.stack([a.ravel(), b.ravel()], 1).astype(np.int64)
    centres = origin + lattice @ np.asarray(basis).T
    m = margin_px
    keep = (
        (centres[:, 0] >= m)
        & (centres[:, 1] >= m)
        & (centres[:, 0] <= width - 1 - m)
        & (centres[:, 1] <= height - 1 - m)
    )
    return centres[keep], lattice[keep]


# ----- calibration from a white image ------------------------------------------------------
def micro_image_centres(white: np.ndarray, pitch_guess: float | None = None) -> np.ndarray:
    """float64 [N, 2] sub-pixel centres (x, y) of the bright micro-images of a white image."""
    import cv2

    img = np.asarray(white, np.float32)
    if img.ndim == 3:
        img = img.mean(axis=2)
    img = img / max(float(np.percentile(img, 99.5)), 1e-12)
    if pitch_guess is None:
        pitch_guess = _pitch_from_spectrum(img)
    sigma = max(pitch_guess / 4.0, 1.0)
    smooth = cv2.GaussianBlur(img, (0, 0), sigma)
    k = max(int(round(pitch_guess * 0.6)) | 1, 3)
    peaks = (smooth == cv2.dilate(smooth, np.ones((k, k), np.uint8))) & (
        smooth > 0.3 * smooth.max()
    )
    ys, xs = np.nonzero(peaks)
    # centroid refinement of the raw intensities in a window of ~half a pitch
    r = max(int(pitch_guess * 0.35), 1)
    oy, ox = np.mgrid[-r : r + 1, -r : r + 1]
    keep = (ys >= r) & (xs >= r) & (ys < img.shape[0] - r) & (xs < img.shape[1] - r)
    ys, xs = ys[keep], xs[keep]
    patches = img[ys[:, None, None] + oy, xs[:, None, None] + ox]
    w = np.clip(patches - patches.min(axis=(1, 2), keepdims=True), 0, None)
    total = np.maximum(w.sum(axis=(1, 2)), 1e-12)
    cx = xs + (w * ox).sum(axis=(1, 2)) / total
    cy = ys + (w * oy).sum(axis=(1, 2)) / total
    return np.stack([cx, cy], axis=1)


def _pitch_from_spectrum(img: np.ndarray) -> float:
    """Lens pitch (px) from the strongest peak of the white image's power spectrum."""
    size = min(img.shape[0], img.shape[1], 512)
    patch = img[:size, :size] - img[:size, :size].mean()
    power = np.abs(np.fft.fftshift(np.fft.fft2(patch))) ** 2
    c = size // 2
    yy, xx = np.mgrid[0:size, 0:size] - c
    radius = np.hypot(yy, xx)
    power[radius < 3] = 0
    peak = np.unravel_index(np.argmax(power), power.shape)
    frequency = radius[peak] / size  # cycles per px of the row spacing of the hexagonal lattice
    return float(1.0 / (frequency * SQRT3_2)) if frequency > 0 else 10.0


@dataclass(frozen=True)
class _Symmetry:
    """What the nearest-neighbour directions of the micro-image centres show."""

    tiling: Tiling
    pitch: float
    rotation: float
    six_fold: float
    four_fold: float


def _neighbour_symmetry(found: np.ndarray) -> _Symmetry:
    """Tiling, pitch and rotation from the directions to each centre's nearest neighbours."""
    from scipy.spatial import cKDTree

    tree = cKDTree(found)
    dist, idx = tree.query(found, k=7)
    vectors = (found[idx[:, 1:]] - found[:, None]).reshape(-1, 2)
    lengths = dist[:, 1:].ravel()
    # the nearest neighbours (a square grid's diagonals are √2 further)
    pitch = float(np.percentile(lengths, 25))
    near = np.abs(lengths - pitch) < 0.15 * pitch
    theta = np.arctan2(vectors[near, 1], vectors[near, 0])
    six, four = abs(np.mean(np.exp(6j * theta))), abs(np.mean(np.exp(4j * theta)))
    tiling = Tiling.HEX if six >= four else Tiling.SQUARE
    fold = 6 if tiling == Tiling.HEX else 4
    # circular mean on the 60° / 90° circle
    rotation = float(np.angle(np.mean(np.exp(fold * 1j * theta))) / fold)
    return _Symmetry(tiling, float(np.median(lengths[near])), rotation, six, four)


def _similarity_fit(
    found: np.ndarray, grid: LensLattice, reach: np.ndarray, radius: float
) -> LensLattice:
    """One least-squares step: offset, pitch and rotation from the centres within ``radius`` of
    the origin (``reach``) that lie within 0.3 pitch of a lens of ``grid``."""
    tiling, pitch = grid.tiling, grid.pitch_px
    i, j, off = grid.nearest(found)
    good = (np.linalg.norm(off, axis=1) < 0.3 * pitch) & (reach <= radius)
    i, j, pts = i[good], j[good], found[good]
    # least squares for offset, pitch, rotation: c = o + a*[u] + b*[perp u] (similarity)
    unit = LensLattice(1.0, 0.0, (0.0, 0.0), 1, 1, grid.row_shift, tiling=tiling)
    lat = unit.lattice(i, j)  # unit pitch, unrotated
    A = np.zeros((2 * len(pts), 4))
    A[0::2] = np.stack([lat[:, 0], -lat[:, 1], np.ones(len(pts)), np.zeros(len(pts))], 1)
    A[1::2] = np.stack([lat[:, 1], lat[:, 0], np.zeros(len(pts)), np.ones(len(pts))], 1)
    a, b, ox, oy = np.linalg.lstsq(A, pts.ravel(), rcond=None)[0]
    return LensLattice(
        float(np.hypot(a, b)),
        float(np.arctan2(b, a)),
        (float(ox), float(oy)),
        1,
        1,
        grid.row_shift,
        tiling=tiling,
    )


def _grown_fit(found: np.ndarray, symmetry: _Symmetry, H: int, W: int) -> LensLattice:
    """The lattice fitted on regions grown from the centre nearest the sensor centre outwards
    (10, 20, 40 … pitches, then all, twice), so a small error of the first pitch never
    mislabels far lenses."""
    pitch = symmetry.pitch
    # index every centre on the lattice around the one nearest the sensor centre
    origin = found[np.argmin(np.linalg.norm(found - [W / 2, H / 2], axis=1))]
    grid = LensLattice(pitch, symmetry.rotation, tuple(origin), 1, 1, tiling=symmetry.tiling)
    reach = np.linalg.norm(found - origin, axis=1)
    radius = 10.0 * pitch
    schedule = []
    while radius < reach.max():
        schedule.append(radius)
        radius *= 2.0
    for radius in schedule + [np.inf, np.inf]:
        grid = _similarity_fit(found, grid, reach, radius)
    return grid


def calibrate_white(white: np.ndarray, path: str = "white image") -> tuple[LensLattice, dict]:
    """Fit the lens lattice of a white image [H, W] (or [H, W, 3]), hexagonal or square as the
    micro-images' neighbour directions show.

    Returns the lattice and a report (tiling, centres found and used, RMS residual in px).

    Raises:
        InputError: too few micro-images, or no lattice fits them.
    """
    H, W = np.asarray(white).shape[:2]
    found = micro_image_centres(white)
    if len(found) < 30:
        raise InputError(path, f"only {len(found)} micro-images found: not a lenslet white image")
    symmetry = _neighbour_symmetry(found)
    tiling = symmetry.tiling
    grid = _grown_fit(found, symmetry, H, W)
    i, j, off = grid.nearest(found)
    residual = np.linalg.norm(off, axis=1)
    used = residual < 0.3 * grid.pitch_px
    if used.sum() < 0.8 * len(found):
        raise InputError(
            path,
            f"no {'hexagonal' if tiling == Tiling.HEX else 'square'} lattice fits the "
            f"micro-images ({int(used.sum())} of {len(found)} on the grid)",
        )
    i, j = i[used], j[used]
    if tiling == Tiling.SQUARE:
        grid = _canonical_square(grid, i, j, H, W)
    else:
        grid = _canonical_hex(grid, found[used], i, j, H, W)
    report = {
        "tiling": str(tiling),
        "symmetry": {
            "six_fold": round(float(symmetry.six_fold), 3),
            "four_fold": round(float(symmetry.four_fold), 3),
        },
        "centres_found": int(len(found)),
        "centres_used": int(used.sum()),
        "rms_px": float(np.sqrt(np.mean(residual[used] ** 2))),
        **grid.to_dict(),
    }
    return grid, report


def _canonical_square(grid: LensLattice, i: np.ndarray, j: np.ndarray, H: int, W: int):
    """Canonical labels of a square lattice: lens (0, 0) is the top left one."""
    i0 = int(i.min())
    base = np.asarray(grid.offset_xy) + grid.rotation @ grid.lattice(i0, int(j.min()))
    return LensLattice(
        grid.pitch_px,
        grid.rotation_rad,
        (float(base[0]), float(base[1])),
        int(i.max() - i0 + 1),
        int(j.max() - j.min() + 1),
        0,
        H,
        W,
        Tiling.SQUARE,
    )


def _canonical_hex(
    grid: LensLattice, centres: np.ndarray, i: np.ndarray, j: np.ndarray, H: int, W: int
) -> LensLattice:
    """Canonical labels of a hexagonal lattice: row 0 is the top row; lens (0, 0) is the
    leftmost lens of the top two rows and its row is unshifted (the convention the decoder's
    output lattice follows)."""
    i0 = int(i.min())
    lattice = grid.lattice(i, j)  # lattice frame
    first = {r: lattice[i == r, 0].min() for r in (i0, i0 + 1) if np.any(i == r)}
    start = min(first, key=first.get)
    shift = (start - i0) % 2
    origin_grid = np.array([first[start], grid.pitch_px * SQRT3_2 * i0])
    base = np.asarray(grid.offset_xy) + grid.rotation @ origin_grid
    canonical = LensLattice(
        grid.pitch_px, grid.rotation_rad, (float(base[0]), float(base[1])), 1, 1, shift
    )
    ci, cj, _ = canonical.nearest(centres)
    # lower rows reach further left (rotation, dark top corners): whole columns more
    if cj.min() < 0:
        base = base + grid.rotation @ [grid.pitch_px * int(cj.min()), 0.0]
        canonical = LensLattice(
            grid.pitch_px, grid.rotation_rad, (float(base[0]), float(base[1])), 1, 1, shift
        )
        ci, cj, _ = canonical.nearest(centres)
    return LensLattice(
        grid.pitch_px,
        grid.rotation_rad,
        canonical.offset_xy,
        int(ci.max() + 1),
        int(cj.max() + 1),
        shift,
        H,
        W,
    )


#: Deprecated alias (lfsynth 0.1): the lattice was ``lfsynth.capture.lenslet.LensletGrid``.
LensletGrid = LensLattice
