"""Planar mirror: a mirror of reflectivity alpha (0.1 ... 0.9) on a textured surface, reflecting
objects.

Difficulty: two superimposed depths (the surface and the mirrored scene) with a tunable mix,
observed = base + alpha * reflection. GT: layer 0 = the mirror surface, layer 1 = the virtual
image (the depth of the mirrored scene point, exact for a plane), material class mirror.
"""

from lfsynth.scenes._stage import at, rig, staged_scene, studio
from lfsynth.synthesis.scene import Scene, materials, shapes, textures, transform

CATEGORY = "non-lambertian"


def build(alpha: float = 0.5, seed: int = 0) -> Scene:
    camera = rig(2.4, 5.5, 1.2, -1.5)
    scene = staged_scene("mirror_plane", camera, CATEGORY, __doc__, 4.5, seed)
    base = textures.noise(
        512,
        cells=20,
        seed=seed + 1,
        colorful=False,
        colors=((0.0, 0.0, 0.0), (0.95 * (1.0 - alpha),) * 3),
    )
    scene.add(
        "mirror",
        shapes.rectangle(1.3, 1.0),
        materials.Mirror(alpha, base),
        transform(translate=at(3.4, 0.25, 0.0), rotate_deg=(90.0, 0.0, -30.0)),
    )
    scene.add(
        "box",
        shapes.box((0.35, 0.35, 0.35)),
        materials.Diffuse(textures.dots(512, 200, 0.03, seed=seed + 2)),
        transform(translate=at(2.6, -0.85, -0.82), rotate_deg=(0, 0, 20)),
    )
    scene.add(
        "sphere",
        shapes.sphere(0.22, (32, 64)),
        materials.Diffuse(textures.noise(256, cells=6, seed=seed + 3)),
        transform(translate=at(2.9, -0.45, -0.78)),
    )
    scene.add(
        "side_wall",
        shapes.rectangle(8.0, 4.0),
        materials.Diffuse(textures.stripes(512, 18, 25.0, ((0.1, 0.3, 0.15), (0.75, 0.7, 0.45)))),
        transform(translate=(-2.2, 0.0, 1.5), rotate_deg=(90.0, 0.0, 90.0)),
    )
    studio(scene)
    return scene
