"""Photometric refinement of the pose: align the scan's colours with several views.

Direct alignment on an image pyramid. Samples are scan surface points visible at the initial
pose, away from the scan's silhouette and on texture; each is projected with the pose
``θ = (rvec, tvec)`` into every refined view (the centre and the corner views) and its residual
is that view's grey value there minus a **transfer** ``f(c)`` of the sample's scanner colour
``c``. A scanner's colour camera has another exposure, white balance and tone curve than the
light field's camera, and an intensity-only scan another spectrum altogether, so ``f`` is a
cubic polynomial per channel, ``f(c) = b₀ + Σ_k (b_k1 c_k + b_k2 c_k² + b_k3 c_k³)`` — it takes
gain, bias, per-channel gains and gamma curves alike — fitted robustly (Huber-weighted least
squares) per level at the level's starting pose, then held, so it cannot absorb the texture.
On coarse levels the samples are pixels of the scan rendered at the initial pose, passed
through the same pyramid as the view, so both are blurred alike; on the finest level they are
the scan's own coloured points, at the scanner's resolution. A Huber loss (scipy
``least_squares``) keeps specular spots, shadows and occluders from pulling the pose. Coarse
levels widen the basin of convergence; the finest level sets the result.

Scans with intensity but no colours take the intensity as a grey colour
(:func:`.scans.appearance`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.groundtruth.autopick import scan_image
from lfsynth.groundtruth.pose import from_rvec_tvec, rvec_tvec
from lfsynth.groundtruth.scan_truth import ScanCaster
from lfsynth.groundtruth.scans import Scan, appearance


def sample_bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """float64 bilinear samples of ``image`` [Y, X] or [Y, X, C] at pixels ``x``, ``y`` [N]
    (pixel centres at integers; border pixels repeat outside): [N] or [N, C].

    (scipy, not ``cv2.remap``: OpenCV quantises the interpolation weights to 1/32 px, which
    flattens the small pose steps of numerical derivatives.)
    """
    from scipy.ndimage import map_coordinates

    image = np.asarray(image, np.float64)
    coords = np.stack([np.asarray(y, np.float64), np.asarray(x, np.float64)])
    if image.ndim == 2:
        return map_coordinates(image, coords, order=1, mode="nearest")
    return np.stack(
        [
            map_coordinates(image[..., k], coords, order=1, mode="nearest")
            for k in range(image.shape[2])
        ],
        axis=-1,
    )


def _gray01(rgb: np.ndarray) -> np.ndarray:
    return (np.nan_to_num(rgb, nan=0.0) @ np.array([0.299, 0.587, 0.114])).astype(np.float32)


def refine_photometric(
    views: dict[tuple[int, int], np.ndarray],
    caster: ScanCaster,
    meshes: list[Scan],
    scans: list[Scan],
    camera: CameraGrid,
    center_from_scan: np.ndarray,
    *,
    levels: int = 3,
    max_points: int = 20000,
    loss_scale: float = 0.03,
    seed: int = 0,
) -> tuple[np.ndarray, dict]:
    """Refine ``center_from_scan`` (float64 [4, 4]) against views of the light field.

    Args:
        views: ``{(v, h): uint8 [Y, X, 3]}`` the views to align with; the centre view must be
            among them (the samples are chosen there).
        caster: ``meshes`` (scan frame, vertex colours) placed at the initial pose.
        scans: the coloured scans (point clouds, or meshes whose vertices carry colours) in the
            scan frame, for the finest level.

    Returns the refined pose and a report (per level: samples, the transfer's coefficients,
    median absolute grey residual before and after).
    """
    v, h = camera.center_view
    if (v, h) not in views:
        raise ValueError("the centre view must be among the refined views")
    coloured = [replace(s, colors=appearance(s)) for s in scans if appearance(s) is not None]
    if not coloured:
        return center_from_scan, {"skipped": "the scans carry no colours or intensity"}
    colors, depth = scan_image(caster, meshes, camera, v, h)
    steady = _steady_surface(depth)
    observed = {key: _gray01(np.asarray(image, np.float32) / 255.0) for key, image in views.items()}
    center_from_view = {
        key: np.linalg.inv(camera.world_from_camera(*camera.center_view))
        @ camera.world_from_camera(*key)
        for key in views
    }
    rendered = np.nan_to_num(colors, nan=0.0).astype(np.float32)
    rng = np.random.default_rng(seed)
    rvec, tvec = rvec_tvec(center_from_scan)
    params = np.concatenate([rvec, tvec])
    report = {"views": [list(key) for key in views], "levels": []}
    for level in reversed(range(levels)):
        images, model, mask = _pyramid_level(observed, rendered, steady, level)
        s = 0.5**level
        Kl = {key: _level_K(camera.K(*key), s) for key in views}
        if level > 0:
            points, c = _pixel_samples(
                model,
                mask.astype(bool),
                depth,
                Kl[(v, h)],
                s,
                np.linalg.inv(center_from_scan),
                max_points,
                rng,
            )
        else:
            points, c = _point_samples(
                coloured,
                depth,
                steady.astype(bool),
                observed[(v, h)],
                camera.K(v, h),
                center_from_scan,
                max_points,
                rng,
            )
        if len(points) < 50:
            report["levels"].append({"level": level, "skipped": f"{len(points)} textured samples"})
            continue
        sample = _ViewSampler(images, Kl, center_from_view, points)
        params, entry = _refine_level(sample, c, params, loss_scale)
        report["levels"].append({"level": level, **entry})
    return from_rvec_tvec(params[:3], params[3:6]), report


def _steady_surface(depth: np.ndarray) -> np.ndarray:
    """uint8 [Y, X] mask of the rendered scan ``depth`` [Y, X] (m, NaN where no hit) away from
    its silhouette and depth steps (inverse-depth gradient under 2%, eroded by 9×9)."""
    import cv2

    hit = np.isfinite(depth)
    inv = np.where(hit, 1.0 / np.where(hit, depth, 1.0), 0.0)
    step = np.maximum(
        np.abs(cv2.Sobel(inv, cv2.CV_64F, 1, 0)), np.abs(cv2.Sobel(inv, cv2.CV_64F, 0, 1))
    )
    return cv2.erode(
        (hit & (step < 0.02 * np.maximum(inv, 1e-9))).astype(np.uint8), np.ones((9, 9), np.uint8)
    )


def _pyramid_level(
    observed: dict[tuple[int, int], np.ndarray],
    rendered: np.ndarray,
    steady: np.ndarray,
    level: int,
) -> tuple[dict[tuple[int, int], np.ndarray], np.ndarray, np.ndarray]:
    """The views' grey images, the rendered scan and its steady mask at pyramid ``level``
    (``level`` times ``cv2.pyrDown``; the mask resized by nearest and eroded by 3×3 each time)."""
    import cv2

    images, model, mask = dict(observed), rendered, steady
    for _ in range(level):
        images = {key: cv2.pyrDown(image) for key, image in images.items()}
        model = cv2.pyrDown(model)
        mask = cv2.erode(
            cv2.resize(mask, (model.shape[1], model.shape[0]), interpolation=cv2.INTER_NEAREST),
            np.ones((3, 3), np.uint8),
        )
    return images, model, mask


class _ViewSampler:
    """Grey values [views × N] of the scan-frame ``points`` [N, 3] under pose parameters ``p``
    (rvec, tvec of ``center_from_scan``), in every view of ``images`` with intrinsics ``Kl``."""

    def __init__(self, images, Kl, center_from_view, points):
        self.images = images
        self.Kl = Kl
        self.center_from_view = center_from_view
        self.points = points

    def __call__(self, p: np.ndarray) -> np.ndarray:
        T = from_rvec_tvec(p[:3], p[3:6])
        out = []
        for key, image in self.images.items():
            view_from_scan = np.linalg.inv(self.center_from_view[key]) @ T
            q = self.points @ view_from_scan[:3, :3].T + view_from_scan[:3, 3]
            k = self.Kl[key]
            # border pixels repeat outside the image, so leaving it never lowers the cost
            out.append(
                sample_bilinear(
                    image,
                    k[0, 0] * q[:, 0] / q[:, 2] + k[0, 2],
                    k[1, 1] * q[:, 1] / q[:, 2] + k[1, 2],
                )
            )
        return np.concatenate(out)


def _refine_level(
    sample: _ViewSampler, colors: np.ndarray, params: np.ndarray, loss_scale: float
) -> tuple[np.ndarray, dict]:
    """One pyramid level: fit the colour transfer of the samples' ``colors`` [N, 3] at the
    level's start ``params`` [6], hold it, and refine the pose with a Huber loss. Returns the
    refined parameters and the level's report."""
    from scipy.optimize import least_squares

    design = np.tile(transfer_design(colors), (len(sample.images), 1))
    at_start = sample(params)
    coefficients = _robust_fit(at_start, design, loss_scale)
    predicted = design @ coefficients
    before = at_start - predicted
    fit = least_squares(
        lambda p: sample(p) - predicted,
        params,
        loss="huber",
        f_scale=loss_scale,
        diff_step=1e-6,
        x_scale=1e-3,
        max_nfev=200,
    )
    return fit.x, {
        "samples": int(len(sample.points)),
        "transfer": coefficients.tolist(),
        "median_abs_residual_before": float(np.median(np.abs(before))),
        "median_abs_residual_after": float(np.median(np.abs(fit.fun))),
        "evaluations": int(fit.nfev),
    }


