"""Rectification of gantry views: undistort, rotate onto an image plane parallel to the stage,
shift for zero disparity — so that the views follow :class:`lfsynth.core.camera.CameraGrid` exactly.

The stage only translates the camera. With pure translation t between two views, normalized
image points p1, p2 (undistorted, camera frame) are coplanar with t: (p1 × p2) · t = 0. The
horizontal steps give the stage x axis in the camera frame, the vertical steps its y axis (least
squares over all feature matches, outliers trimmed); together they give ``stage_from_camera``.
"""

from __future__ import annotations

import numpy as np

from lfsynth.capture.photos import grey_image


def _grey_small(
    image: np.ndarray, max_side: int = 1600, blur_px: float = 0.0
) -> tuple[np.ndarray, float]:
    """uint8 grey of ``image`` scaled to at most ``max_side`` pixels (and the scale), blurred by
    a Gaussian of ``blur_px`` (at that scale) when given."""
    import cv2

    grey = grey_image(image)
    if grey.dtype != np.uint8:
        grey = (grey.astype(np.float32) / max(1.0, float(grey.max())) * 255).astype(np.uint8)
    scale = min(1.0, max_side / max(grey.shape))
    if scale < 1.0:
        grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    if blur_px > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), blur_px)
    return grey, scale


def match(
    image_a: np.ndarray, image_b: np.ndarray, max_side: int = 1600
) -> tuple[np.ndarray, np.ndarray]:
    """SIFT matches (Lowe ratio 0.75) between two images: float64 [N, 2] pixel coordinates each."""
    import cv2

    sift = cv2.SIFT_create(nfeatures=4000)
    (ga, sa), (gb, sb) = _grey_small(image_a, max_side), _grey_small(image_b, max_side)
    ka, da = sift.detectAndCompute(ga, None)
    kb, db = sift.detectAndCompute(gb, None)
    if da is None or db is None or len(ka) < 8 or len(kb) < 8:
        return np.zeros((0, 2)), np.zeros((0, 2))
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < 0.75 * n.distance]
    # image coordinates back at full resolution (pixel centres at 0.0 in both)
    pa = np.array([ka[m.queryIdx].pt for m in good], float).reshape(-1, 2)
    pb = np.array([kb[m.trainIdx].pt for m in good], float).reshape(-1, 2)
    return (pa + 0.5) / sa - 0.5, (pb + 0.5) / sb - 0.5


