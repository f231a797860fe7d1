"""Pose of the light-field camera against a scan from 2-D/3-D correspondences.

One rigid pose ``center_from_scan`` serves the whole light field: every other view's camera
follows from the camera grid. Two estimators: pycolmap's LO-RANSAC + refinement
(``estimate_and_refine_absolute_pose``) and OpenCV's ``solvePnPRansac`` + ``solvePnPRefineLM``.
Both report the same covariance, computed here from the reprojection Jacobian of the final pose:
``Σ = σ² (JᵀJ)⁻¹`` over the inliers, with ``σ²`` the residual variance (px²) — parameters are the
Rodrigues vector (rad) and translation (m) of ``center_from_scan``.

Pixels follow lfsynth/OpenCV (pixel centre at 0.0); pycolmap puts it at 0.5, converted here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.picks import Picks


@dataclass(frozen=True)
class Pose:
    """A camera pose with its uncertainty.

    Attributes:
        center_from_scan: float64 [4, 4] rigid transform, scan frame → reference camera frame.
        covariance: float64 [6, 6] of (rvec [rad], tvec [m]) of ``center_from_scan``.
        sigma_px: residual 1-sigma (px) the covariance was scaled with.
        rms_px: reprojection RMS (px) over the inliers.
        residuals_px: float64 [N] reprojection error of every correspondence.
        inliers: bool [N].
        method: ``pycolmap``, ``opencv`` or ``… + photometric``.
    """

    center_from_scan: np.ndarray
    covariance: np.ndarray
    sigma_px: float
    rms_px: float
    residuals_px: np.ndarray
    inliers: np.ndarray
    method: str
    extra: dict = field(default_factory=dict)

    def report(self) -> dict:
        """JSON-ready summary."""
        std = np.sqrt(np.diag(self.covariance))
        return {
            "method": self.method,
            "center_from_scan": self.center_from_scan.tolist(),
            "covariance_rvec_tvec": self.covariance.tolist(),
            "rotation_std_deg": float(np.degrees(np.linalg.norm(std[:3]))),
            "translation_std_m": std[3:].tolist(),
            "reprojection_rms_px": self.rms_px,
            "residual_sigma_px": self.sigma_px,
            "inliers": int(self.inliers.sum()),
            "correspondences": int(len(self.inliers)),
            **self.extra,
        }


def rvec_tvec(a_from_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rodrigues vector (rad) and translation of a 4×4 rigid transform."""
    import cv2

    return cv2.Rodrigues(np.asarray(a_from_b[:3, :3], np.float64))[0].ravel(), np.asarray(
        a_from_b[:3, 3], np.float64
    ).copy()


def from_rvec_tvec(rvec, tvec) -> np.ndarray:
    """4×4 rigid transform from a Rodrigues vector and a translation."""
    import cv2

    out = np.eye(4)
    out[:3, :3] = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3, 1))[0]
    out[:3, 3] = np.asarray(tvec, np.float64).ravel()
    return out


def project(points: np.ndarray, center_from_scan: np.ndarray, K: np.ndarray) -> np.ndarray:
    """float64 [N, 2] pixels (x, y) of scan points [N, 3] (NaN behind the camera)."""
    cam = points @ center_from_scan[:3, :3].T + center_from_scan[:3, 3]
    z = np.where(cam[:, 2] > 0, cam[:, 2], np.nan)
    return np.stack(
        [
            K[0, 0] * cam[:, 0] / z + K[0, 1] * cam[:, 1] / z + K[0, 2],
            K[1, 1] * cam[:, 1] / z + K[1, 2],
        ],
        axis=1,
    )


