"""The shared stage of the bundled scenes: camera rig, fronto-parallel placement, lights.

World frame: z up, metres. The centre camera sits at ``(0, -distance, height)`` and looks along
+y, so a point's planar depth is ``y + distance`` and a rectangle turned by :data:`FACE` at
``y = z - distance`` is a fronto-parallel plane at planar depth ``z``.
"""

from __future__ import annotations

from lfsynth.core.camera import CameraGrid
from lfsynth.synthesis.scene import Scene, lights, look_at, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

#: turns a rectangle (normal +z, texture up +y) to face the camera (-y), texture up = +z
FACE = (90.0, 0.0, 0.0)
DISTANCE = 3.0
HEIGHT = 1.0


def rig(
    z_near: float,
    z_far: float,
    d_near: float,
    d_far: float,
    resolution=(512, 512),
    focal_length_mm: float = 40.0,
) -> CameraGrid:
    """9×9 views whose baseline and focus map planar depths z_near/z_far to d_near/d_far px."""
    camera = CameraGrid(
        grid=(9, 9),
        resolution=tuple(resolution),
        focal_length_mm=focal_length_mm,
        sensor_size_mm=36.0,
        world_from_center=look_at(eye=(0.0, -DISTANCE, HEIGHT), target=(0.0, 0.0, HEIGHT)),
    )
    return camera.fit_disparity(z_near, z_far, d_near, d_far)


def at(z: float, x: float = 0.0, up: float = 0.0) -> tuple[float, float, float]:
    """World position at planar depth ``z``, ``x`` m right of and ``up`` m above the optical
    axis."""
    return (x, z - DISTANCE, HEIGHT + up)


def fronto(z: float, x: float = 0.0, up: float = 0.0, roll_deg: float = 0.0):
    """``world_from_object`` of a rectangle facing the camera at planar depth ``z``."""
    return transform(translate=at(z, x, up), rotate_deg=(90.0, roll_deg, 0.0))


def backdrop(
    scene: Scene,
    z: float,
    material,
    width: float = 8.0,
    height: float = 6.0,
    name: str = "backdrop",
):
    """A large fronto-parallel plane at planar depth ``z``."""
    return scene.add(name, shapes.rectangle(width, height), material, fronto(z))


def studio(scene: Scene, strength: float = 6.0, sky: float = 0.3) -> None:
    """An area light above and behind the camera plus a dim uniform sky."""
    scene.add_area_light(
        "light",
        (strength, strength, strength),
        2.0,
        2.0,
        transform(translate=(0.0, -DISTANCE + 0.5, HEIGHT + 2.5), rotate_deg=(180.0, 0.0, 0.0)),
    )
    scene.add_light(lights.ConstantEnvironment((sky, sky, sky)))


def floor(scene: Scene, material=None, name: str = "floor"):
    """A floor at z = 0 under the stage (default: a grey-brown checkerboard)."""
    material = material or materials.Diffuse(
        textures.checker(512, 24, ((0.15, 0.15, 0.15), (0.6, 0.55, 0.5)))
    )
    return scene.add(name, shapes.rectangle(12.0, 12.0), material)


def noise_backdrop(scene: Scene, z: float, seed: int, name: str = "backdrop"):
    """The usual background: a fronto-parallel plane of colourful value noise at planar depth z."""
    return backdrop(
        scene, z, materials.Diffuse(textures.noise(1024, cells=30, seed=seed)), name=name
    )


def staged_scene(name: str, camera, category: str, doc: str, backdrop_z: float, seed: int) -> Scene:
    """A scene on the usual stage: described by the first paragraph of ``doc``, with the noise
    backdrop at planar depth ``backdrop_z`` (label 1) and the checkerboard floor (label 2)."""
    scene = Scene(name, camera=camera, category=category, description=summary(doc))
    noise_backdrop(scene, backdrop_z, seed)
    floor(scene)
    return scene
