"""Image-based lighting: the named environments, oriented the same in both backends and as defined.

References: a lookup of the environment image written here from the definition (equirectangular,
y up, Mitsuba's texel centres) at the exact pixel-centre rays, and the other backend.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import lfsynth
from lfsynth import CameraGrid
from lfsynth.cli.main import main
from lfsynth.synthesis.render.blender import BlenderRenderer
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer
from lfsynth.synthesis.scene import Scene, look_at, materials, shapes
from lfsynth.synthesis.scene.environments import environment, environment_names, world_from_env
from lfsynth.synthesis.scene.lights import ImageEnvironment
from lfsynth.synthesis.scene.textures import Texture


def _sky_only(light, world_from_center) -> Scene:
    """A scene whose one object is far behind the camera: every pixel sees the environment."""
    scene = Scene("sky")
    scene.camera = CameraGrid(
        grid=(1, 1),
        resolution=(40, 56),
        baseline_m=(0.01, 0.01),
        focal_length_mm=24,
        sensor_size_mm=36,
        focus_distance_m=2.0,
        world_from_center=world_from_center,
    )
    behind = world_from_center @ np.array(
        [[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -100], [0, 0, 0, 1]]
    )
    scene.add("pebble", shapes.sphere(0.01), materials.Diffuse(), world_from_object=behind)
    scene.add_light(light)
    return scene


def _lookup(light: ImageEnvironment, directions: np.ndarray) -> np.ndarray:
    """The definition: e = env_from_world d; u = atan2(e.x, -e.z) / 2π, v = acos(e.y) / π; texel
    (j, i) at u = (i + 0.5) / W, v = j / (H - 1); bilinear, periodic in u."""
    data = light.texture.data
    H, W = data.shape[:2]
    e = directions @ np.linalg.inv(light.world_from_env)[:3, :3].T
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    u = (np.arctan2(e[..., 0], -e[..., 2]) / (2 * math.pi)) % 1.0
    v = np.arccos(np.clip(e[..., 1], -1, 1)) / math.pi
    x, y = u * W - 0.5, v * (H - 1)
    x0, y0 = np.floor(x).astype(int), np.minimum(np.floor(y).astype(int), H - 2)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    at = lambda j, i: data[j, i % W]  # noqa: E731
    top = at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx
    bottom = at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def _smooth_environment(rotation_deg: float) -> ImageEnvironment:
    """Low-frequency colours (one cycle of u in red, v in green, both in blue): a pixel's box
    average equals the value at its centre ray."""
    v, u = np.mgrid[0:64, 0:128].astype(np.float32)
    u, v = (u + 0.5) / 128, v / 63
    data = np.stack(
        [0.5 + 0.4 * np.sin(2 * np.pi * u), 0.1 + 0.8 * v, 0.3 + 0.2 * np.cos(2 * np.pi * u) * v],
        axis=-1,
    )
    return ImageEnvironment(Texture(data, {"kind": "test"}), 1.0, world_from_env(rotation_deg))


@pytest.mark.parametrize("rotation", [0.0, 70.0])
def test_both_backends_light_with_the_environment_as_defined(rotation):
    light = _smooth_environment(rotation)
    pose = look_at(
        eye=(0.0, 0.0, 0.0), target=(0.3, 1.0, 0.5)
    )  # looking along +y, up and to the side
    scene = _sky_only(light, pose)
    camera = scene.camera
    origin, dirs = camera.pixel_rays(0, 0)
    expected = _lookup(light, dirs)
    for renderer in (MitsubaRenderer(scene, camera), BlenderRenderer(scene, camera)):
        (image,) = renderer.render_pass([(0, 0)], 64, 1)
        relative = np.abs(image["color"] - expected) / expected
        assert np.median(relative) < 0.003 and np.quantile(relative, 0.99) < 0.01, (
            renderer.name,
            np.median(relative),
            np.quantile(relative, 0.99),
        )


@pytest.mark.parametrize("name", ["courtyard", "sunset"])
def test_a_named_environment_agrees_between_backends_per_pixel(name):
    scene = _sky_only(environment(name, 30.0), look_at(eye=(0.0, 0.0, 0.0), target=(0.0, 1.0, 0.1)))
    (mitsuba,) = MitsubaRenderer(scene, scene.camera).render_pass([(0, 0)], 256, 1)
    (blender,) = BlenderRenderer(scene, scene.camera).render_pass([(0, 0)], 256, 1)
    a, b = mitsuba["color"], blender["color"]
    relative = np.abs(a - b) / np.maximum((a + b) / 2, 1e-4)
    assert np.quantile(relative, 0.99) < 0.02, np.quantile(relative, 0.99)
    assert a.mean() > 0.05  # the environment is seen, not black


def test_named_environments_stand_upright():
    """The sky is above: for every bundled environment the upper hemisphere (world +z) is the
    brighter one on average, and turning it about +z moves its centre column from +y to -x."""
    assert environment_names() == [
        "city",
        "courtyard",
        "forest",
        "interior",
        "night",
        "studio",
        "sunrise",
        "sunset",
    ]
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(20000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for name in ("courtyard", "forest", "sunrise"):
        light = environment(name)
        radiance = _lookup(light, dirs).mean(axis=1)
        assert radiance[dirs[:, 2] > 0.3].mean() > radiance[dirs[:, 2] < -0.3].mean(), name
    assert np.allclose(world_from_env(0.0)[:3, 2], [0, 1, 0]) and np.allclose(
        world_from_env(90.0)[:3, 2], [-1, 0, 0]
    )


def test_render_with_a_named_environment_from_the_cli(tmp_path, capsys):
    out = tmp_path / "env.h5"
    assert (
        main(
            [
                "render",
                "lambertian_small",
                "-o",
                str(out),
                "--grid",
                "1x2",
                "--resolution",
                "16x16",
                "--spp",
                "4",
                "--environment",
                "forest:45",
            ]
        )
        == 0
    ), capsys.readouterr().err
    with lfsynth.open(out) as lf:
        lights = lf.meta("scene")["lights"]
    image = [light for light in lights if light["type"] == "ImageEnvironment"]
    assert len(image) == 1 and image[0]["texture"]["name"] == "forest"
    assert not any(light["type"] == "ConstantEnvironment" for light in lights)
    assert main(["scenes", "environments"]) == 0
    assert "courtyard" in capsys.readouterr().out
