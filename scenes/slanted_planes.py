"""Slanted planes: a fronto-parallel plane and planes slanted 20-60 degrees about both axes.

Difficulty: disparity gradients (fronto-parallel priors fail); GT disparity is exactly linear in
the image on each plane. GT: depth, disparity, normals (constant per plane), labels, edges.
"""

from lfsynth.scenes._stage import at, noise_backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "stratified"


def build(slant_deg: float = 40.0, depth: float = 3.0, seed: int = 0) -> Scene:
    camera = rig(2.4, 4.0, 1.5, -1.5)
    scene = Scene("slanted_planes", camera=camera, category=CATEGORY, description=summary(__doc__))
    noise_backdrop(scene, 4.0, seed)
    tilts = [
        (0.0, 0.0),
        (slant_deg, 0.0),
        (0.0, slant_deg),
        (-slant_deg * 0.5, slant_deg * 0.5),
        (slant_deg * 1.5, 0.0),
        (0.0, -slant_deg * 1.5),
    ]
    for i, (tilt_x, tilt_z) in enumerate(tilts):
        x = (i % 3 - 1) * 0.75
        up = 0.38 if i < 3 else -0.38
        texture = textures.noise(512, cells=12, seed=seed + 1 + i)
        scene.add(
            f"plane_{i}",
            shapes.rectangle(0.6, 0.6),
            materials.Diffuse(texture),
            transform(translate=at(depth, x, up), rotate_deg=(90.0 + tilt_x, 0.0, tilt_z)),
        )
    studio(scene)
    return scene
