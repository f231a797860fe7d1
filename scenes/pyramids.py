"""Pyramids: convex and concave square pyramids (heightfields) on a textured plane.

Difficulty: piecewise-planar surfaces with creases, bumps and dents; GT disparity is planar on
each facet. GT: depth, disparity, normals (four per pyramid), labels, edges at the rims.
"""

import numpy as np

from lfsynth.scenes._stage import at, backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "stratified"


def pyramid_heights(count: int, height: float, samples: int = 64) -> np.ndarray:
    """float [samples+1, count*samples+1]: ``count`` square pyramids in a row, alternately up and
    down."""
    x = np.linspace(0.0, count, count * samples + 1)
    index = np.minimum(x.astype(int), count - 1)
    local_x = 2.0 * (x - index) - 1.0
    local_y = np.linspace(-1.0, 1.0, samples + 1)
    sign = np.where(index % 2 == 0, 1.0, -1.0)
    return (
        height
        * sign[None, :]
        * (1.0 - np.maximum(np.abs(local_x)[None, :], np.abs(local_y)[:, None]))
    )


def build(height: float = 0.25, depth: float = 3.0, seed: int = 0) -> Scene:
    camera = rig(depth - height - 0.05, depth + height + 0.6, 1.2, -1.2)
    scene = Scene("pyramids", camera=camera, category=CATEGORY, description=summary(__doc__))
    texture = materials.Diffuse(textures.noise(1024, cells=36, seed=seed))
    # a 3 x 0.75 m plate of four pyramids, alternately convex (towards the camera) and concave
    plate = shapes.heightfield(pyramid_heights(4, height), width=3.0, height=0.75)
    # heightfield +z = towards the camera after turning it to face -y
    scene.add(
        "pyramids", plate, texture, transform(translate=at(depth), rotate_deg=(90.0, 0.0, 0.0))
    )
    backdrop(
        scene,
        depth + height + 0.6,
        materials.Diffuse(textures.stripes(512, 20, 45.0, ((0.2, 0.25, 0.3), (0.6, 0.6, 0.55)))),
    )
    # the benchmark's pyramids: slanted facets, and the fronto-parallel plane behind them
    scene.stratified = "pyramids"
    scene.region_masks = {"mask_pyramids": [["pyramids", 1]], "mask_plane": [["backdrop", 1]]}
    studio(scene)
    return scene
