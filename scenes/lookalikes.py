"""Look-alikes: identical textured cubes and balls at different depths, one label each.

Difficulty: segmentation and matching when appearance does not tell objects apart, only depth
does. GT: labels (every object its own), depth, disparity, normals, edges.
"""

from lfsynth.scenes._stage import at, floor, noise_backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "segmentation"


def build(count: int = 6, seed: int = 0) -> Scene:
    camera = rig(2.2, 4.5, 1.5, -1.5)
    scene = Scene("lookalikes", camera=camera, category=CATEGORY, description=summary(__doc__))
    noise_backdrop(scene, 4.5, seed)
    floor(scene, materials.Diffuse((0.4, 0.38, 0.35)))
    cube = materials.Diffuse(textures.checker(128, 4, ((0.7, 0.1, 0.1), (0.9, 0.85, 0.8))))
    ball = materials.Diffuse(textures.stripes(128, 6, 0.0, ((0.1, 0.2, 0.7), (0.85, 0.85, 0.9))))
    for i in range(count):
        z = 2.5 + 1.6 * i / max(count - 1, 1)
        x = (i - (count - 1) / 2) * 0.42
        if i % 2 == 0:
            scene.add(
                f"cube_{i}",
                shapes.box((0.28, 0.28, 0.28)),
                cube,
                transform(translate=at(z, x, -0.86), rotate_deg=(0, 0, 15)),
            )
        else:
            scene.add(
                f"ball_{i}",
                shapes.sphere(0.15, (32, 64)),
                ball,
                transform(translate=at(z, x, -0.85)),
            )
    studio(scene)
    return scene
