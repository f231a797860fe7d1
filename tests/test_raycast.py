"""The ground-truth ray caster: depth/disparity geometry, normals, labels, layer 1, edges."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from lfsynth import CameraGrid
from lfsynth.core.raycast import RayCaster
from lfsynth.synthesis.scene import Scene, materials, shapes, transform

FLIP = (180.0, 0.0, 0.0)  # a rectangle turned to face -z, i.e. the camera at the origin


@pytest.fixture
def camera() -> CameraGrid:
    return CameraGrid(
        grid=(3, 5),
        resolution=(40, 56),
        baseline_m=(0.02, 0.02),
        focal_length_mm=50,
        sensor_size_mm=36,
        focus_distance_m=2.0,
    )


def caster(*objects) -> RayCaster:
    scene = Scene("t")
    for name, shape, material, pose in objects:
        scene.add(name, shape, material, pose)
    return RayCaster.from_scene(scene)


def test_fronto_parallel_plane(camera):
    rc = caster(
        (
            "wall",
            shapes.rectangle(10, 10),
            materials.Diffuse(),
            transform(translate=(0, 0, 3.0), rotate_deg=FLIP),
        )
    )
    f, b, zf = camera.focal_length_px, 0.02, 2.0
    for v, h in [(0, 0), (1, 2), (2, 4)]:
        gt = rc.view(camera, v, h)
        assert np.allclose(gt["depth"], 3.0, rtol=1e-6)
        assert np.allclose(
            camera.disparity_from_depth(gt["depth"]), f * b * (1 / 3.0 - 1 / zf), atol=1e-5
        )
        assert np.allclose(gt["normals"], [0, 0, -1], atol=1e-6)
        assert (gt["labels"] == 1).all() and (gt["material"] == 1).all()
        assert not gt["edges"].any() and np.isnan(gt["layer1_depth"]).all()
    focus = caster(
        (
            "wall",
            shapes.rectangle(10, 10),
            materials.Diffuse(),
            transform(translate=(0, 0, zf), rotate_deg=FLIP),
        )
    )
    assert np.abs(camera.disparity_from_depth(focus.view(camera, 1, 1)["depth"])).max() < 1e-5


def test_slanted_plane_gives_disparity_linear_in_the_image(camera):
    rc = caster(
        (
            "ramp",
            shapes.rectangle(10, 10),
            materials.Diffuse(),
            transform(translate=(0, 0, 3.0), rotate_deg=(150, 25, 0)),
        )
    )
    gt = rc.view(camera, 1, 2)
    d = camera.disparity_from_depth(gt["depth"].astype(np.float64))
    ys, xs = np.mgrid[0 : camera.height, 0 : camera.width]
    design = np.stack([np.ones(d.size), xs.ravel(), ys.ravel()], 1)
    coef, *_ = np.linalg.lstsq(design, d.ravel(), rcond=None)
    assert np.abs(design @ coef - d.ravel()).max() < 1e-4
    assert abs(coef[1]) > 1e-3 and abs(coef[2]) > 1e-3  # really slanted both ways
    assert not gt["edges"].any()
    # a plane's normal is the same everywhere and faces the camera
    n = gt["normals"].reshape(-1, 3)
    assert np.allclose(n, n[0], atol=1e-6) and n[0, 2] < 0


def test_sphere_normals_point_from_its_centre(camera):
    rc = caster(
        (
            "ball",
            shapes.sphere(0.4, (64, 128)),
            materials.Diffuse(),
            transform(translate=(0.05, -0.03, 2.5)),
        )
    )
    gt = rc.view(camera, 1, 2)
    hit = np.isfinite(gt["depth"])
    assert 0.2 < hit.mean() < 0.9
    ys, xs = np.nonzero(hit)
    points = camera.back_project(np.stack([xs, ys], -1), gt["depth"][hit], 1, 2)
    expected = points - [0.05, -0.03, 2.5]
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert (
        np.degrees(
            np.arccos(np.clip(np.einsum("ij,ij->i", expected, gt["normals"][hit]), -1, 1))
        ).max()
        < 1.0
    )
    assert np.allclose(
        np.linalg.norm(points - [0.05, -0.03, 2.5], axis=1), 0.4, rtol=2e-3
    )  # tessellated
    # the silhouette is an edge; the interior is not
    assert gt["edges"][hit].mean() < 0.3 and gt["edges"][~hit].sum() > 0


def test_mirror_facing_the_camera_reflects_what_is_behind_it(camera):
    """Mirror at z=2 facing the camera, a wall at z=-1 behind the camera: path 2 + 3 = 5 m."""
    rc = caster(
        (
            "mirror",
            shapes.rectangle(0.8, 0.6),
            materials.Mirror(),
            transform(translate=(0, 0, 2.0), rotate_deg=FLIP),
        ),
        ("back", shapes.rectangle(20, 20), materials.Diffuse(), transform(translate=(0, 0, -1.0))),
    )
    gt = rc.view(camera, 1, 2)
    on_mirror = gt["labels"] == 1
    assert 0.1 < on_mirror.mean() < 0.9 and (gt["material"][on_mirror] == 3).all()
    layer1 = gt["layer1_depth"]
    assert np.allclose(layer1[on_mirror], 5.0, rtol=1e-5)
    assert np.isnan(layer1[~on_mirror]).all()  # the back wall is not a mirror


def test_slanted_mirror_layer1_equals_the_mirrored_geometry(camera):
    """A 30°-turned mirror: layer-1 depth equals the depth of the target reflected through the
    mirror plane."""
    mirror_pose = transform(translate=(0.1, 0, 2.0), rotate_deg=(180, 30, 0))
    target_pose = transform(translate=(-1.5, 0.0, 1.0), rotate_deg=(0, 70, 0))
    target = shapes.rectangle(6, 6)
    rc = caster(
        ("mirror", shapes.rectangle(0.8, 0.8), materials.Mirror(), mirror_pose),
        ("target", target, materials.Diffuse(), target_pose),
    )
    gt = rc.view(camera, 0, 4)
    # reflection through the mirror plane (point p0, normal n): x -> x - 2((x - p0)·n) n
    n, p0 = mirror_pose[:3, 2], mirror_pose[:3, 3]
    reflect = np.eye(4)
    reflect[:3, :3] -= 2 * np.outer(n, n)
    reflect[:3, 3] = 2 * np.dot(p0, n) * n
    virtual = caster(("virtual", target, materials.Diffuse(), reflect @ target_pose)).view(
        camera, 0, 4
    )
    on_mirror = gt["labels"] == 1
    valid = on_mirror & np.isfinite(gt["layer1_depth"])
    assert valid.sum() > 100
    assert np.allclose(gt["layer1_depth"][valid], virtual["depth"][valid], rtol=1e-5)
    # the virtual image lies behind the mirror surface
    assert (gt["layer1_depth"][valid] > gt["depth"][valid]).all()
    # where the reflection misses the target the mask is false, as everywhere off the mirror
    assert np.isnan(gt["layer1_depth"][~on_mirror]).all()


def test_thin_pane_layer1_is_the_surface_behind(camera):
    """A thin pane passes light straight: layer 1 is the wall behind it, exactly."""
    rc = caster(
        (
            "pane",
            shapes.rectangle(0.3, 0.3),
            materials.ThinGlass(),
            transform(translate=(0, 0, 1.5), rotate_deg=FLIP),
        ),
        (
            "wall",
            shapes.rectangle(10, 10),
            materials.Diffuse(),
            transform(translate=(0, 0, 2.5), rotate_deg=FLIP),
        ),
    )
    gt = rc.view(camera, 2, 0)
    pane = gt["labels"] == 1
    assert 0.1 < pane.mean() < 0.9 and (gt["material"][pane] == 4).all()
    assert np.allclose(gt["depth"][pane], 1.5, rtol=1e-6)
    assert np.allclose(gt["layer1_depth"][pane], 2.5, rtol=1e-6)
    assert (
        np.abs(gt["layer1_disparity"][pane] - camera.disparity_from_depth(np.float64(2.5))).max()
        < 1e-4
    )
    assert gt["layer1_valid"][pane].all() and not gt["layer1_valid"][~pane].any()
    assert np.isnan(gt["layer1_depth"][~pane]).all()
    assert np.allclose(gt["depth"][~pane], 2.5, rtol=1e-6)


# ----- layer 1 against analytic optics (exact geometry, paraxial on the axis) ------------------
AXIS = CameraGrid(
    grid=(3, 3),
    resolution=(65, 65),
    baseline_m=(0.01, 0.01),
    focal_length_mm=50,
    sensor_size_mm=36,
    focus_distance_m=math.inf,
)
C = 32  # the pixel on the optical axis


def test_mirror_disparity_is_exact_for_planar_mirrors(camera):
    rc = caster(
        (
            "mirror",
            shapes.rectangle(0.8, 0.6),
            materials.Mirror(),
            transform(translate=(0, 0, 2.0), rotate_deg=FLIP),
        ),
        ("back", shapes.rectangle(20, 20), materials.Diffuse(), transform(translate=(0, 0, -1.0))),
    )
    gt = rc.view(camera, 1, 2)
    on = gt["labels"] == 1
    expected = camera.disparity_from_depth(np.float64(5.0))
    assert np.abs(gt["layer1_disparity"][on] - expected).max() < 1e-4
    assert np.abs(gt["layer1_disparity_vertical"][on] - expected).max() < 1e-4


def test_thick_slab_image_is_raised_by_the_refraction():
    """A plate of thickness t and index n moves the image of the wall behind it closer: at the
    slope a = tan θ of a ray in the x-z plane, apparent depth Z - t + t · d(tan θ')/da with
    sin θ' = sin θ / n (t(1 - 1/n) on the axis), exactly."""
    t, n, Z = 0.05, 1.5, 2.5
    rc = caster(
        ("slab", shapes.box((0.6, 0.6, t)), materials.Glass(n), transform(translate=(0, 0, 1.5))),
        (
            "wall",
            shapes.rectangle(10, 10),
            materials.Diffuse(),
            transform(translate=(0, 0, Z), rotate_deg=FLIP),
        ),
    )
    gt = rc.view(AXIS, 1, 1)
    f = AXIS.focal_length_px
    for x in (C, C + 10, C + 18):
        a = (x - C) / f
        sin_out = a / math.sqrt(1 + a * a) / n
        dtan = (1 + a * a) ** -1.5 / n / (1 - sin_out**2) ** 1.5
        assert gt["layer1_depth"][C, x] == pytest.approx(Z - t + t * dtan, rel=1e-6)
    assert gt["layer1_depth"][C, C] == pytest.approx(Z - t * (1 - 1 / n), rel=1e-6)


def test_convex_mirror_image_follows_the_mirror_equation():
    """A chrome ball (radius R at distance D) shows the wall behind the camera as a virtual
    image within R/2 behind its surface: 1/s + 1/s' = -2/R on the axis."""
    D, R, W = 3.0, 0.5, 1.0
    rc = caster(
        ("ball", shapes.sphere(R, (256, 512)), materials.Mirror(), transform(translate=(0, 0, D))),
        ("back", shapes.rectangle(40, 40), materials.Diffuse(), transform(translate=(0, 0, -W))),
    )
    gt = rc.view(AXIS, 1, 1)
    s = (D - R) + W
    image = 1 / (2 / R + 1 / s)
    assert gt["layer1_depth"][C, C] == pytest.approx(D - R + image, rel=1e-5)
    assert gt["layer1_depth"][C, C] < D - R + R / 2  # not the unfolded path, metres behind
    ball = gt["labels"] == 1
    assert (gt["layer1_depth"][ball & gt["layer1_valid"]] < D).all()


def test_concave_mirror_image_follows_the_mirror_equation():
    """Inside a mirror sphere of radius R the camera sees the wall behind it imaged by the
    concave front: 1/s + 1/s' = 2/R, a real image between the camera and the mirror."""
    R, zc = 5.0, 2.0
    rc = caster(
        (
            "bowl",
            shapes.sphere(R, (512, 1024)),
            materials.Mirror(),
            transform(translate=(0, 0, zc)),
        ),
        ("back", shapes.rectangle(6, 6), materials.Diffuse(), transform(translate=(0, 0, -1.0))),
    )
    gt = rc.view(AXIS, 1, 1)
    s = (zc + R) + 1.0
    image = 1 / (2 / R - 1 / s)
    assert gt["layer1_depth"][C, C] == pytest.approx(zc + R - image, rel=1e-5)


@pytest.mark.parametrize("n", [1.5, 0.75])
def test_glass_ball_forms_the_ball_lens_image(n):
    """A glass ball is a thick lens: paraxial ray-transfer matrices (refraction at both
    surfaces, propagation through the ball) give where it images the wall behind it — a real
    image in front of it for n > 1, a virtual one behind its front for a bubble (n < 1)."""
    R, D, L = 0.3, 2.0, 4.0
    rc = caster(
        ("ball", shapes.sphere(R, (256, 512)), materials.Glass(n), transform(translate=(0, 0, D))),
        (
            "wall",
            shapes.rectangle(20, 20),
            materials.Diffuse(),
            transform(translate=(0, 0, L), rotate_deg=FLIP),
        ),
    )
    gt = rc.view(AXIS, 1, 1)

    def travel(d):
        return np.array([[1.0, d], [0.0, 1.0]])

    def refract(n1, n2, radius):  # radius > 0: centre of curvature beyond the surface
        return np.array([[1.0, 0.0], [(n1 - n2) / (radius * n2), n1 / n2]])

    system = (
        refract(n, 1.0, -R) @ travel(2 * R) @ refract(1.0, n, R) @ travel(L - D - R)
    )  # from the wall towards the camera
    distance = -system[0, 1] / system[1, 1]  # beyond the front surface, where the image forms
    assert gt["layer1_depth"][C, C] == pytest.approx(D - R - distance, rel=1e-5)
    if n > 1:
        assert (
            gt["layer1_depth"][C, C] < D
        )  # a real image in front of the ball, not the wall at 4 m
    else:
        assert D - R < gt["layer1_depth"][C, C] < L  # a virtual, diminished image behind its front


def test_cylinder_mirror_is_astigmatic():
    """A vertical mirror cylinder curves horizontally only: its horizontal EPI slope is that of
    a convex mirror, its vertical one that of a planar mirror (the unfolded path)."""
    D, R, W = 3.0, 0.4, 1.0
    rc = caster(
        (
            "cylinder",
            shapes.cylinder(R, 2.0, 2048, caps=False),
            materials.Mirror(),
            transform(translate=(0, 0, D), rotate_deg=(90, 0, 0)),
        ),
        ("back", shapes.rectangle(40, 40), materials.Diffuse(), transform(translate=(0, 0, -W))),
    )
    gt = rc.view(AXIS, 1, 1)
    s = (D - R) + W
    assert gt["layer1_depth"][C, C] == pytest.approx(D - R + 1 / (2 / R + 1 / s), rel=1e-3)
    planar = AXIS.disparity_from_depth(np.float64(D - R + s))
    assert gt["layer1_disparity_vertical"][C, C] == pytest.approx(planar, rel=1e-3)
    assert abs(gt["layer1_disparity"][C, C] - gt["layer1_disparity_vertical"][C, C]) > 0.1


def test_paths_that_escape_have_no_layer1():
    rc = caster(
        (
            "mirror",
            shapes.rectangle(0.8, 0.6),
            materials.Mirror(),
            transform(translate=(0, 0, 2.0), rotate_deg=FLIP),
        )
    )
    gt = rc.view(AXIS, 1, 1)
    on = gt["labels"] == 1
    assert on.any() and not gt["layer1_valid"].any() and np.isnan(gt["layer1_disparity"]).all()


def test_edges_mark_depth_discontinuities_only(camera):
    rc = caster(
        (
            "card",
            shapes.rectangle(0.3, 0.3),
            materials.Diffuse(),
            transform(translate=(0, 0, 1.5), rotate_deg=FLIP),
        ),
        (
            "wall",
            shapes.rectangle(10, 10),
            materials.Diffuse(),
            transform(translate=(0, 0, 2.5), rotate_deg=(160, 10, 0)),
        ),
    )
    gt = rc.view(camera, 1, 2)
    card = (gt["labels"] == 1).astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    boundary = (cv2.dilate(card, kernel) - cv2.erode(card, kernel)).astype(bool)
    assert gt["edges"].any()
    assert not gt["edges"][~boundary].any()  # nothing away from the card's outline
    assert gt["edges"][boundary].mean() > 0.4  # and most of the outline
    coarse = rc.view(
        camera, 1, 2, edge_threshold=10.0
    )  # a huge threshold leaves only label changes
    assert coarse["edges"].sum() <= gt["edges"].sum()


def test_views_iterates_the_grid_in_order(camera):
    rc = caster(
        (
            "wall",
            shapes.rectangle(10, 10),
            materials.Diffuse(),
            transform(translate=(0, 0, 3.0), rotate_deg=FLIP),
        )
    )
    got = list(rc.views(camera, workers=2, edges=False))
    assert [vh for vh, _ in got] == camera.views()
    assert all(np.allclose(gt["depth"], 3.0, rtol=1e-6) for _, gt in got)
