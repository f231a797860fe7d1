"""Stripes: stripe patterns of varying contrast and frequency on planes at three depths.

Difficulty: repetitive texture (aliasing of the matching cost) and low contrast. GT: depth,
disparity, labels (one per patch), edges.
"""

from lfsynth.scenes._stage import fronto, noise_backdrop, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "stratified"


def build(depths: tuple = (2.6, 3.0, 3.4), seed: int = 0) -> Scene:
    camera = rig(min(depths), 4.0, 1.2, -1.2)
    scene = Scene("stripes", camera=camera, category=CATEGORY, description=summary(__doc__))
    noise_backdrop(scene, 4.0, seed)
    contrasts = (0.05, 0.2, 0.6)
    counts = (6, 16, 40)
    for i, z in enumerate(depths):
        for j, contrast in enumerate(contrasts):
            colors = ((0.45 - contrast / 2,) * 3, (0.45 + contrast / 2,) * 3)
            texture = textures.stripes(512, counts[(i + j) % 3], 0.0 if i != 1 else 35.0, colors)
            scene.add(
                f"stripes_{i}_{j}",
                shapes.rectangle(0.55, 0.45),
                materials.Diffuse(texture),
                fronto(z, x=(j - 1) * 0.7 * z / 3.0, up=(1 - i) * 0.5 * z / 3.0),
            )
    # the benchmark's stripes: high contrast (its dark stripes) and low contrast (its bright
    # stripes) patches; low texture comes from the image
    scene.stratified = "stripes"
    scene.region_masks = {
        "mask_high_contrast": [["stripes_*_2", 1]],
        "mask_low_contrast": [["stripes_*_0", 1]],
    }
    studio(scene)
    return scene
