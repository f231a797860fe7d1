"""Scanned objects: a dotted box, a textured sphere and a relief panel at desk range, optionally
behind a glass pane.

Purpose: synthetic truth for scan registration (``lfsynth groundtruth simulate``): the objects
are the "scanned" set, the backdrop is not. GT: depth, normals, labels, edges; with ``glass``
layer 0 = the pane, layer 1 = the objects behind it.
"""

from lfsynth.scenes._stage import at, fronto, noise_backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "registration"


def build(glass: bool = False, seed: int = 0) -> Scene:
    camera = rig(0.75, 1.5, 1.2, -0.8)
    scene = Scene("scanned_objects", camera=camera, category=CATEGORY, description=summary(__doc__))
    noise_backdrop(scene, 1.5, seed)
    scene.add(
        "box",
        shapes.box((0.16, 0.16, 0.16)),
        materials.Diffuse(textures.dots(512, 150, 0.03, seed=seed + 1)),
        transform(translate=at(1.0, -0.13, -0.06), rotate_deg=(0.0, 0.0, 35.0)),
    )
    scene.add(
        "ball",
        shapes.sphere(0.08, (48, 96)),
        materials.Diffuse(textures.noise(512, cells=14, seed=seed + 2)),
        transform(translate=at(0.9, 0.13, -0.05)),
    )
    scene.add(
        "relief",
        shapes.relief(0.5, 0.32, amplitude=0.015, feature_m=0.06, segments=96, seed=seed + 3),
        materials.Diffuse(textures.print_like(1024, seed=seed + 4)),
        fronto(1.2, up=0.05),
    )
    if glass:
        scene.add(
            "pane",
            shapes.rectangle(0.22, 0.2),
            materials.ThinGlass(1.5),
            transform(translate=at(0.8, -0.12, -0.04), rotate_deg=(90.0, 0.0, 15.0)),
        )
    studio(scene)
    return scene
