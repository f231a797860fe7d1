"""Automatic 2-D/3-D correspondences: render the coloured scan from an initial pose and match
SIFT features of that rendering against the centre view.

Each match's 3-D point is the scan surface under the rendered keypoint (an exact ray cast at
its sub-pixel position), so the correspondences are as precise as the feature detector; a
displacement gate around the initial pose and the pose estimator's RANSAC reject false matches.
"""

from __future__ import annotations

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.groundtruth.picks import Picks
from lfsynth.groundtruth.scan_truth import ScanCaster
from lfsynth.groundtruth.scans import Scan


def scan_image(
    caster: ScanCaster, scans: list[Scan], camera: CameraGrid, v: int, h: int
) -> tuple[np.ndarray, np.ndarray]:
    """The scans' vertex colours seen from view ``(v, h)``.

    Returns float32 [Y, X, 3] colours in [0, 1] (NaN where no scan is hit; grey 0.5 for scans
    without colours) and float64 [Y, X] planar depth (m, NaN where none).
    """
    Y, X = camera.resolution
    origin, dirs = camera.pixel_rays(v, h)
    hits = caster.caster.cast(origin, dirs.reshape(-1, 3))
    colors = np.full((Y * X, 3), np.nan, np.float32)
    weights = np.concatenate(
        [1.0 - hits.barycentric.sum(axis=1, keepdims=True), hits.barycentric], axis=1
    )
    for i, scan in enumerate(scans):
        on = np.flatnonzero(hits.surface == i)
        if len(on) == 0:
            continue
        if scan.colors is None:
            colors[on] = 0.5
            continue
        corners = scan.colors[scan.faces[hits.face[on]]]  # [n, 3 corners, 3 channels]
        colors[on] = np.einsum("nk,nkc->nc", weights[on], corners)
    depth = np.where(hits.hit, hits.t, np.nan).reshape(Y, X)
    return colors.reshape(Y, X, 3), depth


def _gray_uint8(rgb01: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(
        np.clip(np.nan_to_num(rgb01, nan=0.0) * 255.0 + 0.5, 0, 255).astype(np.uint8),
        cv2.COLOR_RGB2GRAY,
    )


def auto_correspondences(
    view: np.ndarray,
    caster: ScanCaster,
    scans: list[Scan],
    camera: CameraGrid,
    world_from_scan: np.ndarray,
    *,
    max_shift_px: float = 25.0,
    ratio: float = 0.8,
    max_features: int = 8000,
) -> Picks:
    """Correspondences between the reference view and the scans rendered at the current pose.

    Args:
        view: uint8 [Y, X, 3] sRGB reference view.
        caster: the scans placed by ``world_from_scan`` (the initial pose).
        max_shift_px: a match may move at most this far from where the initial pose puts it.
        ratio: Lowe's ratio test.

    Returns picks (pixels in the view, scan-frame points), possibly fewer than six.
    """
    import cv2

    v, h = camera.center_view
    colors, depth = scan_image(caster, scans, camera, v, h)
    rendered = _gray_uint8(colors)
    hit = np.isfinite(depth)
    # no features on the rendering's silhouette or depth steps: the scan ends there, the view
    # goes on
    inv = np.where(hit, 1.0 / np.where(hit, depth, 1.0), 0.0)
    step = np.maximum(
        np.abs(cv2.Sobel(inv, cv2.CV_64F, 1, 0)), np.abs(cv2.Sobel(inv, cv2.CV_64F, 0, 1))
    )
    steady = hit & (step < 0.02 * np.maximum(inv, 1e-9))
    mask = cv2.erode(steady.astype(np.uint8) * 255, np.ones((7, 7), np.uint8))
    sift = cv2.SIFT_create(nfeatures=max_features)
    kp_r, des_r = sift.detectAndCompute(rendered, mask)
    kp_v, des_v = sift.detectAndCompute(
        cv2.cvtColor(np.asarray(view, np.uint8), cv2.COLOR_RGB2GRAY), None
    )
    if des_r is None or des_v is None or len(kp_r) < 2 or len(kp_v) < 2:
        return Picks(np.zeros((0, 2)), np.zeros((0, 3)), (), "automatic")
    matches = cv2.BFMatcher(cv2.NORM_L2).knnMatch(des_r, des_v, k=2)
    pr, pv = [], []
    for pair in matches:
        if len(pair) < 2 or pair[0].distance > ratio * pair[1].distance:
            continue
        a, b = np.array(kp_r[pair[0].queryIdx].pt), np.array(kp_v[pair[0].trainIdx].pt)
        if np.linalg.norm(a - b) <= max_shift_px:
            pr.append(a)
            pv.append(b)
    if not pr:
        return Picks(np.zeros((0, 2)), np.zeros((0, 3)), (), "automatic")
    pr, pv = np.array(pr), np.array(pv)
    origin = camera.world_from_camera(v, h)[:3, 3]
    dirs = camera.back_project(pr, np.ones(len(pr)), v, h) - origin
    hits = caster.caster.cast(origin, dirs, normals=False)
    ok = hits.hit
    world = origin + dirs[ok] * hits.t[ok, None]
    scan_from_world = np.linalg.inv(world_from_scan)
    points = world @ scan_from_world[:3, :3].T + scan_from_world[:3, 3]
    # one 3-D point per view keypoint and vice versa (duplicates break the pose estimators)
    _, unique = np.unique(np.round(pv[ok], 3), axis=0, return_index=True)
    unique = np.sort(unique)
    return Picks(
        pv[ok][unique], points[unique], tuple(f"auto{i}" for i in range(len(unique))), "automatic"
    )
