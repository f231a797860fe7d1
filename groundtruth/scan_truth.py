"""Ground truth of a light field from registered scans, through :mod:`lfsynth.core.raycast`.

Per view: planar depth, normals, labels, an edge mask, a validity mask and a per-pixel depth
1-sigma. A pixel is valid where its ray hits a scan surface on a triangle backed by scan data
(not a hole fill), not at a grazing angle, and at least ``band_px`` pixels from a depth
discontinuity (an edge pixel of the ray caster: a footprint holding more than one depth cue,
silhouettes included) and from hole fills.

Two layers: where transparent scans (a glass surface scanned separately, e.g. sprayed) are
given, layer 0 is the first surface, glass included, and layer 1 is the first opaque surface
behind the glass — the HCI 2013 ``GT_DEPTH_FOREGROUND``/``BACKGROUND`` case — each layer with
its own mask.

Uncertainty (first-order propagation): the depth of the pixel's ray on the local tangent plane
of the surface is differentiated with respect to the six pose parameters (covariance from
:mod:`.pose`), the intrinsics ``fx, fy, cx, cy`` (standard deviations from the calibration) and
an offset of the surface along its normal (scan noise, m; per hit triangle from the scan's
per-point noise, :mod:`.noise`, where the scan records its scanners):
``σ_Z² = J_pose Σ J_poseᵀ + Σ_k (∂Z/∂k σ_k)² + (σ_s / (n·r))²`` with ``r = K⁻¹(x, y, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfsynth.core import schema
from lfsynth.core.camera import CameraGrid
from lfsynth.core.mesh import TriMesh
from lfsynth.core.raycast import RayCaster, Surface
from lfsynth.groundtruth.pose import from_rvec_tvec, rvec_tvec
from lfsynth.groundtruth.scans import Scan

#: Default width (px) of the band around depth discontinuities and hole fills left invalid.
BAND_PX = 1
#: Default largest angle (deg) between a pixel's ray and the surface normal that stays valid.
MAX_INCIDENCE_DEG = 80.0
#: Material classes of the registered ground truth (``/gt/material``).
MATERIAL_CLASSES = schema.SCAN_MATERIAL_CLASSES  # deprecated alias of schema.SCAN_MATERIAL_CLASSES


@dataclass(frozen=True)
class Uncertainty:
    """Inputs of the depth uncertainty.

    Attributes:
        center_from_scan: float64 [4, 4] estimated pose.
        pose_covariance: float64 [6, 6] of (rvec rad, tvec m) of ``center_from_scan``.
        intrinsics_std: 1-sigma of (fx, fy, cx, cy) in px.
        surface_sigma_m: 1-sigma of the scan surface along its normal (m), where a mesh
            carries no per-vertex ``sigma``.
    """

    center_from_scan: np.ndarray
    pose_covariance: np.ndarray
    intrinsics_std: tuple = (0.0, 0.0, 0.0, 0.0)
    surface_sigma_m: float = 0.0


class ScanCaster:
    """Ray-cast ground truth of registered mesh scans.

    Args:
        scans: mesh scans (scan frame), ``filled`` marking hole-fill triangles.
        world_from_scan: float64 [4, 4] placing the scans in the light field's world frame.
    """

    def __init__(self, scans: list[Scan], world_from_scan: np.ndarray):
        surfaces = []
        self.filled = []
        self.face_sigma = []  # float32 [F] per mesh: mean of its vertices' sigma (NaN: none)
        for i, scan in enumerate(scans):
            if not scan.is_mesh:
                raise ValueError(
                    f"{scan.path}: mesh the point cloud first (meshing.mesh_from_points)"
                )
            world = scan.transformed(world_from_scan)
            cls = "glass" if scan.role == "transparent" else "diffuse"
            surfaces.append(Surface(TriMesh(world.points, scan.faces), i + 1, cls, scan.name))
            self.filled.append(
                scan.filled if scan.filled is not None else np.zeros(len(scan.faces), bool)
            )
            self.face_sigma.append(
                scan.sigma[scan.faces].mean(axis=1).astype(np.float32)
                if scan.sigma is not None
                else np.full(len(scan.faces), np.nan, np.float32)
            )
        self.caster = RayCaster(surfaces, schema.SCAN_MATERIAL_CLASSES)
        opaque = [i for i, s in enumerate(scans) if s.role != "transparent"]
        self.opaque_index = np.array(opaque, np.int64)
        self.two_layer = len(opaque) < len(scans)
        if self.two_layer and not opaque:
            raise ValueError(
                "two-layer ground truth needs an opaque scan behind the transparent one"
            )
        self.opaque = (
            RayCaster([surfaces[i] for i in opaque], schema.SCAN_MATERIAL_CLASSES)
            if self.two_layer
            else self.caster
        )
        self._filled_all = np.concatenate(self.filled)
        self._sigma_all = np.concatenate(self.face_sigma)
        self._filled_offset = np.concatenate(
            [[0], np.cumsum([len(f) for f in self.filled])[:-1]]
        ).astype(np.int64)

    @property
    def label_names(self) -> dict[int, str]:
        return self.caster.label_names

    def _per_face(
        self,
        table: np.ndarray,
        surface: np.ndarray,
        face: np.ndarray,
        surface_index: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """bool [Y, X] where a triangle is hit, and ``table`` (one value per triangle of all
        meshes) at the hit triangles (its first entry elsewhere); ``surface_index`` maps the
        caster's surface numbers to the meshes."""
        hit = surface >= 0
        s = np.maximum(surface, 0)
        if surface_index is not None:
            s = surface_index[s]
        return hit, table[np.where(hit, self._filled_offset[s] + face, 0)]

    def _filled(
        self, surface: np.ndarray, face: np.ndarray, surface_index: np.ndarray | None = None
    ) -> np.ndarray:
        hit, filled = self._per_face(self._filled_all, surface, face, surface_index)
        return hit & filled

    def _surface_sigma(self, surface: np.ndarray, face: np.ndarray, default: float) -> np.ndarray:
        """float64 [Y, X] 1-sigma along the normal (m) of the hit triangles, ``default`` where
        their mesh carries none (and where nothing is hit)."""
        hit, sigma = self._per_face(self._sigma_all, surface, face)
        return np.where(hit & np.isfinite(sigma), sigma.astype(np.float64), default)

    def view(
        self,
        camera: CameraGrid,
        v: int,
        h: int,
        uncertainty: Uncertainty | None = None,
        band_px: int = BAND_PX,
        max_incidence_deg: float = MAX_INCIDENCE_DEG,
    ) -> dict:
        """GT of view ``(v, h)``: a dict for
        :meth:`lfsynth.core.writer.LightFieldWriter.write_view`.

        Keys: ``depth`` float32 [Y, X] (m, NaN = no surface), ``valid`` bool, ``edges`` bool,
        ``normals`` float32 [Y, X, 3] camera frame, ``labels`` uint16, ``material`` uint8,
        ``depth_sigma`` float32 (m, NaN where invalid; with ``uncertainty``) and, for two-layer
        scans, ``layers`` = ``{1: {"depth", "valid"}}``.
        """
        gt = self.caster.view(camera, v, h, second_layer=False, indices=True)
        valid = _validity(
            gt, self._filled(gt["surface"], gt["face"]), camera, v, h, band_px, max_incidence_deg
        )
        out = {k: gt[k] for k in ("depth", "normals", "labels", "material", "edges")}
        out["valid"] = valid
        if uncertainty is not None:
            surface = self._surface_sigma(gt["surface"], gt["face"], uncertainty.surface_sigma_m)
            sigma = depth_sigma(camera, v, h, gt["depth"], gt["normals"], uncertainty, surface)
            out["depth_sigma"] = np.where(valid, sigma, np.nan).astype(np.float32)
        if self.two_layer:
            behind = self.opaque.view(camera, v, h, second_layer=False, indices=True)
            glass = gt["material"] == schema.SCAN_MATERIAL_CLASSES.index("glass")
            filled = self._filled(behind["surface"], behind["face"], self.opaque_index)
            valid1 = (
                _validity(behind, filled, camera, v, h, band_px, max_incidence_deg) & glass & valid
            )
            depth1 = np.where(glass, behind["depth"], np.nan).astype(np.float32)
            out["layers"] = {1: {"depth": depth1, "valid": valid1 & np.isfinite(depth1)}}
        return out


