"""Default scene: textured box, glossy sphere, a mirror and a dirty glass pane before a printed
panel.

The demo scene of ``make demo``: every material class whose ground truth lfsynth makes exact is
in view — Lambertian texture (box, floor, wall), glossy plastic (sphere), a partial mirror
(``base + alpha * reflection``, layer 1 = the mirrored scene) and a thin glass pane whose layer 1
is the printed panel behind it. GT: depth, disparity, normals, labels, material classes, edges,
layer 1 in the mirror and through the pane. World frame: z up, metres; the camera looks along +y.
"""

from __future__ import annotations

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.synthesis.scene import Scene, lights, look_at, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "demo"

#: Stand-up rotation: a rectangle (normal +z, texture up = +y) turned to face -y (the camera),
#: texture up = +z.
FACE_CAMERA = (90.0, 0.0, 0.0)


def camera_grid() -> CameraGrid:
    """9×9 views of 512², 20 mm baseline, 40 mm lens on 36 mm, zero disparity at 3 m."""
    return CameraGrid(
        grid=(9, 9),
        resolution=(512, 512),
        baseline_m=(0.02, 0.02),
        focal_length_mm=40.0,
        sensor_size_mm=36.0,
        focus_distance_m=3.0,
        world_from_center=look_at(eye=(0.0, -3.0, 1.0), target=(0.0, 0.0, 0.7)),
    )


def build(
    seed: int = 0,
    mirror_alpha: float = 0.85,
    glossy_roughness: float = 0.05,
    pane_dirt: float = 0.4,
    light: float = 6.0,
    sphere_segments: int = 48,
) -> Scene:
    """The default scene; ``seed`` varies every texture, the rest the materials and the light."""
    scene = Scene("default", camera=camera_grid(), category=CATEGORY, description=summary(__doc__))
    scene.add(
        "floor",
        shapes.rectangle(6.0, 6.0),
        materials.Diffuse(textures.checker(512, 24, ((0.12, 0.12, 0.12), (0.55, 0.5, 0.45)))),
    )
    scene.add(
        "wall",
        shapes.rectangle(6.0, 3.0),
        materials.Diffuse(textures.noise(1024, cells=24, seed=seed)),
        transform(translate=(0.0, 1.8, 1.5), rotate_deg=FACE_CAMERA),
    )
    scene.add(
        "side_wall",
        shapes.rectangle(6.0, 3.0),
        materials.Diffuse(textures.stripes(512, 20, 30.0, ((0.1, 0.3, 0.15), (0.7, 0.65, 0.4)))),
        transform(translate=(-1.9, 0.0, 1.5), rotate_deg=(90.0, 0.0, 90.0)),
    )
    scene.add(
        "box",
        shapes.box((0.5, 0.5, 0.5)),
        materials.Diffuse(textures.dots(512, count=300, radius=0.02, seed=seed + 1)),
        transform(translate=(-0.8, 0.25, 0.25), rotate_deg=(0.0, 0.0, 30.0)),
    )
    scene.add(
        "sphere",
        shapes.sphere(0.3, (sphere_segments, 2 * sphere_segments)),
        materials.Glossy((0.1, 0.25, 0.6), roughness=glossy_roughness),
        transform(translate=(-0.15, -0.35, 0.3)),
    )
    scene.add(
        "mirror",
        shapes.rectangle(0.8, 1.0),
        materials.Mirror(alpha=mirror_alpha, base=(0.05, 0.05, 0.05)),
        transform(translate=(0.85, 0.35, 0.6), rotate_deg=(90.0, 0.0, -40.0)),
    )
    scene.add(
        "panel",
        shapes.rectangle(0.9, 0.9),
        materials.Diffuse(textures.print_like(1024, seed=seed + 2)),
        transform(translate=(0.05, 1.1, 0.75), rotate_deg=FACE_CAMERA),
    )
    scene.add(
        "pane",
        shapes.rectangle(0.7, 0.7),
        dirty_pane(pane_dirt, seed + 3),
        transform(translate=(0.1, 0.6, 0.75), rotate_deg=FACE_CAMERA),
    )
    scene.add_area_light(
        "light",
        (light, light, light),
        1.5,
        1.5,
        transform(translate=(0.0, -1.0, 3.2), rotate_deg=(180.0, 0.0, 0.0)),
    )
    scene.add_light(lights.ConstantEnvironment((0.25, 0.25, 0.28)))
    return scene


def dirty_pane(amount: float, seed: int) -> materials.ThinGlass:
    """Thin glass (IOR 1.5) whose transmission ``amount`` of band-limited dirt dims (a texture)."""
    dirt = textures.noise_field((512, 512), cells=10, octaves=3, seed=seed)
    tint = (
        1.0
        - amount
        * np.clip(dirt - 0.3, 0.0, 1.0)[..., None]
        * np.array([1.0, 1.0, 1.1], np.float32)
        / 0.7
    )
    return materials.ThinGlass(
        1.5, textures.Texture(np.clip(tint, 0, 1), {"kind": "dirt", "amount": amount, "seed": seed})
    )
