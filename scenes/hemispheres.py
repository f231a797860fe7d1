"""Hemispheres: convex domes and concave dishes of several radii in a textured plate.

Difficulty: smoothly curved surfaces, convex and concave, whose disparity is not planar. GT: depth,
disparity, smooth normals, labels, edges at the rims.
"""

import numpy as np

from lfsynth.scenes._stage import at, backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "stratified"


def dome_heights(
    radii, spacing: float, samples_per_m: int = 160
) -> tuple[np.ndarray, float, float]:
    """Heights of a plate with hemispheres of ``radii`` (m, negative = dish) in a row."""
    width, height = spacing * len(radii), spacing
    xs = np.linspace(0.0, width, int(width * samples_per_m) + 1)
    ys = np.linspace(-height / 2, height / 2, int(height * samples_per_m) + 1)
    z = np.zeros((len(ys), len(xs)))
    for i, r in enumerate(radii):
        cx = (i + 0.5) * spacing
        d2 = (xs[None, :] - cx) ** 2 + ys[:, None] ** 2
        cap = np.sqrt(np.maximum(r * r - d2, 0.0))
        z += np.sign(r) * cap
    return z, width, height


def build(radius: float = 0.2, depth: float = 3.2, seed: int = 0) -> Scene:
    camera = rig(depth - radius - 0.05, depth + radius + 0.6, 1.2, -1.2)
    scene = Scene("hemispheres", camera=camera, category=CATEGORY, description=summary(__doc__))
    heights, width, height = dome_heights(
        [radius, -radius, radius * 0.6, -radius * 0.6, radius * 0.35], spacing=2.2 * radius
    )
    texture = materials.Diffuse(textures.noise(1024, cells=40, seed=seed))
    scene.add(
        "plate",
        shapes.heightfield(heights, width, height),
        texture,
        transform(translate=at(depth), rotate_deg=(90.0, 0.0, 0.0)),
    )
    backdrop(
        scene,
        depth + radius + 0.6,
        materials.Diffuse(textures.stripes(512, 20, 45.0, ((0.2, 0.25, 0.3), (0.6, 0.6, 0.55)))),
    )
    studio(scene)
    return scene
