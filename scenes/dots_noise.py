"""Dots under noise: a grid of dots of growing size on a plane, with sensor noise growing by row.

Difficulty: small low-texture features and image noise (independent per view, like a sensor);
rows from clean (top) to sigma 0.08 (bottom). GT: depth, disparity, labels, edges around the dots.
"""

import numpy as np

from lfsynth.scenes._stage import backdrop, fronto, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "stratified"


def build(
    columns: int = 8,
    rows: int = 5,
    max_noise: float = 0.08,
    dot_depth: float = 2.7,
    plane_depth: float = 3.0,
) -> Scene:
    camera = rig(dot_depth, plane_depth, 0.6, -0.6)
    scene = Scene("dots_noise", camera=camera, category=CATEGORY, description=summary(__doc__))
    backdrop(scene, plane_depth, materials.Diffuse((0.55, 0.55, 0.55)))
    view_w = camera.width * plane_depth / camera.focal_length_px
    spacing = 0.85 * view_w / columns
    dark = materials.Diffuse((0.05, 0.05, 0.08))
    for r in range(rows):
        for c in range(columns):
            radius = spacing * (0.06 + 0.32 * c / max(columns - 1, 1))
            x = (c - (columns - 1) / 2) * spacing
            up = ((rows - 1) / 2 - r) * spacing
            scene.add(
                f"dot_{r}_{c}",
                shapes.cylinder(radius, 0.01, 48),
                dark,
                fronto(dot_depth, x=x, up=up),
            )
    scene.sensor_noise = tuple(float(x) for x in np.linspace(0.0, max_noise, rows))
    # the benchmark's dots: one box per noise row, dots by size (1 = smallest), the background
    # farther than 1 px from any dot
    scene.stratified = "dots"
    scene.region_masks = {
        "mask_boxes": [[f"dot_{r}_*", r + 1] for r in range(rows)],
        "mask_dots_by_size": [[f"dot_*_{c}", c + 1] for c in range(columns)],
        "mask_background": [["backdrop", 1, ["dot_*", -1.0]]],
    }
    studio(scene)
    return scene
