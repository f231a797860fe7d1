"""Lambertian objects, large disparity: the lambertian_small set within +-3 px (needs refocusing).

Difficulty: disparities beyond the +-1 px that many EPI estimators assume, so they must refocus
or search wider. GT: depth, disparity (within +-3 px), normals, labels, edges.
"""
from lfsynth.scene import Scene, materials, textures

from lfsynth.scenes._stage import backdrop, floor, rig, studio
from lfsynth.scenes.lambertian_small import objects

CATEGORY = "lambertian"


def build(seed: int = 0, near: float = 2.3, far: float = 4.0, max_disparity: float = 3.0) -> Scene:
    camera = rig(near, far, max_disparity, -max_disparity)
    scene = Scene("lambertian_large", camera=camera, category=CATEGORY, description=__doc__.splitlines()[0])
    backdrop(scene, far, materials.Diffuse(textures.noise(1024, cells=30, seed=seed)))
    floor(scene, materials.Diffuse(textures.checker(512, 24, ((0.15, 0.15, 0.15), (0.6, 0.55, 0.5)))))
    objects(scene, seed, near, far)
    studio(scene)
    return scene
