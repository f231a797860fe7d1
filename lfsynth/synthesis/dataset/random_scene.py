"""Randomized scenes for training sets: random objects, materials, textures, lights and camera,
with the baseline and focus chosen so the centre view spans a requested disparity range.

The ranges sampled (uniform unless said otherwise; docs/datasets.md lists them too):

- textures: value noise (3-30 cells), checker (2-15 squares), stripes (3-29, any angle), dots,
  print, and photographs bundled with scikit-image
  (:data:`~lfsynth.synthesis.scene.textures.PHOTOS`), each kind equally likely;
- materials: Diffuse 60%, Glossy 25% (roughness 0-0.6, ior 1.3-1.8), RoughConductor 15%
  (roughness 0.05-0.6) of the non-specular objects; Mirror (alpha 0.3-1) and Glass (ior 1.3-1.9)
  or ThinGlass at the requested fractions;
- light: half the scenes under a named HDR environment (any of the eight, rotated 0-360°, scale
  0.3-2), the others under a uniform sky (0.1-0.5); 0-2 area lights (1, if there is no
  environment: at least one) of 0.5-3 m side and radiance 3-12 with a colour tint of ±20%, at
  heights 2.5-5 m; a sun in half the scenes (irradiance 0.5-3).
"""

from __future__ import annotations

import math

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.core.raycast import RayCaster
from lfsynth.synthesis.scene import Scene, lights, look_at, materials, shapes, textures, transform
from lfsynth.synthesis.scene.environments import environment, environment_names

SHAPES = ("sphere", "box", "cylinder", "relief")


def _texture(rng: np.random.Generator):
    kind = rng.choice(["noise", "checker", "stripes", "dots", "print", "photo"])
    seed = int(rng.integers(0, 2**31))
    if kind == "photo":
        return textures.photo(str(rng.choice(sorted(textures.PHOTOS))), 256)
    if kind == "noise":
        return textures.noise(
            256, cells=float(rng.uniform(3, 30)), seed=seed, colorful=bool(rng.random() < 0.7)
        )
    if kind == "checker":
        return textures.checker(
            256, int(rng.integers(2, 16)), tuple(tuple(rng.uniform(0.02, 0.9, 3)) for _ in range(2))
        )
    if kind == "stripes":
        return textures.stripes(
            256,
            int(rng.integers(3, 30)),
            float(rng.uniform(0, 180)),
            tuple(tuple(rng.uniform(0.02, 0.9, 3)) for _ in range(2)),
        )
    if kind == "dots":
        return textures.dots(
            256, int(rng.integers(30, 300)), float(rng.uniform(0.01, 0.06)), seed=seed
        )
    return textures.print_like(256, seed=seed, lines=int(rng.integers(8, 30)))


def _material(rng: np.random.Generator, mirror_fraction: float, glass_fraction: float):
    u = rng.random()
    if u < mirror_fraction:
        alpha = float(rng.uniform(0.3, 1.0))
        return materials.Mirror(alpha, tuple(float(c) for c in rng.uniform(0, 1.0 - alpha, 3)))
    if u < mirror_fraction + glass_fraction:
        return (
            materials.Glass(float(rng.uniform(1.3, 1.9)))
            if rng.random() < 0.5
            else materials.ThinGlass(1.5, tuple(float(c) for c in rng.uniform(0.8, 1.0, 3)))
        )
    v = rng.random()
    if v < 0.6:
        return materials.Diffuse(_texture(rng))
    if v < 0.85:
        return materials.Glossy(
            _texture(rng), roughness=float(rng.uniform(0.0, 0.6)), ior=float(rng.uniform(1.3, 1.8))
        )
    return materials.RoughConductor(
        tuple(float(c) for c in rng.uniform(0.4, 0.95, 3)), roughness=float(rng.uniform(0.05, 0.6))
    )


