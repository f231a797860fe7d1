"""Lambertian objects, large disparity: the lambertian_small set within +-3 px (needs refocusing).

Difficulty: disparities beyond the +-1 px that many EPI estimators assume, so they must refocus
or search wider. GT: depth, disparity (within +-3 px), normals, labels, edges.
"""

from lfsynth.scenes.lambertian_small import lambertian_scene
from lfsynth.synthesis.scene import Scene
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "lambertian"


def build(seed: int = 0, near: float = 2.3, far: float = 4.0, max_disparity: float = 3.0) -> Scene:
    return lambertian_scene("lambertian_large", summary(__doc__), max_disparity, seed, near, far)
