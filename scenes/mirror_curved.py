"""Curved mirrors: a chrome ball and a convex cylindrical mirror in a textured room.

Difficulty: reflections whose virtual depth varies non-linearly across the surface (the mirror
image of a convex mirror is compressed and at most R/2 behind it; the cylinder's is astigmatic).
GT: layer 0 = the mirror surfaces, layer 1 = the EPI slope of the reflected image about the smooth
shading normal (horizontal in ``disparity``, vertical in ``disparity_vertical``), material mirror.
"""

from lfsynth.scenes._stage import DISTANCE, at, rig, staged_scene, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform

CATEGORY = "non-lambertian"


def build(alpha: float = 0.9, seed: int = 0) -> Scene:
    camera = rig(2.5, 4.5, 1.2, -1.2)
    scene = staged_scene("mirror_curved", camera, CATEGORY, __doc__, 4.5, seed)
    scene.add(
        "behind_camera",
        shapes.rectangle(8.0, 6.0),
        materials.Diffuse(textures.print_like(1024, seed=seed + 1)),
        transform(translate=(0.0, -DISTANCE - 1.0, 2.0), rotate_deg=(-90.0, 0.0, 0.0)),
    )
    scene.add(
        "ball",
        shapes.sphere(0.35, (64, 128)),
        materials.Mirror(alpha),
        transform(translate=at(3.0, -0.45, -0.65)),
    )
    scene.add(
        "cylinder",
        shapes.cylinder(0.25, 1.2, 128, caps=False),
        materials.Mirror(alpha),
        transform(translate=at(3.3, 0.6, -0.4)),
    )
    scene.add(
        "box",
        shapes.box((0.3, 0.3, 0.3)),
        materials.Diffuse(textures.dots(256, 120, 0.04, seed=seed + 2)),
        transform(translate=at(2.6, 0.1, -0.85), rotate_deg=(0, 0, 35)),
    )
    studio(scene)
    return scene
