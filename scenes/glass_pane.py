"""Glass pane: a thin glass pane, clean or dirty, in front of a textured object and background.

Difficulty: a transparent layer over a textured one; with dirt the pane has its own texture, so
two depths compete. GT: layer 0 = the pane, layer 1 = the surface behind it, material glass.
"""

import numpy as np

from lfsynth.scenes._stage import at, fronto, noise_backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "non-lambertian"


def build(dirt: float = 0.5, tilt_deg: float = 10.0, seed: int = 0) -> Scene:
    camera = rig(2.2, 4.0, 1.5, -1.2)
    scene = Scene("glass_pane", camera=camera, category=CATEGORY, description=summary(__doc__))
    noise_backdrop(scene, 4.0, seed)
    scene.add(
        "poster",
        shapes.rectangle(1.2, 0.9),
        materials.Diffuse(textures.print_like(1024, seed=seed + 1)),
        fronto(3.3, up=-0.1),
    )
    scene.add(
        "ball",
        shapes.sphere(0.25, (48, 96)),
        materials.Diffuse(textures.dots(512, 200, 0.03, seed=seed + 2)),
        transform(translate=at(2.9, -0.45, -0.3)),
    )
    field = textures.noise_field((512, 512), cells=12, octaves=3, seed=seed + 3)
    tint = 1.0 - dirt * np.clip(field - 0.35, 0.0, 1.0)[..., None] / 0.65 * np.array(
        [0.8, 0.75, 0.7], np.float32
    )
    pane = materials.ThinGlass(
        1.5,
        textures.Texture(np.clip(tint, 0, 1), {"kind": "dirt", "amount": dirt, "seed": seed + 3}),
    )
    scene.add(
        "pane",
        shapes.rectangle(1.4, 1.1),
        pane,
        transform(translate=at(2.3, 0.0, -0.05), rotate_deg=(90.0, 0.0, tilt_deg)),
    )
    studio(scene)
    return scene