def _validity(
    gt: dict,
    filled: np.ndarray,
    camera: CameraGrid,
    v: int,
    h: int,
    band_px: int,
    max_incidence_deg: float,
) -> np.ndarray:
    """bool [Y, X]: hit ∧ not filled ∧ not grazing ∧ outside the band around edges and fills."""
    import cv2

    hit = np.isfinite(gt["depth"])
    rays = _camera_rays(camera, v, h)
    cos = np.abs(np.einsum("yxc,yxc->yx", np.nan_to_num(gt["normals"]), rays)) / np.linalg.norm(
        rays, axis=-1
    )
    grazing = cos < np.cos(np.radians(max_incidence_deg))
    bad = (gt["edges"] | filled).astype(np.uint8)
    if band_px > 0:
        bad = cv2.dilate(bad, np.ones((2 * band_px + 1, 2 * band_px + 1), np.uint8))
    return hit & ~filled & ~grazing & ~bad.astype(bool)


def _camera_rays(camera: CameraGrid, v: int, h: int) -> np.ndarray:
    """float64 [Y, X, 3] ray directions ``K⁻¹(x, y, 1)`` (camera frame, z = 1) at pixel centres."""
    K = camera.K(v, h)
    Y, X = camera.resolution
    ys, xs = np.mgrid[0:Y, 0:X].astype(np.float64)
    ry = (ys - K[1, 2]) / K[1, 1]
    rx = (xs - K[0, 2] - K[0, 1] * ry) / K[0, 0]
    return np.stack([rx, ry, np.ones_like(rx)], axis=-1)