def _lights(rng: np.random.Generator, scene: Scene, distance: float) -> None:
    """The light of a random scene (ranges in the module docstring)."""
    with_environment = rng.random() < 0.5
    if with_environment:
        name = str(rng.choice(environment_names()))
        scene.add_light(environment(name, float(rng.uniform(0, 360)), float(rng.uniform(0.3, 2.0))))
    else:
        sky = float(rng.uniform(0.1, 0.5))
        scene.add_light(lights.ConstantEnvironment((sky, sky, sky * float(rng.uniform(0.9, 1.2)))))
    for i in range(int(rng.integers(0 if with_environment else 1, 3))):
        strength = float(rng.uniform(3.0, 12.0))
        tint = rng.uniform(0.8, 1.2, 3)
        side = float(rng.uniform(0.5, 3.0))
        where = (
            float(rng.uniform(-3, 3)),
            -distance + float(rng.uniform(-1.5, 2.5)),
            float(rng.uniform(2.5, 5.0)),
        )
        scene.add_area_light(
            f"light_{i}" if i else "light",
            tuple(float(c) for c in strength * tint),
            side,
            side,
            transform(
                translate=where,
                rotate_deg=(180.0 + float(rng.uniform(-30, 30)), float(rng.uniform(-30, 30)), 0.0),
            ),
        )
    if rng.random() < 0.5:
        scene.add_light(
            lights.DirectionalLight(
                tuple(rng.normal(size=3) * [1, 1, 0.3] - [0, 0, 1]), tuple(rng.uniform(0.5, 3.0, 3))
            )
        )


def _shape(rng: np.random.Generator, kind: str, size: float, material):
    if isinstance(material, materials.ThinGlass):
        return shapes.rectangle(size * 1.5, size * 1.5)  # a thin pane is one sheet
    if isinstance(material, materials.Glass) and kind not in ("sphere", "box", "cylinder"):
        kind = "box"  # thick glass needs a closed mesh; a relief is an open sheet
    if kind == "sphere":
        return shapes.sphere(size / 2, (32, 64))
    if kind == "box":
        return shapes.box(tuple(rng.uniform(0.5, 1.0, 3) * size))
    if kind == "cylinder":
        return shapes.cylinder(
            size * float(rng.uniform(0.2, 0.5)), size * float(rng.uniform(0.6, 1.6)), 64
        )
    return shapes.relief(
        size * 1.5,
        size * 1.5,
        amplitude=size * 0.1,
        feature_m=size * 0.3,
        segments=48,
        seed=int(rng.integers(0, 2**31)),
    )


