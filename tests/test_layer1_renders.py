"""Layer 1 against the renders themselves, not against the ground-truth code.

Small bright markers are seen only in a curved mirror (convex and concave, alpha 1) or only
through thick glass (a ball and a slab). Mitsuba renders the light field; each marker's image is
found in every view by its intensity centroid and its EPI slope fitted across the centre row
and column. The ray caster's layer-1 disparity (and vertical disparity) at the marker's
centre-view pixel must agree within 0.05 px. Then photo-consistency: on a pure mirror and clear
glass reflecting or refracting a textured room, warping every view onto the centre view with
the layer-1 disparities reproduces it (>= 30 dB), and clearly better than with the wrong sign.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import lfsynth
from lfsynth import CameraGrid
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene import Scene, lights, materials, shapes, textures, transform

CAMERA = CameraGrid(
    grid=(5, 5),
    resolution=(160, 160),
    baseline_m=(0.03, 0.03),
    focal_length_mm=120,
    sensor_size_mm=36,
    focus_distance_m=3.0,
)
FLIP = (180.0, 0.0, 0.0)  # a rectangle turned to face -z (towards the camera at the origin)
TOLERANCE_PX = 0.05


def markers(
    scene: Scene, z: float, facing_camera: bool, spread: float, count: int, size: float
) -> None:
    """A ``count`` × ``count`` grid of emitting squares at depth ``z`` (camera frame) on a black
    wall just behind them (so that every path between the markers ends on a surface too)."""
    turn = FLIP if facing_camera else (0.0, 0.0, 0.0)
    for i, y in enumerate(np.linspace(-spread, spread, count)):
        for j, x in enumerate(np.linspace(-spread, spread, count)):
            scene.add(
                f"marker_{i}_{j}",
                shapes.rectangle(size, size),
                materials.Emitter((8.0, 8.0, 8.0)),
                transform(translate=(x, y, z), rotate_deg=turn),
            )
    behind = z + (0.02 if facing_camera else -0.02)
    scene.add(
        "wall",
        shapes.rectangle(40.0, 40.0),
        materials.Diffuse((0.0, 0.0, 0.0)),
        transform(translate=(0.0, 0.0, behind), rotate_deg=turn),
    )


def marker_scene(kind: str) -> Scene:
    scene = Scene(f"markers_{kind}", camera=CAMERA)
    if kind == "convex mirror":  # a chrome ball; the markers behind the camera
        scene.add(
            "optic",
            shapes.sphere(0.35, (128, 256)),
            materials.Mirror(1.0),
            transform(translate=(0.0, 0.0, 2.6)),
        )
        markers(scene, -0.3, False, 2.4, 5, 0.45)
    elif (
        kind == "concave mirror"
    ):  # a shaving mirror dish turned to the camera; markers behind the camera
        scene.add(
            "optic",
            shapes.spherical_cap(3.0, 16.0, (64, 128)),
            materials.Mirror(1.0),
            transform(translate=(0.0, 0.0, 2.2), rotate_deg=FLIP),
        )
        markers(scene, -0.6, False, 0.5, 5, 0.07)
    elif kind == "glass ball":  # the markers behind the ball, hidden by it in every view
        scene.add(
            "optic",
            shapes.sphere(0.4, (128, 256)),
            materials.Glass(1.5),
            transform(translate=(0.0, 0.0, 2.4)),
        )
        markers(scene, 4.6, True, 0.05, 3, 0.02)
    elif kind == "glass slab":  # a 30 cm slab covering the view; the markers behind it
        scene.add(
            "optic",
            shapes.box((3.0, 3.0, 0.3)),
            materials.Glass(1.5),
            transform(translate=(0.0, 0.0, 2.2)),
        )
        markers(scene, 3.4, True, 0.6, 5, 0.05)
    return scene


def blobs(image: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Intensity centroids (x, y) of the bright blobs of ``image`` [Y, X] lying wholly in
    ``mask``."""
    level = 0.25 * float(image.max())
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        (image > level).astype(np.uint8), connectivity=8
    )
    out = []
    for k in range(1, count):
        x0, y0, w, h, area = stats[k]
        if (
            area < 4
            or x0 <= 1
            or y0 <= 1
            or x0 + w >= image.shape[1] - 1
            or y0 + h >= image.shape[0] - 1
        ):
            continue
        region = labels == k
        grown = cv2.dilate(region.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        if not mask[grown].all():
            continue
        ys, xs = np.nonzero(grown)
        weights = np.clip(image[ys, xs] - 0.05 * level, 0, None)
        out.append(
            (
                float((xs * weights).sum() / weights.sum()),
                float((ys * weights).sum() / weights.sum()),
            )
        )
    return out


def pattern_shift(reference: np.ndarray, image: np.ndarray) -> tuple[float, float]:
    """The (dx, dy) that moves the marker pattern of ``reference`` onto ``image`` (phase
    correlation of the two images: a first guess that tells which blob is which)."""
    (dx, dy), _ = cv2.phaseCorrelate(reference.astype(np.float64), image.astype(np.float64))
    return dx, dy


def bilinear(field: np.ndarray, x: float, y: float) -> float:
    x0, y0 = int(math.floor(x)), int(math.floor(y))
    fx, fy = x - x0, y - y0
    patch = field[y0 : y0 + 2, x0 : x0 + 2]
    return float(
        patch[0, 0] * (1 - fx) * (1 - fy)
        + patch[0, 1] * fx * (1 - fy)
        + patch[1, 0] * (1 - fx) * fy
        + patch[1, 1] * fx * fy
    )


def tracked_slopes(lf) -> list[dict]:
    """Every marker of the centre view: its centroid, the EPI slopes fitted to its centroids
    along the centre row and column (as disparities, px per view step), and the GT there."""
    cam = lf.camera
    cv, ch = cam.center_view
    luma = lambda v, h: lf.view_linear(v, h).astype(np.float32).mean(axis=2)  # noqa: E731
    optic = lf.gt("labels", cv, ch) == 1
    valid = optic & lf.gt("valid", cv, ch, layer=1)
    found, shifts = [], {}
    for x, y in blobs(luma(cv, ch), valid):
        track = {"x": x, "y": y}
        for axis in ("h", "v"):
            centre = ch if axis == "h" else cv
            count = cam.H if axis == "h" else cam.V
            steps, positions = [0], [(x, y)]
            for step in [k for k in range(-centre, count - centre) if k != 0]:
                view = luma(cv, ch + step) if axis == "h" else luma(cv + step, ch)
                shift = shifts.setdefault((axis, step), pattern_shift(luma(cv, ch), view))
                guess = (x + shift[0], y + shift[1])
                candidates = blobs(view, np.ones_like(optic))
                near = min(
                    candidates,
                    key=lambda c: math.hypot(c[0] - guess[0], c[1] - guess[1]),
                    default=None,
                )
                if near is None or math.hypot(near[0] - guess[0], near[1] - guess[1]) > 2.0:
                    break
                steps.append(step)
                positions.append(near)
            if len(steps) == count:
                slope = np.polyfit(steps, [p[0] if axis == "h" else p[1] for p in positions], 1)[0]
                track[f"measured_{axis}"] = -slope  # x_h = x_c - d (h - ch)
        if "measured_h" in track and "measured_v" in track:
            track["gt_h"] = bilinear(lf.gt("disparity", cv, ch, layer=1), x, y)
            track["gt_v"] = bilinear(lf.gt("disparity_vertical", cv, ch, layer=1), x, y)
            found.append(track)
    return found


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    root = tmp_path_factory.mktemp("layer1")
    out = {}
    for kind in ("convex mirror", "concave mirror", "glass ball", "glass slab"):
        path = root / f"{kind.replace(' ', '_')}.h5"
        render_lightfield(marker_scene(kind), str(path), RenderSettings(spp=64, linear="float32"))
        out[kind] = path
    return out


@pytest.mark.parametrize("kind", ["convex mirror", "concave mirror", "glass ball", "glass slab"])
def test_layer1_disparity_is_the_slope_of_the_markers_images(rendered, kind):
    with lfsynth.open(rendered[kind]) as lf:
        tracks = tracked_slopes(lf)
        surface = lf.gt("disparity", *lf.camera.center_view)[
            lf.gt("labels", *lf.camera.center_view) == 1
        ]
    assert len(tracks) >= 4, f"only {len(tracks)} markers tracked"
    errors_h = [abs(t["measured_h"] - t["gt_h"]) for t in tracks]
    errors_v = [abs(t["measured_v"] - t["gt_v"]) for t in tracks]
    assert max(errors_h) <= TOLERANCE_PX, (kind, tracks)
    assert max(errors_v) <= TOLERANCE_PX, (kind, tracks)
    # the check can fail: the surface's own disparity is not what the markers' images do
    assert np.median([abs(t["measured_h"] - np.median(surface)) for t in tracks]) > 4 * TOLERANCE_PX


def room_scene(kind: str) -> Scene:
    """A pure mirror ball reflecting a textured wall behind the camera, or a clear glass ball
    refracting a textured wall behind it (the camera's side dark, so that the glass's weak
    reflection adds little), under a uniform sky."""
    scene = Scene(f"room_{kind}", camera=CAMERA.replace(resolution=(128, 128)))
    texture = textures.noise(256, cells=6.0, octaves=2, seed=3)
    if kind == "mirror":
        scene.add(
            "optic",
            shapes.sphere(0.35, (128, 256)),
            materials.Mirror(1.0),
            transform(translate=(0.0, 0.0, 2.6)),
        )
        scene.add(
            "room",
            shapes.rectangle(8.0, 8.0),
            materials.Diffuse(texture),
            transform(translate=(0.0, 0.0, -1.5)),
        )
    else:
        scene.add(
            "optic",
            shapes.sphere(0.4, (128, 256)),
            materials.Glass(1.5),
            transform(translate=(0.0, 0.0, 2.4)),
        )
        scene.add(
            "room",
            shapes.rectangle(3.0, 3.0),
            materials.Diffuse(texture),
            transform(translate=(0.0, 0.0, 4.6), rotate_deg=FLIP),
        )
    scene.add_light(lights.ConstantEnvironment((1.0, 1.0, 1.0)))
    return scene


def warped_psnr(lf, sign: float) -> float:
    """PSNR (dB, 8-bit) of every view warped onto the centre view with ``sign`` × the layer-1
    disparities, over the optic's pixels with a valid layer 1."""
    cam = lf.camera
    cv, ch = cam.center_view
    d, dv = lf.gt("disparity", cv, ch, layer=1), lf.gt("disparity_vertical", cv, ch, layer=1)
    mask = (lf.gt("labels", cv, ch) == 1) & lf.gt("valid", cv, ch, layer=1)
    mask = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    centre = lf.view(cv, ch).astype(np.float32)
    ys, xs = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float32)
    errors = []
    for v, h in cam.views():
        if (v, h) == (cv, ch):
            continue
        map_x = (xs - sign * np.nan_to_num(d) * (h - ch)).astype(np.float32)
        map_y = (ys - sign * np.nan_to_num(dv) * (v - cv)).astype(np.float32)
        warped = cv2.remap(
            lf.view(v, h).astype(np.float32),
            map_x,
            map_y,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT,
        )
        errors.append(((warped - centre)[mask] ** 2).mean())
    return float(10 * np.log10(255.0**2 / np.mean(errors)))


@pytest.mark.parametrize("kind", ["mirror", "glass"])
def test_views_warped_with_layer1_reproduce_the_centre_view(tmp_path, kind):
    path = tmp_path / f"{kind}.h5"
    render_lightfield(room_scene(kind), str(path), RenderSettings(spp=64))
    with lfsynth.open(path) as lf:
        right, flipped = warped_psnr(lf, 1.0), warped_psnr(lf, -1.0)
    assert right >= 30.0, (kind, right, flipped)
    assert right >= flipped + 2.0, (kind, right, flipped)
