"""Lambertian objects, small disparity: textured boxes, spheres and cylinders within +-1 px.

Difficulty: the plain case every estimator should solve, with occlusions between objects.
GT: depth, disparity (within +-1 px), normals, labels, edges.
"""

from lfsynth.scenes._stage import at, floor, noise_backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "lambertian"


def objects(scene: Scene, seed: int, near: float, far: float) -> None:
    """Textured objects spread between planar depths ``near`` and ``far``."""
    span = far - near
    scene.add(
        "box",
        shapes.box((0.45, 0.45, 0.45)),
        materials.Diffuse(textures.noise(512, cells=10, seed=seed + 1)),
        transform(translate=at(near + 0.55 * span, -0.7, -0.75), rotate_deg=(0, 0, 25)),
    )
    scene.add(
        "sphere",
        shapes.sphere(0.3, (48, 96)),
        materials.Diffuse(textures.dots(512, 250, 0.02, seed=seed + 2)),
        transform(translate=at(near + 0.3, 0.1, -0.7)),
    )
    scene.add(
        "cylinder",
        shapes.cylinder(0.18, 0.9, 96),
        materials.Diffuse(textures.stripes(256, 12, 60.0, ((0.1, 0.3, 0.5), (0.8, 0.7, 0.4)))),
        transform(translate=at(near + 0.8 * span, 0.8, -0.55)),
    )
    scene.add(
        "card",
        shapes.rectangle(0.5, 0.35),
        materials.Diffuse(textures.print_like(512, seed=seed + 3)),
        transform(translate=at(near + 0.45 * span, -0.2, 0.1), rotate_deg=(90, 0, -20)),
    )


def lambertian_scene(
    name: str, description: str, max_disparity: float, seed: int, near: float, far: float
) -> Scene:
    """The Lambertian set between ``near`` and ``far`` with disparities within ±``max_disparity``
    px."""
    scene = Scene(
        name,
        camera=rig(near, far, max_disparity, -max_disparity),
        category=CATEGORY,
        description=description,
    )
    noise_backdrop(scene, far, seed)
    floor(scene)
    objects(scene, seed, near, far)
    studio(scene)
    return scene


def build(seed: int = 0, near: float = 2.3, far: float = 4.0) -> Scene:
    return lambertian_scene("lambertian_small", summary(__doc__), 1.0, seed, near, far)