def random_scene(
    seed: int,
    disparity_range: tuple[float, float] = (-2.0, 2.0),
    mirror_fraction: float = 0.15,
    glass_fraction: float = 0.15,
    objects: tuple[int, int] = (3, 8),
    grid: tuple[int, int] = (9, 9),
    resolution: tuple[int, int] = (512, 512),
) -> Scene:
    """A random scene; the same arguments give the same scene.

    ``disparity_range`` (min, max) px is met exactly by the centre view's ray-cast depth range at
    ``resolution`` (other views differ by their parallax). Material fractions are the chances
    that an object is a mirror or glass.
    """
    lo, hi = (float(d) for d in disparity_range)
    if not hi > lo:
        raise ValueError(f"disparity range must be min:max with max > min, got {lo}:{hi}")
    if not (0 <= mirror_fraction and 0 <= glass_fraction and mirror_fraction + glass_fraction <= 1):
        raise ValueError("mirror and glass fractions must be >= 0 and sum to <= 1")
    rng = np.random.default_rng(seed)
    distance = float(rng.uniform(2.0, 6.0))
    focal = float(rng.uniform(30.0, 70.0))
    camera = CameraGrid(
        grid=tuple(grid), resolution=tuple(resolution), focal_length_mm=focal, sensor_size_mm=36.0
    )
    half_width = 0.5 * camera.width / camera.focal_length_px  # tan of half the horizontal FOV
    eye = np.array([0.0, -distance, float(rng.uniform(0.6, 1.8))])
    target = np.array([0.0, 0.0, float(rng.uniform(0.3, 1.0))])
    camera = camera.replace(world_from_center=look_at(eye, target))
    scene = Scene(
        f"random_{seed}", camera=camera, category="random", description="randomized training scene"
    )
    back = distance + float(rng.uniform(0.5, 3.0))
    span = 2.5 * back * half_width + 2.0
    scene.add("floor", shapes.rectangle(4 * span, 4 * span), materials.Diffuse(_texture(rng)))
    scene.add(
        "backdrop",
        shapes.rectangle(2 * span, 2 * span),
        materials.Diffuse(_texture(rng)),
        transform(translate=(0.0, back - distance, span / 2), rotate_deg=(90.0, 0.0, 0.0)),
    )
    count = int(rng.integers(objects[0], objects[1] + 1))
    _add_objects(rng, scene, count, back, distance, half_width, mirror_fraction, glass_fraction)
    _lights(rng, scene, distance)
    fitted, z_near, z_far = _fitted_camera(scene, camera, seed, lo, hi)
    scene.camera = fitted
    scene.params = {
        "seed": int(seed),
        "disparity_range": [lo, hi],
        "mirror_fraction": mirror_fraction,
        "glass_fraction": glass_fraction,
        "random_objects": count,
        "depth_range_m": [z_near, z_far],
    }
    return scene


def _add_objects(
    rng, scene: Scene, count: int, back: float, distance: float, half_width: float, mirror, glass
) -> None:
    """``count`` random objects between the camera and the backdrop at ``back`` m (planar), in
    view of a camera ``distance`` m from the origin whose half field of view has tangent
    ``half_width``; ``mirror`` and ``glass`` are the material fractions."""
    for i in range(count):
        material = _material(rng, mirror, glass)
        kind = str(rng.choice(SHAPES))
        # planar distance from the camera, roughly
        z = float(rng.uniform(0.45, 0.95)) * (back - 0.3)
        size = float(rng.uniform(0.1, 0.35)) * z * half_width * 2
        x = float(rng.uniform(-0.8, 0.8)) * z * half_width
        height = float(rng.uniform(0.0, 0.6)) * size + size / 2
        rotation = (
            tuple(float(a) for a in rng.uniform(-180, 180, 3))
            if kind != "relief"
            else (90.0 + float(rng.uniform(-30, 30)), 0.0, float(rng.uniform(-40, 40)))
        )
        scene.add(
            f"{kind}_{i}",
            _shape(rng, kind, size, material),
            material,
            transform(translate=(x, z - distance, height), rotate_deg=rotation),
        )


def _fitted_camera(
    scene: Scene, camera: CameraGrid, seed: int, lo: float, hi: float
) -> tuple[CameraGrid, float, float]:
    """``camera`` with the baseline and focus that map the centre view's ray-cast depth range to
    disparities ``hi`` (near) .. ``lo`` (far) px, and that range (m)."""
    # baseline and focus from the centre view's ray-cast depth range (the centre of an odd grid)
    probe = camera.replace(grid=(1, 1))
    depth = RayCaster.from_scene(scene).view(probe, 0, 0, second_layer=False, edges=False)["depth"]
    z_near, z_far = float(np.nanmin(depth)), float(np.nanmax(depth))
    if not (math.isfinite(z_near) and z_far > z_near):
        raise RuntimeError(f"random scene {seed}: degenerate depth range {z_near}..{z_far}")
    try:
        fitted = camera.fit_disparity(z_near, z_far, hi, lo)
    except ValueError:
        # the range cannot be met with a finite focus: keep the span, focus at infinity
        b = (hi - lo) / (camera.focal_length_px * (1 / z_near - 1 / z_far))
        fitted = camera.replace(baseline_m=(b, b), focus_distance_m=math.inf)
    return fitted, z_near, z_far