def _level_K(K: np.ndarray, scale: float) -> np.ndarray:
    """The 3×3 intrinsics of a pyramid level ``scale`` (0.5 per level; pixel centres kept)."""
    return np.array(
        [
            [K[0, 0] * scale, 0.0, (K[0, 2] + 0.5) * scale - 0.5],
            [0.0, K[1, 1] * scale, (K[1, 2] + 0.5) * scale - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )


def transfer_design(colors: np.ndarray) -> np.ndarray:
    """float64 [N, 10] design matrix of the colour transfer: 1, then ``c_k, c_k², c_k³`` of each
    channel of ``colors`` [N, 3] in [0, 1]."""
    c = np.asarray(colors, np.float64)
    return np.concatenate([np.ones((len(c), 1)), c, c**2, c**3], axis=1)


def _textured(gray: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """bool: pixels of ``mask`` whose gradient magnitude is above the median over the mask."""
    import cv2

    grad = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    return mask & (grad > np.percentile(grad[mask], 50)) if mask.any() else mask


def _pixel_samples(model, mask, depth, Kl, scale, scan_from_center, max_points, rng):
    """Scan-frame points [N, 3] and colours [N, 3] of textured pixels of the pyramid level."""
    ys, xs = np.nonzero(_textured(_gray01(model), mask))
    if len(ys) > max_points:
        keep = rng.choice(len(ys), max_points, replace=False)
        ys, xs = ys[keep], xs[keep]
    # the level's pixel centre in full-resolution pixels; depth there (nearest)
    fx_full, fy_full = (xs + 0.5) / scale - 0.5, (ys + 0.5) / scale - 0.5
    z = depth[
        np.clip(np.round(fy_full).astype(int), 0, depth.shape[0] - 1),
        np.clip(np.round(fx_full).astype(int), 0, depth.shape[1] - 1),
    ]
    ok = np.isfinite(z)
    xs, ys, z = xs[ok], ys[ok], z[ok]
    cam = np.stack([(xs - Kl[0, 2]) / Kl[0, 0] * z, (ys - Kl[1, 2]) / Kl[1, 1] * z, z], axis=1)
    return cam @ scan_from_center[:3, :3].T + scan_from_center[:3, 3], model[ys, xs].astype(
        np.float64
    )


def _point_samples(coloured, depth, steady, observed, K, center_from_scan, max_points, rng):
    """The scans' own coloured points [N, 3] (scan frame) and colours [N, 3] that the initial
    pose shows on the rendered surface (not behind it), away from silhouettes, on texture."""
    points = np.concatenate([s.points for s in coloured])
    c = np.concatenate([s.colors for s in coloured]).astype(np.float64)
    cam = points @ center_from_scan[:3, :3].T + center_from_scan[:3, 3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.round(K[0, 0] * cam[:, 0] / z + K[0, 2])
        y = np.round(K[1, 1] * cam[:, 1] / z + K[1, 2])
    Y, X = depth.shape
    inside = (z > 0) & (x >= 0) & (y >= 0) & (x < X) & (y < Y)
    xi, yi = np.where(inside, x, 0).astype(np.int64), np.where(inside, y, 0).astype(np.int64)
    surface = np.nan_to_num(depth[yi, xi], nan=-1e9)
    visible = inside & steady[yi, xi] & (np.abs(surface - z) < 0.003 * np.abs(surface) + 1e-3)
    informative = visible & _textured(observed, steady)[yi, xi]
    index = np.flatnonzero(informative)
    if len(index) > max_points:
        index = rng.choice(index, max_points, replace=False)
    return points[index], c[index]


def _robust_fit(observed: np.ndarray, design: np.ndarray, scale: float) -> np.ndarray:
    """Coefficients [P] of the Huber-weighted least-squares fit ``observed ≈ design @ b``
    (minimum norm where the design is rank-deficient, e.g. grey colours)."""
    weights = np.ones(len(observed))
    coefficients = np.zeros(design.shape[1])
    for _ in range(5):
        coefficients = np.linalg.lstsq(design * weights[:, None], observed * weights, rcond=1e-10)[
            0
        ]
        r = np.abs(observed - design @ coefficients)
        weights = np.sqrt(np.where(r <= scale, 1.0, scale / np.maximum(r, 1e-12)))
    return coefficients
