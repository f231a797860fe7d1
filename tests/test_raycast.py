"""The ground-truth ray caster: depth/disparity geometry, normals, labels, layer 1, edges."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lfsynth import CameraGrid
from lfsynth.raycast import RayCaster
from lfsynth.scene import Scene, materials, shapes, transform

FLIP = (180.0, 0.0, 0.0)  # a rectangle turned to face -z, i.e. the camera at the origin


@pytest.fixture
def camera() -> CameraGrid:
    return CameraGrid(grid=(3, 5), resolution=(40, 56), baseline_m=(0.02, 0.02), focal_length_mm=50, sensor_size_mm=36, focus_distance_m=2.0)


def caster(*objects) -> RayCaster:
    scene = Scene("t")
    for name, shape, material, pose in objects:
        scene.add(name, shape, material, pose)
    return RayCaster.from_scene(scene)


def test_fronto_parallel_plane(camera):
    rc = caster(("wall", shapes.rectangle(10, 10), materials.Diffuse(), transform(translate=(0, 0, 3.0), rotate_deg=FLIP)))
    f, b, zf = camera.focal_length_px, 0.02, 2.0
    for v, h in [(0, 0), (1, 2), (2, 4)]:
        gt = rc.view(camera, v, h)
        assert np.allclose(gt["depth"], 3.0, rtol=1e-6)
        assert np.allclose(camera.disparity_from_depth(gt["depth"]), f * b * (1 / 3.0 - 1 / zf), atol=1e-5)
        assert np.allclose(gt["normals"], [0, 0, -1], atol=1e-6)
        assert (gt["labels"] == 1).all() and (gt["material"] == 1).all()
        assert not gt["edges"].any() and np.isnan(gt["layer1_depth"]).all()
    focus = caster(("wall", shapes.rectangle(10, 10), materials.Diffuse(), transform(translate=(0, 0, zf), rotate_deg=FLIP)))
    assert np.abs(camera.disparity_from_depth(focus.view(camera, 1, 1)["depth"])).max() < 1e-5


def test_slanted_plane_gives_disparity_linear_in_the_image(camera):
    rc = caster(("ramp", shapes.rectangle(10, 10), materials.Diffuse(), transform(translate=(0, 0, 3.0), rotate_deg=(150, 25, 0))))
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
    rc = caster(("ball", shapes.sphere(0.4, (64, 128)), materials.Diffuse(), transform(translate=(0.05, -0.03, 2.5))))
    gt = rc.view(camera, 1, 2)
    hit = np.isfinite(gt["depth"])
    assert 0.2 < hit.mean() < 0.9
    ys, xs = np.nonzero(hit)
    points = camera.back_project(np.stack([xs, ys], -1), gt["depth"][hit], 1, 2)
    expected = points - [0.05, -0.03, 2.5]
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", expected, gt["normals"][hit]), -1, 1))).max() < 1.0
    assert np.allclose(np.linalg.norm(points - [0.05, -0.03, 2.5], axis=1), 0.4, rtol=2e-3)  # tessellated
    # the silhouette is an edge; the interior is not
    assert gt["edges"][hit].mean() < 0.3 and gt["edges"][~hit].sum() > 0


def test_mirror_facing_the_camera_reflects_what_is_behind_it(camera):
    """Mirror at z=2 facing the camera, a wall at z=-1 behind the camera: path 2 + 3 = 5 m."""
    rc = caster(
        ("mirror", shapes.rectangle(0.8, 0.6), materials.Mirror(), transform(translate=(0, 0, 2.0), rotate_deg=FLIP)),
        ("back", shapes.rectangle(20, 20), materials.Diffuse(), transform(translate=(0, 0, -1.0))),
    )
    gt = rc.view(camera, 1, 2)
    on_mirror = gt["labels"] == 1
    assert 0.1 < on_mirror.mean() < 0.9 and (gt["material"][on_mirror] == 3).all()
    layer1 = gt["layer1_depth"]
    assert np.allclose(layer1[on_mirror], 5.0, rtol=1e-5)
    assert np.isnan(layer1[~on_mirror]).all()  # the back wall is not a mirror


def test_slanted_mirror_layer1_equals_the_mirrored_geometry(camera):
    """A 30°-turned mirror: layer-1 depth equals the depth of the target reflected through the mirror plane."""
    mirror_pose = transform(translate=(0.1, 0, 2.0), rotate_deg=(180, 30, 0))
    target_pose = transform(translate=(-1.5, 0.0, 1.0), rotate_deg=(0, 70, 0))
    target = shapes.rectangle(6, 6)
    rc = caster(("mirror", shapes.rectangle(0.8, 0.8), materials.Mirror(), mirror_pose), ("target", target, materials.Diffuse(), target_pose))
    gt = rc.view(camera, 0, 4)
    # reflection through the mirror plane (point p0, normal n): x -> x - 2((x - p0)·n) n
    n, p0 = mirror_pose[:3, 2], mirror_pose[:3, 3]
    reflect = np.eye(4)
    reflect[:3, :3] -= 2 * np.outer(n, n)
    reflect[:3, 3] = 2 * np.dot(p0, n) * n
    virtual = caster(("virtual", target, materials.Diffuse(), reflect @ target_pose)).view(camera, 0, 4)
    on_mirror = gt["labels"] == 1
    valid = on_mirror & np.isfinite(gt["layer1_depth"])
    assert valid.sum() > 100
    assert np.allclose(gt["layer1_depth"][valid], virtual["depth"][valid], rtol=1e-5)
    # the virtual image lies behind the mirror surface
    assert (gt["layer1_depth"][valid] > gt["depth"][valid]).all()
    # where the reflection misses the target the mask is false, as everywhere off the mirror
    assert np.isnan(gt["layer1_depth"][~on_mirror]).all()


@pytest.mark.parametrize("thick", [False, True])
def test_glass_layer1_is_the_surface_behind(camera, thick):
    if thick:
        glass = ("pane", shapes.box((0.3, 0.3, 0.05)), materials.Glass(), transform(translate=(0, 0, 1.5)))
        front = 1.5 - 0.025
    else:
        glass = ("pane", shapes.rectangle(0.3, 0.3), materials.ThinGlass(), transform(translate=(0, 0, 1.5), rotate_deg=FLIP))
        front = 1.5
    rc = caster(glass, ("wall", shapes.rectangle(10, 10), materials.Diffuse(), transform(translate=(0, 0, 2.5), rotate_deg=FLIP)))
    gt = rc.view(camera, 2, 0)
    pane = gt["labels"] == 1
    assert 0.1 < pane.mean() < 0.9 and (gt["material"][pane] == 4).all()
    assert np.allclose(gt["depth"][pane], front, rtol=1e-6)
    assert np.allclose(gt["layer1_depth"][pane], 2.5, rtol=1e-6)
    assert np.isnan(gt["layer1_depth"][~pane]).all()
    assert np.allclose(gt["depth"][~pane], 2.5, rtol=1e-6)


def test_edges_mark_depth_discontinuities_only(camera):
    rc = caster(
        ("card", shapes.rectangle(0.3, 0.3), materials.Diffuse(), transform(translate=(0, 0, 1.5), rotate_deg=FLIP)),
        ("wall", shapes.rectangle(10, 10), materials.Diffuse(), transform(translate=(0, 0, 2.5), rotate_deg=(160, 10, 0))),
    )
    gt = rc.view(camera, 1, 2)
    card = (gt["labels"] == 1).astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    boundary = (cv2.dilate(card, kernel) - cv2.erode(card, kernel)).astype(bool)
    assert gt["edges"].any()
    assert not gt["edges"][~boundary].any()  # nothing away from the card's outline
    assert gt["edges"][boundary].mean() > 0.4  # and most of the outline
    coarse = rc.view(camera, 1, 2, edge_threshold=10.0)  # a huge threshold leaves only label changes
    assert coarse["edges"].sum() <= gt["edges"].sum()


def test_views_iterates_the_grid_in_order(camera):
    rc = caster(("wall", shapes.rectangle(10, 10), materials.Diffuse(), transform(translate=(0, 0, 3.0), rotate_deg=FLIP)))
    got = list(rc.views(camera, workers=2, edges=False))
    assert [vh for vh, _ in got] == camera.views()
    assert all(np.allclose(gt["depth"], 3.0, rtol=1e-6) for _, gt in got)
