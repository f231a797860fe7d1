"""Helpers the render tests share (Mitsuba and Blender): a test scene, PSNR, view warping."""

from __future__ import annotations

import cv2
import numpy as np

from lfsynth import CameraGrid
from lfsynth.synthesis.scene import Scene, lights, materials, shapes, textures, transform


def opaque_scene(camera: CameraGrid) -> Scene:
    """A slanted textured wall, a sphere and a turned box: all Lambertian, lit by a constant sky."""
    scene = Scene("opaque", camera=camera)
    scene.add(
        "wall",
        shapes.rectangle(8, 8),
        materials.Diffuse(textures.noise(512, cells=24, seed=4)),
        transform(translate=(0, 0, 3.5), rotate_deg=(170, 15, 0)),
    )
    scene.add(
        "ball",
        shapes.sphere(0.35, (48, 96)),
        materials.Diffuse(textures.noise(256, cells=12, seed=5)),
        transform(translate=(-0.25, 0.1, 1.9)),
    )
    scene.add(
        "box",
        shapes.box((0.4, 0.4, 0.4)),
        materials.Diffuse(textures.noise(256, cells=6, seed=6)),
        transform(translate=(0.45, -0.2, 2.4), rotate_deg=(20, 35, 0)),
    )
    scene.add_light(lights.ConstantEnvironment((0.8, 0.8, 0.8)))
    return scene


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / mse))


def warp_to_centre(lf, v: int, h: int, sign: float = 1.0):
    """View (v, h) warped onto the centre view with the centre's GT disparity, and where it is
    valid."""
    cam = lf.camera
    cv, ch = cam.center_view
    d = lf.gt("disparity", cv, ch).astype(np.float32)
    ys, xs = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float32)
    ratio = cam.baseline_m[1] / cam.baseline_m[0]
    map_x = xs - sign * d * (h - ch)
    map_y = ys - sign * d * ratio * (v - cv)
    warped = cv2.remap(
        lf.view(v, h), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )
    # visible in both: the surface seen there in view (v, h) is the centre's surface (same depth)
    depth_c = lf.gt("depth", cv, ch)
    depth_vh = cv2.remap(
        lf.gt("depth", v, h),
        map_x,
        map_y,
        cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )
    edges = cv2.dilate(
        (lf.gt("edges", cv, ch) | ~np.isfinite(depth_c)).astype(np.uint8), np.ones((3, 3), np.uint8)
    ).astype(bool)
    inside = (map_x >= 1) & (map_x <= cam.width - 2) & (map_y >= 1) & (map_y <= cam.height - 2)
    visible = inside & ~edges & (np.abs(depth_vh - depth_c) < 0.01 * depth_c)
    return warped, visible