def _left_from_params(center_from_scan: np.ndarray, step: float = 1e-7) -> np.ndarray:
    """float64 [6, 6] Jacobian of the left perturbation ``(ω, τ)`` — ``T(θ + dθ) T(θ)⁻¹ ≈
    [I + [ω]×, τ]`` in the camera frame — by the pose parameters ``θ = (rvec, tvec)``."""
    params = np.concatenate(rvec_tvec(center_from_scan))
    inverse = np.linalg.inv(center_from_scan)
    jac = np.empty((6, 6))
    for k in range(6):
        moved = []
        for sign in (1.0, -1.0):
            p = params.copy()
            p[k] += sign * step
            delta = from_rvec_tvec(p[:3], p[3:]) @ inverse
            skew = 0.5 * (delta[:3, :3] - delta[:3, :3].T)
            moved.append(np.concatenate([[skew[2, 1], skew[0, 2], skew[1, 0]], delta[:3, 3]]))
        jac[:, k] = (moved[0] - moved[1]) / (2 * step)
    return jac


def depth_sigma(
    camera: CameraGrid,
    v: int,
    h: int,
    depth: np.ndarray,
    normals: np.ndarray,
    u: Uncertainty,
    surface_sigma_m: np.ndarray | None = None,
) -> np.ndarray:
    """float64 [Y, X] depth 1-sigma (m) of view ``(v, h)`` (see the module docstring).

    Args:
        depth: [Y, X] planar depth (m, NaN = none); normals: [Y, X, 3] camera-frame unit normals.
        surface_sigma_m: [Y, X] the hit surface's 1-sigma along its normal (m; from the scan's
            per-point noise); default ``u.surface_sigma_m`` everywhere.

    The depth of pixel ray ``r`` on the tangent plane ``(n, X)`` is ``Z = n·(X − o) / (n·r)``
    (``o`` the view's centre in the reference camera frame). Moving the scan by a small rotation
    ``ω`` and translation ``τ`` of that frame changes it by
    ``dZ = [ω·(o×n − Z n×r) + τ·n] / (n·r)``;
    the pose covariance is carried to ``(ω, τ)`` by :func:`_left_from_params`.
    """
    K = camera.K(v, h)
    r = _camera_rays(camera, v, h)
    hit = np.isfinite(np.asarray(depth))
    n = np.nan_to_num(np.asarray(normals, np.float64)).copy()
    n[~hit] = (0.0, 0.0, 1.0)  # any plane: the result is masked below
    z = np.where(hit, np.asarray(depth, np.float64), 0.0)
    center_from_view = np.linalg.inv(
        camera.world_from_camera(*camera.center_view)
    ) @ camera.world_from_camera(v, h)
    rot, o = center_from_view[:3, :3], center_from_view[:3, 3]
    n_c, r_c = n @ rot.T, r @ rot.T
    n_dot_r = np.einsum("yxc,yxc->yx", n, r)
    safe = np.where(np.abs(n_dot_r) > 1e-9, n_dot_r, np.nan)
    jac = (
        np.concatenate([np.cross(o, n_c) - z[..., None] * np.cross(n_c, r_c), n_c], axis=-1)
        / safe[..., None]
    )  # [Y, X, 6]
    A = _left_from_params(u.center_from_scan)
    covariance = A @ u.pose_covariance @ A.T
    var = np.einsum("yxi,ij,yxj->yx", jac, covariance, jac)
    # intrinsics: the ray r moves, the surface stays: dZ = -Z (n·dr) / (n·r)
    fx, fy = K[0, 0], K[1, 1]
    n_dot_dr = (
        n[..., 0] * -r[..., 0] / fx,
        n[..., 1] * -r[..., 1] / fy,
        n[..., 0] * (-1.0 / fx),
        n[..., 1] * (-1.0 / fy),
    )
    for std, ndr in zip(u.intrinsics_std[:4], n_dot_dr):
        if std > 0:
            var += (z * ndr / safe * std) ** 2
    surface = (
        u.surface_sigma_m if surface_sigma_m is None else np.asarray(surface_sigma_m, np.float64)
    )
    var += (surface / safe) ** 2
    return np.where(hit, np.sqrt(var), np.nan)
