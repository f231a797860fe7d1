"""Synthetic focused plenoptic (2.0, Raytrix-style) raws with known truth.

Model (paraxial, in sensor pixels, in the raw's stored frame: the main lens's inversion undone,
as cameras store their raws upright): a point at virtual depth ν (its distance to the
micro-lens array in units of the array-sensor distance B) is imaged by micro-lens k (centre
``c_k``, diameter ``D``) at ``s = c_k + (X − c_k)/ν`` when the main lens's image would form
behind the array (Galilean, upright micro-images, as in Raytrix cameras) or at
``s = c_k − (X − c_k)/ν`` when it forms in front of it (Keplerian, inverted micro-images), so
it appears in every micro-image within ``ν·D/2`` of it. Equivalently, sensor pixel ``s`` under
lens k sees the ray through ``c_k`` with the main-lens aperture position set by ``δ = s − c_k``:
it samples a dense rendered light field (Mitsuba, n×n views spanning the aperture, focus at the
virtual depth ``ν_f``) at view ``c − δ·(n−1)/D`` (the ray leaves the micro-lens toward the
opposite side of the aperture) and at the pixel of the point ``Q = c_k ± ν_f·δ`` on the plane of
focus, scaled by ``σ`` Q-plane pixels per light-field pixel. A scene point of light-field
disparity ``d`` then has virtual depth ``ν = ν_f ∓ d·σ·(n−1)/D`` (``−`` Galilean, ``+``
Keplerian) and is imaged exactly as above — the simulator is the imaging equation, sampled. The
calibration XML is written as Raytrix writes it (y up,
:mod:`lfsynth.capture.raytrix_calibration`).

Three micro-lens types (focal lengths) are interleaved on the hexagonal lattice; type t is
sharp at virtual depth ``ν_t`` and blurs a point at ν into a disc of diameter
``D·|1/ν_t − 1/ν|`` (thin-lens defocus of the micro-lens), rendered as a Gaussian of σ = diameter/4
within the micro-image. Micro-images fall off at their rim (``white.png`` holds that fall-off: the
white image of the camera); Gaussian noise; 16-bit RGB PNG.
"""

from __future__ import annotations

import math
import os

import numpy as np

from lfsynth.capture.raytrix import DEFAULT_SCALE
from lfsynth.capture.raytrix_calibration import LensType, RaytrixCalibration, write_calibration
from lfsynth.core.images import write_image
from lfsynth.core.lightfield import LightField
from lfsynth.simulation.contract import Simulator, write_truth
from lfsynth.simulation.source import SOURCE_NAME, linear_views, render_source
from lfsynth.simulation.source import depth_range as source_depth_range

#: Virtual depth at which each of the three lens types is sharp, and the range it serves.
LENS_TYPES = ((2.4, 1.8, 3.0), (3.4, 2.9, 4.2), (4.8, 4.1, 6.0))


def calibration_for(
    diameter_px: float, rotation_deg: float, rng: np.random.Generator, base_y_deg: float = 60.0
) -> RaytrixCalibration:
    """A hexagonal three-type layout (:data:`LENS_TYPES`) with a random offset within a lens;
    ``base_y_deg`` +60 or −60: the sense of the second basis vector on the image (y down; a real
    R42 file's is +60 there, −60 in its own y-up frame)."""
    base_y = (0.5, math.copysign(math.sqrt(3) / 2, base_y_deg))
    return RaytrixCalibration(
        float(diameter_px),
        math.radians(rotation_deg),
        tuple(rng.uniform(-0.5, 0.5, 2) * diameter_px),
        (1.0, 0.0),
        base_y,
        tuple(LensType((t, 0), lo, hi) for t, (_, lo, hi) in enumerate(LENS_TYPES)),
    )


def output_scale(diameter_px: float) -> float:
    """Q-plane pixels per output pixel of the renderer's default (raw px per output px)."""
    return DEFAULT_SCALE


