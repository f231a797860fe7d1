"""Per-pixel error measures of a disparity estimate against the ground truth: MSE, BadPix,
Q25, the BadPix curve and bumpiness, on a mask (docs/estimators.md: the HCI 4D benchmark
definitions, reimplemented). :mod:`lfsynth.analysis.metrics` (lfsynth's keys) and
:mod:`lfsynth.analysis.benchmark` (the toolkit's ids) both score with these.

``hci=False`` counts NaN/inf estimates as bad pixels (BadPix, Q25); ``hci=True`` computes as the
toolkit does, NaN and inf as IEEE arithmetic makes them (a NaN estimate or GT counts as good in
BadPix; ±inf estimates are bad in BadPix; non-finite errors are left out of MSE, Q25 and
bumpiness).
"""

from __future__ import annotations

import numpy as np

BORDER = 15
BADPIX_THRESHOLDS = (0.01, 0.03, 0.07)
BUMPINESS_CLIP = 0.05
#: thresholds (px) of the BadPix curve every evaluation reports (``badpix_curve``)
CURVE_THRESHOLDS = tuple(float(t) for t in np.round(np.geomspace(0.005, 0.5, 21), 5))


def border_mask(shape: tuple[int, int], border: int = BORDER) -> np.ndarray:
    mask = np.zeros(shape, bool)
    if 2 * border < min(shape):
        mask[border : shape[0] - border, border : shape[1] - border] = True
    return mask


def abs_error(est: np.ndarray, gt: np.ndarray, hci: bool) -> np.ndarray:
    """|est - gt| (float64). lfsynth: a non-finite estimate is an infinite error. hci: as the
    toolkit computes it, plainly, so that a NaN on either side gives NaN (a good pixel in
    BadPix, left out of MSE and Q25) and an infinite estimate an infinite error."""
    err = np.abs(est.astype(np.float64) - gt.astype(np.float64))
    return err if hci else np.where(np.isfinite(est), err, np.inf)


def mse100(est, gt, mask, hci: bool = False) -> float:
    """100 × mean squared error over the finite estimates in ``mask`` (in both modes, as the
    toolkit does)."""
    err = abs_error(est, gt, hci)[mask]
    err = err[np.isfinite(err)]
    return float(100.0 * np.mean(err**2)) if err.size else float("nan")


def badpix(est, gt, mask, threshold: float, hci: bool = False) -> float:
    """Percentage of pixels in ``mask`` with |est - gt| > threshold (inf: bad; NaN: bad, or good
    in hci mode)."""
    err = abs_error(est, gt, hci)[mask]
    if err.size == 0:
        return float("nan")
    return float(100.0 * np.mean(np.nan_to_num(err, nan=0.0) > threshold))


def q25(est, gt, mask, hci: bool = False) -> float:
    """100·|est - gt| of the sorted errors over ``mask`` at index ⌊0.25·n⌋ (0-based, no
    interpolation, as the toolkit takes it); non-finite estimates sort last as infinite errors
    (lfsynth) or are left out (hci mode, as the toolkit does)."""
    err = abs_error(est, gt, hci)[mask]
    err = np.sort(err[np.isfinite(err)] if hci else err)
    return float(100.0 * err[int(np.floor(0.25 * err.size))]) if err.size else float("nan")


def badpix_curve(est, gt, mask, thresholds=CURVE_THRESHOLDS, hci: bool = False) -> dict:
    """``{"threshold_px": [...], "percent": [...]}``: :func:`badpix` at each threshold (one sort
    of the errors for all of them)."""
    err = abs_error(est, gt, hci)[mask]
    if err.size == 0:
        return {"threshold_px": list(thresholds), "percent": [float("nan")] * len(thresholds)}
    ordered = np.sort(np.nan_to_num(err, nan=0.0))
    good = np.searchsorted(ordered, np.asarray(thresholds, np.float64), side="right")  # |err| <= t
    return {
        "threshold_px": list(thresholds),
        "percent": [float(100.0 * (err.size - g) / err.size) for g in good],
    }


def bumpiness(est, gt, mask, clip: float = BUMPINESS_CLIP, hci: bool = False) -> float:
    """100 × mean over ``mask`` of clip(‖H‖_F, 0, clip), H the Hessian of (est - gt), on the
    toolkit's scale: each derivative by a Scharr kernel over 16 (2 on a unit ramp), so
    0.01·x² scores 100 · min(4 · 0.02, 0.05) = 5. lfsynth: a pixel whose 5×5 stencil holds a
    non-finite estimate scores the clip, the worst. hci: as the toolkit computes it, est - gt
    as it is (NaN and inf included) through ``scipy.ndimage.convolve`` (borders reflected; zero
    weights skipped, as there), and the pixels whose clipped norm is NaN left out."""
    if hci:
        diff = est.astype(np.float64) - gt.astype(np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            values = np.clip(_hessian_norm(diff, _scipy_scharr), 0, clip)
        values = values[mask & ~np.isnan(values)]
        return float(100.0 * values.mean()) if values.size else float("nan")
    import cv2

    finite = np.isfinite(est)
    diff = np.where(finite, est.astype(np.float64) - gt.astype(np.float64), 0.0)
    diff = np.nan_to_num(diff, nan=0.0, posinf=0.0, neginf=0.0)  # non-finite GT: outside any mask
    norm = _hessian_norm(diff, _cv2_scharr)
    touched = cv2.dilate((~finite).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    values = np.where(touched, clip, np.clip(norm, 0, clip))[mask]
    return float(100.0 * values.mean()) if values.size else float("nan")


#: The Scharr kernel over 16 that differentiates along rows (y); its transpose along columns.
SCHARR_Y = np.array([[3.0, 10.0, 3.0], [0.0, 0.0, 0.0], [-3.0, -10.0, -3.0]]) / 16.0


def _cv2_scharr(a: np.ndarray, along_x: bool) -> np.ndarray:
    import cv2

    return cv2.Scharr(a, cv2.CV_64F, int(along_x), int(not along_x)) / 16.0


def _scipy_scharr(a: np.ndarray, along_x: bool) -> np.ndarray:
    from scipy import ndimage

    return ndimage.convolve(a, SCHARR_Y.T if along_x else SCHARR_Y, mode="reflect")


def _hessian_norm(diff: np.ndarray, derivative) -> np.ndarray:
    """‖H‖_F of ``diff`` [Y, X] with ``derivative(a, along_x)`` for every first derivative."""
    dx, dy = derivative(diff, True), derivative(diff, False)
    dxx, dxy = derivative(dx, True), derivative(dx, False)
    dyx, dyy = derivative(dy, True), derivative(dy, False)
    return np.sqrt(dxx**2 + dxy**2 + dyx**2 + dyy**2)
