"""The camera-grid model: check values, projection geometry, renderer parameters, HCI mappings."""

from __future__ import annotations

import configparser
import math

import numpy as np
import pytest
from helpers import CFG_ALL, random_pose

from lfsynth import CameraGrid
from lfsynth.core.camera import blender_from_world_from_center, world_from_center_from_blender

DINO = CameraGrid(
    grid=(9, 9),
    resolution=(512, 512),
    baseline_m=(0.06, 0.06),
    focal_length_mm=100.0,
    sensor_size_mm=35.0,
    focus_distance_m=6.9,
)


def test_dino_check_values():
    d = DINO.disparity_from_depth(np.array([6.0, 6.9, 8.0]))
    np.testing.assert_allclose(d, [1.908, 0.0, -1.749], atol=5e-4)
    assert DINO.disparity_offset_px[0] == pytest.approx(12.72, abs=5e-3)
    assert DINO.focal_length_px == pytest.approx(100 * 512 / 35)


def test_depth_disparity_inverse_and_hci_toolkit_form():
    z = np.linspace(1.0, 50.0, 200)
    d = DINO.disparity_from_depth(z)
    np.testing.assert_allclose(DINO.depth_from_disparity(d), z, rtol=1e-12)
    # HCI toolkit form of the inverse (docs/conventions.md)
    hci = 1.0 / (1000 * 35.0 * d / (60.0 * 100.0 * 512) + 1 / 6.9)
    np.testing.assert_allclose(hci, z, rtol=1e-12)


def test_infinite_focus_and_beyond_infinity():
    cam = DINO.replace(focus_distance_m=math.inf)
    assert cam.disparity_offset_px == (0.0, 0.0)
    assert cam.disparity_from_depth(10.0) == pytest.approx(cam.focal_length_px * 0.06 / 10.0)
    # with finite focus, d = -f*b/Zf is depth infinity and anything beyond has no depth
    d_inf = -DINO.disparity_offset_px[0]
    assert DINO.depth_from_disparity(d_inf) > 1e12  # infinity up to rounding
    assert np.isnan(DINO.depth_from_disparity(d_inf - 0.1))
    assert np.isnan(DINO.disparity_from_depth(np.nan))


@pytest.mark.parametrize(
    "grid,baseline", [((9, 9), (0.06, 0.06)), ((7, 5), (0.02, 0.035)), ((4, 6), (0.01, 0.01))]
)
def test_point_lands_where_disparity_says(grid, baseline):
    """A 3-D point projected into every view lands at (y - d*(by/bx)*(v-cv), x - d*(h-ch))."""
    rng = np.random.default_rng(1)
    cam = CameraGrid(
        grid=grid,
        resolution=(300, 400),
        baseline_m=baseline,
        focal_length_mm=35.0,
        sensor_size_mm=24.0,
        focus_distance_m=3.0,
        world_from_center=random_pose(rng),
    )
    cv, ch = cam.center
    centre = cam.world_from_center
    # points in front of the centre camera at 1..10 m, inside the image
    pc = np.column_stack(
        [rng.uniform(-0.3, 0.3, 50), rng.uniform(-0.2, 0.2, 50), np.ones(50)]
    ) * rng.uniform(1, 10, (50, 1))
    pw = pc @ centre[:3, :3].T + centre[:3, 3]
    xy_c, z = cam.project(pw, cv, ch)  # the (possibly virtual) centre view
    d = cam.disparity_from_depth(z)
    for v in range(cam.V):
        for h in range(cam.H):
            xy, z_view = cam.project(pw, v, h)
            np.testing.assert_allclose(z_view, z, rtol=1e-12)  # parallel axes: same planar depth
            expected_x = xy_c[:, 0] - d * (h - ch)
            expected_y = xy_c[:, 1] - d * (cam.baseline_m[1] / cam.baseline_m[0]) * (v - cv)
            np.testing.assert_allclose(xy[:, 0], expected_x, atol=1e-9)
            np.testing.assert_allclose(xy[:, 1], expected_y, atol=1e-9)