def normalized(points: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """float64 [N, 3] unit-z camera rays of distorted pixel coordinates [N, 2]."""
    import cv2

    if len(points) == 0:
        return np.zeros((0, 3))
    und = cv2.undistortPoints(points.reshape(-1, 1, 2).astype(np.float64), K, dist).reshape(-1, 2)
    return np.concatenate([und, np.ones((len(und), 1))], axis=1)


def translation_direction(
    pairs: list[tuple[np.ndarray, np.ndarray]], axis: int
) -> tuple[np.ndarray, float]:
    """Unit direction t of a pure translation along image ``axis`` (0 = x: horizontal steps,
    1 = y: vertical steps) from rays (p1, p2) with (p1 × p2)·t = 0, and the RMS of the
    constraint; the sign makes image points move against t.

    Mismatches are removed first: the motion across ``axis`` must stay within 4 MADs of its
    median, the motion along it must have the median's sign.
    """
    rows, motions = [], []
    for a, b in pairs:
        if len(a) == 0:
            continue
        motion = b[:, :2] - a[:, :2]
        across = motion[:, 1 - axis]
        mad = np.median(np.abs(across - np.median(across))) * 1.4826 + 1e-9
        along = motion[:, axis]
        keep = (
            (np.abs(across - np.median(across)) < 4 * mad)
            & (np.sign(along) == np.sign(np.median(along)))
            & (np.abs(along) > 1e-9)
        )
        rows.append(np.cross(a[keep], b[keep]))
        motions.append(motion[keep])
    rows = np.concatenate(rows) if rows else np.zeros((0, 3))
    if len(rows) < 8:
        raise ValueError("too few feature matches to estimate the stage direction")
    keep = np.ones(len(rows), bool)
    for _ in range(3):  # trimmed least squares
        t = np.linalg.svd(rows[keep], full_matrices=False)[2][-1]
        residual = np.abs(rows @ t)
        keep = residual <= max(np.percentile(residual, 90), 1e-12)
    motion = np.concatenate(motions)
    if np.median(motion @ t[:2]) > 0:  # a camera moving along +t sees points move towards -t
        t = -t
    return t, float(np.sqrt(np.mean((rows[keep] @ t) ** 2)))


def stage_from_camera(x_axis: np.ndarray, y_axis: np.ndarray | None) -> np.ndarray:
    """float64 [3, 3] rotation whose rows are the stage x, y, z axes in camera coordinates."""
    x = x_axis / np.linalg.norm(x_axis)
    if y_axis is None:  # one-row gantry: keep the camera's y as well as possible
        y_axis = np.array([0.0, 1.0, 0.0])
    y = y_axis - np.dot(y_axis, x) * x
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return np.stack([x, y, z])


def dense_match(
    image_a: np.ndarray,
    image_b: np.ndarray,
    max_side: int = 1600,
    samples: int = 20000,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Correspondences from dense optical flow on textured pixels: float64 [N, 2] pixel
    coordinates in each image. Many sub-pixel matches make the direction estimates far more
    precise than sparse features.

    The images are blurred by a 1 px Gaussian; OpenCV's DIS flow (forward-backward checked) gives
    the start; each sampled pixel is then refined by pyramidal Lucas-Kanade (21 px window, to
    0.001 px) and kept where the refined match maps back to within 0.05 px. DIS alone is biased
    by about 0.1 px at motions of a few pixels (measured against a synthetic capture: a 4° error
    in the stage direction from parallax); the refinement removes most of that.
    """
    import cv2

    # a 1 px blur first: demosaicing and compression leave pixel-scale patterns that bias
    # sub-pixel flow (measured: without it 2.2 deg of stage-direction error on DNG raws, 0.56 deg
    # on PNGs of the same synthetic capture; with it 0.29 and 0.15 deg)
    (ga, sa), (gb, _) = (
        _grey_small(image_a, max_side, blur_px=1.0),
        _grey_small(image_b, max_side, blur_px=1.0),
    )
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    forward = dis.calc(ga, gb, None)
    backward = dis.calc(gb, ga, None)
    h, w = ga.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    bx, by = xs + forward[..., 0], ys + forward[..., 1]
    back = cv2.remap(
        backward, bx, by, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan
    )
    consistent = np.hypot(forward[..., 0] + back[..., 0], forward[..., 1] + back[..., 1]) < 0.1
    gx, gy = cv2.Sobel(ga, cv2.CV_32F, 1, 0), cv2.Sobel(ga, cv2.CV_32F, 0, 1)
    textured = np.hypot(gx, gy) > np.percentile(np.hypot(gx, gy), 50)
    inside = (bx > 2) & (bx < w - 3) & (by > 2) & (by < h - 3)
    border = np.zeros_like(inside)
    border[8:-8, 8:-8] = True
    idx = np.flatnonzero(consistent & textured & inside & border)
    if len(idx) > samples:
        idx = np.random.default_rng(seed).choice(idx, samples, replace=False)
    p0 = np.stack([xs.ravel()[idx], ys.ravel()[idx]], -1).astype(np.float32).reshape(-1, 1, 2)
    start = np.stack([bx.ravel()[idx], by.ravel()[idx]], -1).astype(np.float32).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
    lk = {
        "winSize": (21, 21),
        "maxLevel": 2,
        "criteria": criteria,
        "flags": cv2.OPTFLOW_USE_INITIAL_FLOW,
    }
    if len(idx):
        p1, ok, _ = cv2.calcOpticalFlowPyrLK(ga, gb, p0, start.copy(), **lk)
        back, ok_back, _ = cv2.calcOpticalFlowPyrLK(gb, ga, p1, p0.copy(), **lk)
        keep = (
            (ok.ravel() == 1)
            & (ok_back.ravel() == 1)
            & (np.linalg.norm((back - p0).reshape(-1, 2), axis=1) < 0.05)
        )
    else:
        p1, keep = start, np.zeros(0, bool)
    pa = p0.reshape(-1, 2)[keep].astype(np.float64)
    pb = p1.reshape(-1, 2)[keep].astype(np.float64)
    return (pa + 0.5) / sa - 0.5, (pb + 0.5) / sa - 0.5