def nearest_lens(centres: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index [N] of the nearest lens centre and the offset [N, 2] from it, for points [N, 2]."""
    from scipy.spatial import cKDTree

    dist, index = cKDTree(centres).query(xy, workers=-1)
    return index, xy - centres[index]


def synthesize(
    linear: np.ndarray,
    disparity: np.ndarray,
    calib: RaytrixCalibration,
    size: tuple[int, int],
    focus_depth: float,
    sigma: float,
    noise: float,
    rng: np.random.Generator,
    defocus: bool = True,
    galilean: bool = True,
):
    """The raw of a light field: float [n, n, Y, X, 3] linear views and [n, n, Y, X] disparity
    (px per view step) → float [H, W, 3] raw in [0, 1], and per pixel its lens index [H·W],
    offset from the lens centre [H·W, 2] and virtual depth [H·W] (see the module docstring),
    and the white image float [H, W] (the micro-images' fall-off).
    ``defocus=False`` skips the micro-lens blur (for timing runs at full sensor size);
    ``galilean=False`` images Keplerian (inverted) micro-images."""
    from scipy.ndimage import map_coordinates

    H, W = size
    D = calib.diameter_px
    n = linear.shape[0]
    c = (n - 1) / 2
    resolution = linear.shape[2:4]
    centres, _, types = calib.lenses(H, W, margin=0.0)
    ys, xs = np.mgrid[0:H, 0:W]
    pixels = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)
    lens, delta = nearest_lens(centres, pixels)
    q = centres[lens] + (1.0 if galilean else -1.0) * focus_depth * delta
    coords = [
        np.clip(c - delta[:, 1] * (n - 1) / D, 0, n - 1),
        np.clip(c - delta[:, 0] * (n - 1) / D, 0, n - 1),
        (resolution[0] - 1) / 2 + (q[:, 1] - (H - 1) / 2) / sigma,
        (resolution[1] - 1) / 2 + (q[:, 0] - (W - 1) / 2) / sigma,
    ]
    image = np.stack(
        [map_coordinates(linear[..., k], coords, order=1, mode="nearest") for k in range(3)], -1
    )
    nu = (
        focus_depth
        + (-1.0 if galilean else 1.0)
        * map_coordinates(np.nan_to_num(disparity, nan=0.0), coords, order=1, mode="nearest")
        * sigma
        * (n - 1)
        / D
    )
    # micro-lens defocus: blur levels blended per pixel, normalised inside the micro-images
    r = np.linalg.norm(delta, axis=1) / (0.5 * D)
    rim = np.clip(1.0 - r**8, 0.0, 1.0)
    blur_sigma = (
        D
        * np.abs(
            1.0 / np.array([LENS_TYPES[t][0] for t in types])[lens] - 1.0 / np.maximum(nu, 1.05)
        )
        / 4.0
    )
    levels = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.5]) if defocus else np.array([0.0])
    mask = rim.reshape(H, W)
    blurred = defocused(image.reshape(H, W, 3), mask, blur_sigma, levels)
    raw = blurred * rim[:, None] + rng.normal(0.0, noise, blurred.shape)
    return raw.reshape(H, W, 3), lens, delta, nu, mask


def defocused(
    image: np.ndarray, mask: np.ndarray, blur_sigma: np.ndarray, levels: np.ndarray
) -> np.ndarray:
    """float [H·W, 3]: the float [H, W, 3] image blurred per pixel by a Gaussian of
    ``blur_sigma`` [H·W] px, blended linearly between blur ``levels`` (σ, px; the first 0),
    each normalised inside the micro-images (``mask`` [H, W]: their fall-off)."""
    from scipy.ndimage import gaussian_filter

    H, W = mask.shape
    stack = []
    for s in levels:
        if s == 0:
            stack.append(image)
            continue
        weight = gaussian_filter(mask, s)
        stack.append(
            np.stack([gaussian_filter(image[..., k] * mask, s) for k in range(3)], -1)
            / np.maximum(weight, 1e-6)[..., None]
        )
    stack = np.stack(stack).reshape(len(levels), H * W, 3)
    position = np.interp(np.clip(blur_sigma, 0, levels[-1]), levels, np.arange(len(levels)))
    lo = np.floor(position).astype(int)
    hi = np.minimum(lo + 1, len(levels) - 1)
    frac = (position - lo)[:, None]
    rows = np.arange(H * W)
    return stack[lo, rows] * (1 - frac) + stack[hi, rows] * frac


def simulate_raytrix(
    scene,
    out_dir: str,
    *,
    size: tuple[int, int] = (480, 640),
    diameter_px: float = 16.0,
    rotation_deg: float = 0.3,
    views: int = 9,
    focus_depth: float = 3.6,
    depth_range: tuple[float, float] = (2.3, 5.6),
    spp: int = 32,
    noise: float = 0.002,
    seed: int = 0,
    galilean: bool = True,
    base_y_deg: float = 60.0,
    on_view=None,
) -> dict:
    """Render ``scene`` and write ``raw.png``, ``white.png`` (its micro-images' fall-off),
    ``calib.xml``, ``source.h5`` (the dense light field with GT; its centre view is the pinhole
    reference) and ``truth.json`` (per-lens true virtual depth) into ``out_dir``. The scene's
    depth range is mapped onto ``depth_range`` virtual depths; ``galilean`` and ``base_y_deg``
    choose the camera (see the module docstring and :func:`calibration_for`)."""
    rng = np.random.default_rng(seed)
    os.makedirs(out_dir, exist_ok=True)
    H, W = size
    D = float(diameter_px)
    sigma = output_scale(D)  # light-field pixels at the renderer's output scale
    calib = calibration_for(D, rotation_deg, rng, base_y_deg)
    centres, _, types = calib.lenses(H, W, margin=0.0)
    resolution = (int(round(H / sigma)), int(round(W / sigma)))
    camera = source_camera(scene, resolution, views, D, sigma, focus_depth, depth_range, galilean)
    source = render_source(scene, out_dir, camera, spp, seed, on_view)
    with LightField(source) as lf:
        linear = linear_views(lf, views)
        disparity = lf.gt_all("disparity").astype(np.float64)
    raw, lens, delta, nu, white = synthesize(
        linear, disparity, calib, (H, W), focus_depth, sigma, noise, rng, galilean=galilean
    )
    write_image(os.path.join(out_dir, "raw.png"), _uint16(raw))
    write_image(os.path.join(out_dir, "white.png"), _uint16(white))
    write_calibration(os.path.join(out_dir, "calib.xml"), calib)
    truth = {
        "diameter_px": D,
        "focus_depth": focus_depth,
        "depth_range": list(depth_range),
        "sigma_q_per_lf_px": sigma,
        "galilean": galilean,
        "views": views,
        "resolution": list(resolution),
        "calibration": calib.to_dict(),
        "lens_centres": centres.tolist(),
        "lens_types": types.tolist(),
        "lens_virtual_depth": lens_virtual_depth(lens, delta, nu, len(centres), D).tolist(),
    }
    write_truth(out_dir, truth)
    return truth


def source_camera(
    scene,
    resolution: tuple[int, int],
    views: int,
    diameter_px: float,
    sigma: float,
    focus_depth: float,
    depth_range: tuple[float, float],
    galilean: bool,
):
    """The dense source light field's camera: ``views`` × ``views`` of ``resolution``, its
    baseline fitted so that the scene's near and far depths land on ``depth_range`` virtual
    depths (the nearer object has the larger disparity)."""
    n = views
    camera = scene.camera.replace(grid=(n, n), resolution=resolution)
    z_near, z_far = source_depth_range(scene, camera)

    def to_disparity(nu: float) -> float:
        return (-1.0 if galilean else 1.0) * (nu - focus_depth) * diameter_px / (sigma * (n - 1))

    near, far = depth_range if galilean else depth_range[::-1]
    return camera.fit_disparity(z_near, z_far, to_disparity(near), to_disparity(far))


def lens_virtual_depth(
    lens: np.ndarray, delta: np.ndarray, nu: np.ndarray, count: int, diameter_px: float
) -> np.ndarray:
    """float64 [count] per-lens truth: the median virtual depth its micro-image's central region
    (within 0.15 diameters of its centre) sees; NaN for lenses without one (from
    :func:`synthesize`'s per-pixel lens index, offset and virtual depth)."""
    central = np.linalg.norm(delta, axis=1) < 0.15 * diameter_px
    lens_depth = np.full(count, np.nan)
    order = np.argsort(lens[central])
    grouped = np.split(nu[central][order], np.flatnonzero(np.diff(lens[central][order])) + 1)
    for k, values in zip(np.unique(lens[central]), grouped):
        lens_depth[k] = float(np.median(values))
    return lens_depth


def _uint16(image: np.ndarray) -> np.ndarray:
    """uint16 codes of a float image in [0, 1] (rounded, clipped)."""
    return np.clip(np.round(image * 65535.0), 0, 65535).astype(np.uint16)


SIMULATOR = Simulator(
    "raytrix",
    "a focused plenoptic 2.0 (Raytrix-style) raw with three lens types",
    ("raw.png", "white.png", "calib.xml", SOURCE_NAME, "truth.json"),
    simulate_raytrix,
)
