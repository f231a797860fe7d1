"""Photographs on objects under a real sky: photo textures lit by a named HDR environment.

Difficulty: natural image statistics (photographs instead of procedural noise) and the uneven,
coloured light of a captured sky with its soft shadows; a glossy ball reflects the environment.
GT: depth, disparity (within +-1.5 px), normals, labels, edges.
"""

from lfsynth.scenes._stage import at, backdrop, fronto, rig
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.environments import environment
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "lambertian"


def build(
    sky: str = "courtyard", rotation_deg: float = 120.0, near: float = 2.3, far: float = 4.2
) -> Scene:
    scene = Scene(
        "photos_outdoors",
        camera=rig(near, far, 1.5, -1.5),
        category=CATEGORY,
        description=summary(__doc__),
    )
    backdrop(scene, far, materials.Diffuse(textures.photo("brick", 1024)), width=9.0, height=7.0)
    scene.add(
        "floor", shapes.rectangle(12.0, 12.0), materials.Diffuse(textures.photo("gravel", 1024))
    )
    span = far - near
    scene.add(
        "box",
        shapes.box((0.5, 0.5, 0.5)),
        materials.Diffuse(textures.photo("grass", 512)),
        transform(translate=at(near + 0.5 * span, -0.75, -0.75), rotate_deg=(0, 0, 30)),
    )
    scene.add(
        "poster",
        shapes.rectangle(0.6, 0.6),
        materials.Diffuse(textures.photo("chelsea", 512)),
        fronto(near + 0.3 * span, 0.55, -0.1, roll_deg=-15.0),
    )
    scene.add(
        "card",
        shapes.rectangle(0.45, 0.45),
        materials.Diffuse(textures.photo("coffee", 512)),
        transform(translate=at(near + 0.2, -0.2, -0.55), rotate_deg=(75, 0, 20)),
    )
    scene.add(
        "ball",
        shapes.sphere(0.28, (48, 96)),
        materials.Glossy(textures.photo("coins", 512), roughness=0.15),
        transform(translate=at(near + 0.75 * span, 0.9, -0.72)),
    )
    scene.set_environment(environment(sky, rotation_deg))
    return scene