def test_zero_disparity_at_focus_distance():
    rng = np.random.default_rng(2)
    cam = DINO.replace(world_from_center=random_pose(rng))
    p = cam.back_project(np.array([[100.0, 200.0]]), np.array([6.9]), 4, 4)
    for v, h in [(0, 0), (8, 8), (0, 8), (3, 5)]:
        xy, _ = cam.project(p, v, h)
        np.testing.assert_allclose(xy, [[100.0, 200.0]], atol=1e-9)


def test_back_project_inverts_project_and_rays_hit_points():
    rng = np.random.default_rng(3)
    cam = CameraGrid(
        grid=(3, 3),
        resolution=(20, 30),
        baseline_m=(0.1, 0.1),
        focal_length_mm=20,
        sensor_size_mm=36,
        focus_distance_m=5.0,
        world_from_center=random_pose(rng),
    )
    origin, dirs = cam.pixel_rays(2, 0)
    depth = rng.uniform(1, 9, size=(20, 30))
    points = origin + dirs * depth[..., None]  # one unit along a ray = one metre of planar depth
    xy, z = cam.project(points, 2, 0)
    np.testing.assert_allclose(z, depth, rtol=1e-12)
    ys, xs = np.mgrid[0:20, 0:30]
    np.testing.assert_allclose(xy[..., 0], xs, atol=1e-9)
    np.testing.assert_allclose(xy[..., 1], ys, atol=1e-9)
    np.testing.assert_allclose(cam.back_project(xy, z, 2, 0), points, atol=1e-9)


def test_per_view_K_and_poses():
    cam = DINO
    Ks, poses = cam.Ks(), cam.world_from_cameras()
    assert Ks.shape == (9, 9, 3, 3) and poses.shape == (9, 9, 4, 4)
    np.testing.assert_allclose(
        Ks[4, 4], [[cam.focal_length_px, 0, 255.5], [0, cam.focal_length_px, 255.5], [0, 0, 1]]
    )
    # moving right by one step shifts the principal point right by the disparity offset
    assert Ks[4, 5, 0, 2] - Ks[4, 4, 0, 2] == pytest.approx(12.72, abs=5e-3)
    assert poses[4, 5, 0, 3] - poses[4, 4, 0, 3] == pytest.approx(0.06)
    assert poses[5, 4, 1, 3] - poses[4, 4, 1, 3] == pytest.approx(0.06)  # the row below: +y (down)
    np.testing.assert_allclose(poses[..., :3, :3], np.broadcast_to(np.eye(3), (9, 9, 3, 3)))


def test_blender_shift_and_mitsuba_offset_reproduce_principal_points():
    cam = DINO.replace(resolution=(384, 512))
    s = max(cam.resolution)
    for v, h in [(0, 0), (4, 4), (8, 2)]:
        k = cam.K(v, h)
        sx, sy = cam.blender_shift(v, h)
        # Blender (corner origin): cx = W/2 - shift_x*S, cy = H/2 + shift_y*S
        assert cam.width / 2 - sx * s - 0.5 == pytest.approx(k[0, 2])
        assert cam.height / 2 + sy * s - 0.5 == pytest.approx(k[1, 2])
        ox, oy = cam.mitsuba_principal_point_offset(v, h)
        assert cam.width * (0.5 - ox) - 0.5 == pytest.approx(k[0, 2])
        assert cam.height * (0.5 - oy) - 0.5 == pytest.approx(k[1, 2])
    assert cam.blender_shift(4, 4) == pytest.approx((0.0, 0.0))
    # a camera to the right must shift its frame left (negative shift_x) to keep Zf fixed
    assert cam.blender_shift(4, 5)[0] < 0


def test_blender_euler_round_trip():
    rng = np.random.default_rng(4)
    for _ in range(20):
        loc, euler = rng.normal(size=3), rng.uniform(-1.4, 1.4, size=3)
        pose = world_from_center_from_blender(loc, euler)
        loc2, euler2 = blender_from_world_from_center(pose)
        np.testing.assert_allclose(loc2, loc, atol=1e-12)
        np.testing.assert_allclose(euler2, euler, atol=1e-12)
    # a Blender camera with no rotation looks down -Z: the OpenCV z axis is world -Z
    pose = world_from_center_from_blender([0, 0, 10], [0, 0, 0])
    np.testing.assert_allclose(pose[:3, 2], [0, 0, -1])
    np.testing.assert_allclose(pose[:3, 1], [0, -1, 0])


