"""Occlusion comb: thin bars (1-12 px wide) before a textured background, for fattening/thinning.

Difficulty: occlusion boundaries at many scales; estimators fatten foreground bars or lose the
thinnest ones. GT: depth, disparity, normals, labels (one per bar), edges along every bar.

The HCI backgammon analogue: a strip at the bars' depth covers the left edge of the frame out to
column 24 of 512, and the bars stay 40 px clear of both edges, so that the benchmark toolkit's
own reading of the fore- and background (the GT's columns 14 and width − 11 at 512 px) finds the
bars' and the background's disparity in every row.
"""

from lfsynth.scenes._stage import backdrop, fronto, rig, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures
from lfsynth.synthesis.scene.scripts import summary

CATEGORY = "stratified"
#: The bars keep this far (px at 512) from both edges; the foreground strip reaches this column.
BAR_MARGIN_PX = 40
FOREGROUND_TO_PX = 24


def build(
    bars: int = 10, bar_depth: float = 2.4, background_depth: float = 3.6, seed: int = 0
) -> Scene:
    camera = rig(bar_depth, background_depth, 1.5, -1.5)
    scene = Scene("occlusion_comb", camera=camera, category=CATEGORY, description=summary(__doc__))
    backdrop(scene, background_depth, materials.Diffuse(textures.noise(1024, cells=40, seed=seed)))
    pixel_m = bar_depth / camera.focal_length_px  # one pixel at the bars' depth
    widths = [pixel_m * w for w in (1, 1.5, 2, 3, 4, 5, 6, 8, 10, 12)[:bars]]
    span = (camera.width - 2 * BAR_MARGIN_PX) * pixel_m
    bar_texture = textures.stripes(256, 24, 90.0, ((0.6, 0.15, 0.1), (0.9, 0.8, 0.3)))
    for i, width in enumerate(widths):
        x = -span / 2 + span * (i + 0.5) / len(widths)
        scene.add(
            f"bar_{i}",
            shapes.rectangle(width, 3.0),
            materials.Diffuse(bar_texture),
            fronto(bar_depth, x=x),
        )
    # the foreground the toolkit reads at column 14: from beyond the left edge to column 24
    left, right = -camera.width / 2 - 16, -camera.width / 2 + FOREGROUND_TO_PX
    scene.add(
        "foreground_strip",
        shapes.rectangle((right - left) * pixel_m, 3 * camera.height * pixel_m),
        materials.Diffuse(bar_texture),
        fronto(bar_depth, x=0.5 * (left + right) * pixel_m),
    )
    # the benchmark's backgammon: thinning on the bars, fattening on the background within 3 px
    # of them
    scene.stratified = "backgammon"
    scene.region_masks = {
        "mask_foreground_thinning": [["bar_*", 1]],
        "mask_foreground_fattening": [["backdrop", 1, ["bar_*", 3.0]]],
    }
    studio(scene)
    return scene
