"""Mixed: a mirror, a glass pane, a glass ball and occluding bars in one scene.

Difficulty: everything at once — reflections, transparency and thin occluders overlapping.
GT: all layer-0 GT, layer 1 for the mirror and glass, labels, material classes, edges.
"""

from lfsynth.scenes._stage import at, fronto, rig, staged_scene, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform

CATEGORY = "non-lambertian"


def build(mirror_alpha: float = 0.7, seed: int = 0) -> Scene:
    camera = rig(2.0, 4.5, 1.5, -1.5)
    scene = staged_scene("mixed", camera, CATEGORY, __doc__, 4.5, seed)
    scene.add(
        "mirror",
        shapes.rectangle(1.0, 0.9),
        materials.Mirror(mirror_alpha, (0.05, 0.05, 0.05)),
        transform(translate=at(3.6, 0.75, 0.0), rotate_deg=(90.0, 0.0, -35.0)),
    )
    scene.add(
        "poster",
        shapes.rectangle(0.8, 0.7),
        materials.Diffuse(textures.print_like(512, seed=seed + 1)),
        fronto(3.8, x=-0.6, up=0.1),
    )
    scene.add(
        "pane",
        shapes.rectangle(0.7, 0.6),
        materials.ThinGlass(1.5, (0.92, 0.95, 0.97)),
        fronto(2.9, x=-0.55, up=0.1),
    )
    scene.add(
        "glass_ball",
        shapes.sphere(0.2, (48, 96)),
        materials.Glass(1.5),
        transform(translate=at(3.0, 0.15, -0.8)),
    )
    scene.add(
        "box",
        shapes.box((0.3, 0.3, 0.3)),
        materials.Diffuse(textures.dots(256, 150, 0.04, seed=seed + 2)),
        transform(translate=at(3.2, -0.2, -0.85), rotate_deg=(0, 0, 30)),
    )
    for i in range(4):
        scene.add(
            f"bar_{i}",
            shapes.rectangle(0.03 + 0.02 * i, 2.5),
            materials.Diffuse((0.7, 0.25, 0.1)),
            fronto(2.2, x=-1.0 + 0.65 * i),
        )
    studio(scene)
    return scene