@pytest.mark.parametrize("name", ["backgammon", "dino", "sideboard", "stripes"])
def test_hci2016_params_round_trip(name):
    path = CFG_ALL / f"{name}.cfg"
    if not path.is_file():
        pytest.skip("shared parameters_cfg_all not present")
    parser = configparser.ConfigParser()
    parser.read(path)
    params = {k: float(v) for s in ("intrinsics", "extrinsics") for k, v in parser.items(s)}
    cam = CameraGrid.from_hci2016(params)
    assert cam.grid == (int(params["num_cams_y"]), int(params["num_cams_x"]))
    assert cam.baseline_m[0] == pytest.approx(params["baseline_mm"] / 1000)
    back = cam.to_hci2016()
    for key, value in params.items():
        if key == "fstop":
            continue  # no pinhole quantity; the HCI interop keeps it verbatim
        assert back[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    assert back["offset"] == pytest.approx(
        cam.focal_length_px * cam.baseline_m[0] / cam.focus_distance_m
    )


def test_hci2013_both_variants():
    std = {
        "yRes": 768,
        "xRes": 768,
        "vRes": 9,
        "hRes": 9,
        "focalLength": 1200.0,
        "dH": 0.05,
        "dV": 0.05,
        "shift": 15.0,
    }
    cam = CameraGrid.from_hci2013(std)
    z = np.array([2.0, 4.0, 8.0])
    np.testing.assert_allclose(cam.disparity_from_depth(z), 0.05 * 1200.0 / z - 15.0, rtol=1e-12)
    back = cam.to_hci2013()
    for key, value in std.items():
        assert back[key] == pytest.approx(value, rel=1e-12)
    fov = {
        "yRes": 500,
        "xRes": 600,
        "vRes": 7,
        "hRes": 9,
        "focalLength": 0.6,
        "dH": 0.02,
        "dV": 0.02,
        "camDistance": 3.0,
    }
    cam = CameraGrid.from_hci2013(fov)
    f = 600 / (2 * math.tan(0.3))
    np.testing.assert_allclose(
        cam.disparity_from_depth(z), 0.02 * f * (1 / z - 1 / 3.0), rtol=1e-12
    )
    assert cam.grid == (7, 9) and cam.resolution == (500, 600)
    assert CameraGrid.from_hci2013({**std, "shift": 0.0}).focus_distance_m == math.inf


@pytest.mark.parametrize(
    "bad",
    [
        {"grid": (0, 9)},
        {"resolution": (512,)},
        {"baseline_m": (-0.1, 0.1)},
        {"focal_length_mm": 0},
        {"sensor_size_mm": float("nan")},
        {"focus_distance_m": -1.0},
        {"world_from_center": np.ones((4, 4))},
    ],
)
def test_invalid_models_are_rejected(bad):
    with pytest.raises(ValueError):
        CameraGrid(**bad)


def test_hci2016_rejects_unequal_baselines():
    with pytest.raises(ValueError, match="one baseline"):
        DINO.replace(baseline_m=(0.06, 0.05)).to_hci2016()


def test_fit_disparity_hits_the_requested_range():
    import pytest

    from lfsynth import CameraGrid

    cam = CameraGrid(resolution=(256, 256)).fit_disparity(2.0, 5.0, 1.5, -2.5)
    assert abs(float(cam.disparity_from_depth(2.0)) - 1.5) < 1e-9
    assert abs(float(cam.disparity_from_depth(5.0)) + 2.5) < 1e-9
    assert CameraGrid().fit_disparity(1.0, 4.0, 3.0, 0.0).focus_distance_m == pytest.approx(4.0)
    assert CameraGrid().fit_disparity(1.0, 4.0, 4.0, 1.0).focus_distance_m == float("inf")
    with pytest.raises(ValueError, match="beyond infinity"):
        CameraGrid().fit_disparity(1.0, 4.0, 3.0, 1.0)