def pose_error(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(rotation error in degrees, translation error in metres) between two 4×4 ``a_from_b``."""
    delta = estimate[:3, :3] @ truth[:3, :3].T
    angle = np.degrees(np.arccos(np.clip((np.trace(delta) - 1.0) / 2.0, -1.0, 1.0)))
    return float(angle), float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))


class PoseMethod(StrEnum):
    """The pose estimators of :func:`estimate_pose`."""

    PYCOLMAP = "pycolmap"
    OPENCV = "opencv"


def estimate_pose(
    picks: Picks,
    K: np.ndarray,
    image_size_yx: tuple[int, int],
    method: str = "pycolmap",
    max_error_px: float = 4.0,
    seed: int = 0,
) -> Pose:
    """Robust pose from picks (RANSAC, then non-linear least-squares refinement on the inliers).

    Args:
        K: float64 [3, 3] intrinsics of the reference view (lfsynth convention).
        max_error_px: RANSAC inlier threshold.

    Raises:
        InputError: no pose could be found, or fewer than 6 inliers remain.
    """
    import cv2

    K = np.asarray(K, np.float64)
    x, X = picks.pixels, picks.points
    if method == PoseMethod.PYCOLMAP:
        import pycolmap

        Y, W = image_size_yx
        camera = pycolmap.Camera(
            model="PINHOLE",
            width=int(W),
            height=int(Y),
            params=[K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5],
        )
        options = pycolmap.AbsolutePoseEstimationOptions()
        options.ransac.max_error = float(max_error_px)
        options.ransac.random_seed = int(seed)
        result = pycolmap.estimate_and_refine_absolute_pose(
            x + 0.5, X, camera, estimation_options=options
        )
        if result is None:
            raise InputError(
                picks.path, "pycolmap found no pose consistent with the correspondences"
            )
        center_from_scan = np.eye(4)
        center_from_scan[:3] = result["cam_from_world"].matrix()
        inliers = np.asarray(result["inlier_mask"], bool).ravel()
    elif method == PoseMethod.OPENCV:
        ok, rvec, tvec, idx = cv2.solvePnPRansac(
            X,
            x,
            K,
            None,
            reprojectionError=float(max_error_px),
            iterationsCount=2000,
            confidence=0.9999,
            flags=cv2.SOLVEPNP_SQPNP,
        )
        if not ok or idx is None:
            raise InputError(picks.path, "OpenCV found no pose consistent with the correspondences")
        inliers = np.zeros(len(x), bool)
        inliers[idx.ravel()] = True
        rvec, tvec = cv2.solvePnPRefineLM(
            X[inliers],
            x[inliers],
            K,
            None,
            rvec,
            tvec,
            (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 200, 1e-12),
        )
        center_from_scan = from_rvec_tvec(rvec, tvec)
    else:
        raise ValueError(f"unknown pose method {method!r} (pycolmap, opencv)")
    if inliers.sum() < 6:
        raise InputError(
            picks.path,
            f"only {int(inliers.sum())} of {len(x)} correspondences agree on a pose (need 6); "
            "check the picks",
        )
    return finish_pose(center_from_scan, x, X, K, inliers, method, path=picks.path)


def finish_pose(
    center_from_scan: np.ndarray,
    pixels: np.ndarray,
    points: np.ndarray,
    K: np.ndarray,
    inliers: np.ndarray,
    method: str,
    extra: dict | None = None,
    path: str = "picks",
) -> Pose:
    """Residuals, RMS and covariance of a final pose (see the module docstring)."""
    import cv2

    rvec, tvec = rvec_tvec(center_from_scan)
    projected, jacobian = cv2.projectPoints(points, rvec, tvec, K, None)
    residual = projected.reshape(-1, 2) - pixels
    errors = np.linalg.norm(residual, axis=1)
    J = jacobian[:, :6].reshape(-1, 2, 6)[inliers].reshape(-1, 6)
    r = residual[inliers].ravel()
    dof = max(len(r) - 6, 1)
    sigma2 = float(r @ r) / dof
    try:
        covariance = sigma2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        raise InputError(
            path, "the correspondences do not constrain all six pose parameters (degenerate)"
        ) from None
    rms = float(np.sqrt(np.mean(errors[inliers] ** 2)))
    # position 1-sigma of the picks' centroid in the camera frame (free of the scan origin's
    # lever arm)
    centroid = points[inliers].mean(axis=0)
    jc = np.empty((3, 6))
    for k in range(6):
        step = np.zeros(6)
        step[k] = 1e-7
        plus = from_rvec_tvec(rvec + step[:3], tvec + step[3:])
        minus = from_rvec_tvec(rvec - step[:3], tvec - step[3:])
        jc[:, k] = (
            plus[:3, :3] @ centroid + plus[:3, 3] - minus[:3, :3] @ centroid - minus[:3, 3]
        ) / 2e-7
    extra = {"centroid_std_m": np.sqrt(np.diag(jc @ covariance @ jc.T)).tolist(), **(extra or {})}
    return Pose(
        center_from_scan, covariance, float(np.sqrt(sigma2)), rms, errors, inliers, method, extra
    )
