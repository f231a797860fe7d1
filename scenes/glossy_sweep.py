"""Glossy sweep: a row of plastic spheres from mirror-smooth to matte (GGX roughness 0 ... 0.5).

Difficulty: view-dependent highlights that move across the views, from sharp to blurred.
GT: depth, disparity, normals, labels (one per roughness), material class glossy.
"""

import numpy as np

from lfsynth.scenes._stage import at, floor, noise_backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "non-lambertian"


def build(count: int = 5, max_roughness: float = 0.5, seed: int = 0) -> Scene:
    camera = rig(2.6, 4.0, 1.2, -1.2)
    scene = Scene("glossy_sweep", camera=camera, category=CATEGORY, description=summary(__doc__))
    noise_backdrop(scene, 4.0, seed)
    floor(scene)
    texture = textures.noise(
        256, cells=6, seed=seed + 1, colorful=False, colors=((0.05, 0.1, 0.35), (0.3, 0.45, 0.8))
    )
    for i, roughness in enumerate(np.linspace(0.0, max_roughness, count)):
        x = (i - (count - 1) / 2) * 0.5
        scene.add(
            f"sphere_r{roughness:.2f}",
            shapes.sphere(0.2, (48, 96)),
            materials.Glossy(texture, roughness=float(roughness)),
            transform(translate=at(3.0, x, -0.8)),
        )
    studio(scene, strength=10.0)
    return scene
