"""Mitsuba and Cycles converge to the same images: every material class under every kind of
light, compared between converged renders of the two backends (neither is lfsynth's own).

Each case is a test object (a sphere; a pane for thin glass) of one material over a checkered
floor before a wall, lit by an area light, a point light, a sun (each with a faint sky) or a named
HDR environment, 40×40 px at 512 spp (1024 under the environment, whose bright sky spots a smooth
coat reflects: 2.4% apart at 512 spp, 1% at 2048). Asserted: the test object's mean radiance agrees
within 2%, and the whole 8-bit view has a PSNR of at least 30 dB between the backends (measured
37-53 dB).
Thin panes: Mitsuba renders them with ``volpath``, whose shadow rays pass the pane's
null-transmission lobe as Cycles' transparent shadows do (``path`` would leave what lies behind a
window dark under point and sun lights: measured 7% under a point light).
"""

from __future__ import annotations

import numpy as np
import pytest

from lfsynth import CameraGrid
from lfsynth.core.color import srgb_from_linear
from lfsynth.core.raycast import RayCaster
from lfsynth.synthesis.render.blender import BlenderRenderer
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer
from lfsynth.synthesis.scene import Scene, lights, look_at, materials, shapes, textures, transform
from lfsynth.synthesis.scene.environments import environment

CAMERA = CameraGrid(
    grid=(1, 1),
    resolution=(40, 40),
    baseline_m=(0.01, 0.01),
    focal_length_mm=35,
    sensor_size_mm=36,
    focus_distance_m=3.0,
    world_from_center=look_at((0, -3, 1.0), (0, 0, 0.5)),
)

MATERIALS = {
    "diffuse": materials.Diffuse((0.7, 0.5, 0.3)),
    "glossy": materials.Glossy((0.6, 0.3, 0.2), roughness=0.2),
    "smooth_glossy": materials.Glossy((0.2, 0.4, 0.6), roughness=0.0),
    "rough_conductor": materials.RoughConductor((0.9, 0.7, 0.4), roughness=0.15),
    "mirror": materials.Mirror(0.9, (0.05, 0.05, 0.05)),
    "thin_glass": materials.ThinGlass(1.5, (0.95, 0.95, 0.95)),
    "glass": materials.Glass(1.5),
}
LIGHTS = ("area", "point", "sun", "image")


def scene_of(material, light: str) -> Scene:
    scene = Scene("agreement", camera=CAMERA)
    scene.add(
        "floor",
        shapes.rectangle(6, 6),
        materials.Diffuse(textures.checker(64, 8)),
        transform(translate=(0, 0, 0)),
    )
    scene.add(
        "wall",
        shapes.rectangle(6, 3),
        materials.Diffuse((0.5, 0.6, 0.7)),
        transform(translate=(0, 1.5, 1.5), rotate_deg=(90, 0, 0)),
    )
    pane = isinstance(material, materials.ThinGlass)
    shape = shapes.rectangle(0.9, 0.9) if pane else shapes.sphere(0.45)
    scene.add(
        "object",
        shape,
        material,
        transform(translate=(0, 0, 0.5), rotate_deg=(90, 0, 0) if pane else (0, 0, 0)),
    )
    sky = lights.ConstantEnvironment((0.05, 0.05, 0.05))
    if light == "area":
        scene.add_area_light(
            "lamp",
            (8, 8, 8),
            1.0,
            1.0,
            transform(translate=(0.5, -0.5, 2.5), rotate_deg=(180, 0, 0)),
        )
        scene.add_light(sky)
    elif light == "point":
        scene.add_light(lights.PointLight((1.0, -1.5, 2.5), (6, 6, 6)))
        scene.add_light(sky)
    elif light == "sun":
        scene.add_light(lights.DirectionalLight((-0.4, 0.6, -1.0), (2, 2, 2)))
        scene.add_light(sky)
    else:
        scene.add_light(environment("courtyard", 40))
    return scene


@pytest.mark.parametrize("light", LIGHTS)
@pytest.mark.parametrize("name", list(MATERIALS))
def test_converged_renders_agree(name, light):
    scene = scene_of(MATERIALS[name], light)
    spp = 1024 if light == "image" else 512
    (a,) = MitsubaRenderer(scene, CAMERA).render_pass([(0, 0)], spp, 1)
    (b,) = BlenderRenderer(scene, CAMERA).render_pass([(0, 0)], spp, 1)
    a, b = a["color"], b["color"]
    labels = RayCaster.from_scene(scene).view(CAMERA, 0, 0, second_layer=False, edges=False)[
        "labels"
    ]
    region = labels == scene.object("object").label
    assert region.sum() > 100
    tolerance = 0.02
    ma, mb = a[region].mean(), b[region].mean()
    assert abs(mb / ma - 1) < tolerance, (ma, mb)
    error = np.mean((srgb_from_linear(a).astype(np.float64) - srgb_from_linear(b)) ** 2)
    assert 10 * np.log10(255.0**2 / error) >= 30.0
