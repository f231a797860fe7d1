"""Random objects: the dataset generator's randomized scene (objects, materials, lights, camera).

Difficulty: whatever the draw gives — used for training sets; the baseline and focus are chosen
so that the centre view spans the disparity range. GT: depth, disparity, normals, labels,
material classes, edges, layer 1 on mirrors and glass.
"""

from lfsynth.synthesis.dataset.random_scene import random_scene

CATEGORY = "random"


def build(
    seed: int = 0,
    disparity_min: float = -2.0,
    disparity_max: float = 2.0,
    mirror_fraction: float = 0.15,
    glass_fraction: float = 0.15,
):
    return random_scene(seed, (disparity_min, disparity_max), mirror_fraction, glass_fraction)
