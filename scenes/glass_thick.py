"""Thick glass: a glass sphere and a glass block refracting a textured background.

Difficulty: refraction distorts what is behind (no single depth explains the image): the ball is a
ball lens (f about 0.45 m) that shows an inverted real image of the backdrop, the block shifts it.
GT layer 0 = the glass surface, layer 1 = the EPI slope of the refracted image (Snell's law at
entry and exit; horizontal in ``disparity``, vertical in ``disparity_vertical``), material glass.
"""

from lfsynth.scenes._stage import at, rig, staged_scene, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, transform

CATEGORY = "non-lambertian"


def build(ior: float = 1.5, seed: int = 0) -> Scene:
    camera = rig(2.4, 4.0, 1.2, -1.2)
    scene = staged_scene("glass_thick", camera, CATEGORY, __doc__, 4.0, seed)
    scene.add(
        "glass_ball",
        shapes.sphere(0.3, (64, 128)),
        materials.Glass(ior),
        transform(translate=at(2.8, -0.4, -0.7)),
    )
    scene.add(
        "glass_block",
        shapes.box((0.5, 0.25, 0.7)),
        materials.Glass(ior),
        transform(translate=at(3.1, 0.5, -0.65), rotate_deg=(0, 0, 25)),
    )
    studio(scene, strength=8.0)
    return scene
