"""Per-point scan noise, the frustum crop and the Poisson depth: analytic cases.

The noise model is checked against a scanner whose noise is known in closed form: a plane seen
from a scanner position with range noise along each ray growing linearly with range, whose
component along the normal is ``b · R · cos(incidence)``.
"""

from __future__ import annotations

import numpy as np
import pytest

from lfsynth.groundtruth.crop import cropped, in_views
from lfsynth.groundtruth.meshing import mesh_from_points, poisson_depth
from lfsynth.groundtruth.register import (
    CloudSettings,
    MeshSettings,
    RegisterSettings,
    StationSettings,
    align_stations,
    build_meshes,
)
from lfsynth.groundtruth.scan_noise import RangeNoise, fit_range_noise, with_point_sigma
from lfsynth.groundtruth.scans import Scan
from lfsynth.synthesis.scene.scripts import build_scene


def _scanned_planes(rng, b=1e-4, spacing=0.01):
    """Three 2 x 2 m planes 1.5, 3 and 4.5 m from a scanner at the origin, tilted 0, 40 and
    60 deg to its view axis, with range noise ``b · R`` along each ray (one plane alone would
    not do: on a plane ``R · cos`` is its distance, the same everywhere); outward normals face
    the scanner. Returns the scan, and each point's range and |cos| of incidence."""
    points, normals = [], []
    for distance, tilt_deg in ((1.5, 0.0), (3.0, 40.0), (4.5, 60.0)):
        n = int((2.0 / spacing) ** 2)
        u, w = rng.uniform(-1.0, 1.0, (2, n))
        tilt = np.radians(tilt_deg)
        normal = np.array([0.0, -np.sin(tilt), -np.cos(tilt)])
        e1 = np.array([1.0, 0.0, 0.0])
        e2 = np.cross(normal, e1)
        points.append(np.array([0.0, 0.0, distance]) + u[:, None] * e1 + w[:, None] * e2)
        normals.append(np.broadcast_to(normal, (n, 3)))
    points, normals = np.concatenate(points), np.concatenate(normals)
    ranges = np.linalg.norm(points, axis=1)
    rays = points / ranges[:, None]
    noisy = points + rays * rng.normal(0.0, 1.0, (len(points), 1)) * b * ranges[:, None]
    return (
        Scan(noisy, normals.copy(), origin=np.zeros(3)),
        ranges,
        np.abs(np.einsum("ij,ij->i", rays, normals)),
    )


def test_range_noise_model_recovers_a_known_scanner():
    rng = np.random.default_rng(0)
    scan, ranges, cos = _scanned_planes(rng)
    assert (
        ranges.min() < 2.0 and ranges.max() > 4.0 and cos.min() < 0.5 < cos.max()
    )  # the fit sees a spread
    model = fit_range_noise(scan)
    assert (
        model.b == pytest.approx(1e-4, rel=0.15)
        and model.gamma == pytest.approx(1.0, abs=0.25)
        and model.a_m < 3e-5
    ), model
    sigma = with_point_sigma(scan, model).sigma
    assert np.median(np.abs(sigma / (1e-4 * ranges * cos) - 1)) < 0.15


def test_point_sigma_falls_back_to_one_figure_without_a_scanner():
    rng = np.random.default_rng(1)
    scan, _, _ = _scanned_planes(rng, spacing=0.02)
    assert fit_range_noise(Scan(scan.points)) is None
    flat = with_point_sigma(Scan(scan.points, scan.normals), None).sigma
    assert np.ptp(flat) == 0 and flat[0] > 0
    assert RangeNoise(1e-4, 0.0, 1.0).sigma(np.array([2.0]), np.array([-0.5]))[0] == pytest.approx(
        5e-5
    )


def test_poisson_mesh_sigma_is_the_local_mean_over_root_n():
    """A noisy plane of 2 mm spacing with a uniform point sigma: the mesh's vertex sigma is
    the point sigma over the root of the points within one octree cell (a cell of ~4 mm holds
    about 12 points here), so well below the point sigma and above zero."""
    rng = np.random.default_rng(2)
    n = 40000
    points = np.c_[rng.uniform(-0.2, 0.2, (n, 2)), rng.normal(0, 2e-4, n)]
    scan = Scan(points, np.tile([0.0, 0.0, 1.0], (n, 1)), sigma=np.full(n, 2e-4, np.float32))
    mesh = mesh_from_points(scan, depth=7)
    cell = 0.4 / 2**7
    expected = 2e-4 / np.sqrt(n / 0.16 * np.pi * cell**2)
    assert np.median(mesh.sigma) == pytest.approx(expected, rel=0.3)


def test_poisson_depth_follows_the_spacing_without_a_cap():
    rng = np.random.default_rng(3)
    strip = np.c_[
        rng.uniform(0, 10.0, 200000), rng.uniform(0, 0.02, 200000), np.zeros(200000)
    ]  # 10 m at ~1 mm
    assert poisson_depth(strip) >= 12  # the old cap was 11
    assert poisson_depth(strip[:2000]) < poisson_depth(strip)


def _camera():
    return build_scene("scanned_objects").camera.replace(grid=(3, 3), resolution=(48, 64))


def test_crop_keeps_what_the_views_see():
    camera = _camera()
    world_from_scan = np.eye(4)
    # the camera looks along +y from (0, -3, 1); points in front, far to the side, and behind
    inside = np.array([[0.0, 1.0, 1.0], [0.3, 0.0, 1.2]])
    outside = np.array([[5.0, 0.0, 1.0], [0.0, -5.0, 1.0], [0.0, 0.0, 8.0]])
    keep = in_views(np.vstack([inside, outside]), camera, world_from_scan)
    assert keep.tolist() == [True, True, False, False, False]
    scan = Scan(np.vstack([inside, outside]), colors=np.zeros((5, 3), np.float32))
    assert len(cropped(scan, camera, world_from_scan).points) == 2
    mesh = Scan(np.vstack([inside, outside]), faces=np.array([[0, 2, 3]]))
    assert cropped(mesh, camera, world_from_scan) is mesh


def test_build_meshes_crops_and_refuses_a_scan_outside_the_views():
    camera = _camera()
    rng = np.random.default_rng(4)
    n = 20000
    # a 1 x 1 m wall 2 m in front of the camera, and a second wall 30 m to its side
    wall = np.c_[rng.uniform(-0.5, 0.5, n), np.full(n, -1.0), rng.uniform(0.5, 1.5, n)]
    far = wall + [30.0, 0.0, 0.0]
    both = Scan(np.vstack([wall, far]), path="both.ply")
    kept, meshes, models, removed = build_meshes(
        [both],
        camera,
        np.eye(4),
        RegisterSettings(
            meshing=MeshSettings(poisson_depth=6), clouds=CloudSettings(thin=False, outliers="none")
        ),
    )
    assert len(kept[0].points) == n and len(meshes) == 1 and models == [] and removed == [0]
    assert meshes[0].points[:, 0].max() < 1.0  # nothing meshed near the far wall
    uncropped, _, _, _ = build_meshes(
        [both],
        camera,
        np.eye(4),
        RegisterSettings(
            meshing=MeshSettings(poisson_depth=6),
            clouds=CloudSettings(crop=False, thin=False, outliers="none"),
        ),
    )
    assert len(uncropped[0].points) == 2 * n
    from lfsynth.core.errors import InputError

    with pytest.raises(
        InputError, match="far.ply: far: only 0 of its 20000 points lie in the light field's views"
    ):
        build_meshes(
            [Scan(far, path="far.ply")],
            camera,
            np.eye(4),
            RegisterSettings(meshing=MeshSettings(poisson_depth=6)),
        )


def test_thinning_follows_the_pixel_footprint():
    """A wall 2 m and one 4 m in front of the camera, both scanned at 0.5 mm: thinned to half
    the pixel footprint (depth / focal length / 2), the near wall keeps about (0.5 mm / its
    voxel)² of its points and the far wall a quarter of that; a cloud already coarser than
    the footprint is left as it is."""
    from lfsynth.groundtruth.register import footprint_voxel
    from lfsynth.groundtruth.scans import thinned

    camera = _camera().replace(resolution=(480, 640))  # 1.4 mm voxels 2 m away
    rng = np.random.default_rng(6)
    g = np.arange(-0.1, 0.1, 0.0005)
    u, w = (a.ravel() for a in np.meshgrid(g, g))
    near = np.c_[u, np.full(u.shape, -1.0), 1.0 + w]  # 2 m from the camera at (0, -3, 1)
    far = np.c_[u, np.full(u.shape, 1.0), 1.0 + w]  # 4 m
    points = np.vstack([near, far]) + rng.normal(0, 1e-5, (2 * len(u), 3))
    voxel = footprint_voxel(points, camera, np.eye(4))
    assert voxel[0] == pytest.approx(0.5 * 2.0 / camera.focal_length_px, rel=1e-4) and voxel[
        -1
    ] == pytest.approx(2 * voxel[0], rel=1e-4)
    out = thinned(Scan(points, origin=np.zeros(3)), voxel)
    kept_near = np.sum(out.points[:, 1] < 0)
    kept_far = np.sum(out.points[:, 1] > 0)
    assert kept_near == pytest.approx(
        len(u) * (0.0005 / voxel[0]) ** 2, rel=0.3
    ) and kept_far == pytest.approx(kept_near / 4, rel=0.3)
    coarse = Scan(points[::97] * [1, 1, 1])
    assert len(thinned(coarse, 1e-5).points) == len(coarse.points)


def test_align_stations_leaves_scans_alone_when_told_or_alone():
    scan = Scan(np.random.default_rng(5).normal(size=(200, 3)), path="a.ply")
    other = Scan(scan.points + 5.0, path="b.ply")
    same, reports = align_stations(
        [scan, other], np.zeros(3), RegisterSettings(stations=StationSettings(align=False)), print
    )
    assert same[1] is other and reports == []
    same, reports = align_stations(
        [scan, Scan(other.points, role="transparent")], np.zeros(3), RegisterSettings(), print
    )
    assert reports == []  # a transparent scan is not placed onto the opaque one


def test_dense_points_are_averaged_to_cells_and_the_sigma_still_counts_every_point(monkeypatch):
    """A plane of 0.5 mm spacing meshed at depth 7 (3.4 mm cells, ~45 points a cell): Poisson
    runs on the cells' averages, each with its points' sigma over √m, so the vertex sigma is
    still σ over the root of all the points within one cell (as the sparse case above), and the
    surface lies on the plane."""
    from lfsynth.groundtruth import meshing
    from lfsynth.groundtruth.meshing import POISSON_SCALE, _averaged_to_cells

    rng = np.random.default_rng(7)
    n = 640000
    middle = 0.5 * POISSON_SCALE * 0.4 / 2**7  # of a layer of voxels: one voxel a cell across
    points = np.c_[rng.uniform(-0.2, 0.2, (n, 2)), middle + rng.normal(0, 2e-4, n)]
    scan = Scan(points, np.tile([0.0, 0.0, 1.0], (n, 1)), sigma=np.full(n, 2e-4, np.float32))
    averaged = _averaged_to_cells(scan, POISSON_SCALE * 0.4 / 2**7, above=1000)
    assert len(averaged.points) < n / 20
    assert np.median(averaged.sigma) == pytest.approx(
        2e-4 / np.sqrt(n / 0.16 * (POISSON_SCALE * 0.4 / 2**7) ** 2), rel=0.3
    )
    assert _averaged_to_cells(
        Scan(points[::50], sigma=scan.sigma[::50]), 0.4 / 2**7, above=1000
    ).points.shape == (n // 50, 3)  # sparse: as it is
    assert _averaged_to_cells(scan, POISSON_SCALE * 0.4 / 2**7, above=n) is scan  # small: as it is
    monkeypatch.setattr(meshing, "AVERAGED_ABOVE", 1000)
    mesh = mesh_from_points(scan, depth=7)
    cell = 0.4 / 2**7
    assert np.median(mesh.sigma) == pytest.approx(
        2e-4 / np.sqrt(n / 0.16 * np.pi * cell**2), rel=0.3
    )
    inner = np.all(np.abs(mesh.points[:, :2]) < 0.15, axis=1)
    assert np.percentile(np.abs(mesh.points[inner, 2] - middle), 99) < 1e-4


def test_large_clouds_are_cleaned_and_oriented_on_voxel_statistics():
    """A noisy plane scanned from above with 300 strays 2–8 cm off it: judged on its voxel
    averages (a cap of 20 000), the cloud loses the strays and keeps the plane as when judged
    point by point, and every kept point's normal faces the scanner."""
    from lfsynth.groundtruth.scans import cleaned_with_normals

    rng = np.random.default_rng(9)
    n = 200000
    plane = np.c_[rng.uniform(-0.5, 0.5, (n, 2)), rng.normal(0, 2e-4, n)]
    strays = np.c_[
        rng.uniform(-0.5, 0.5, (300, 2)), rng.choice([-1, 1], 300) * rng.uniform(0.02, 0.08, 300)
    ]
    scan = Scan(np.vstack([plane, strays]), origin=np.array([0.3, 0.0, 2.0]))
    for cap in (10**9, 20000):
        clean, removed = cleaned_with_normals(scan, "statistical", np.zeros(3), most_points=cap)
        is_stray = np.abs(clean.points[:, 2]) > 0.01
        assert is_stray.sum() <= 6, cap
        assert len(clean.points) - is_stray.sum() > 0.97 * n and removed == len(scan.points) - len(
            clean.points
        )
        assert np.all(clean.normals[:, 2] > 0.9), cap


def test_voxel_for_leaves_about_the_points_asked_for():
    from lfsynth.groundtruth.register import registration_voxel
    from lfsynth.groundtruth.scans import occupied_voxels, thinned, voxel_for

    rng = np.random.default_rng(10)
    sheet = np.c_[rng.uniform(0, 2.0, (10**6, 2)), np.zeros(10**6)] @ np.array(
        [[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]]
    )  # tilted
    voxel = voxel_for(sheet, 30000, 1e-4)
    assert 0.7 * 30000 < occupied_voxels(sheet, voxel) <= 1.2 * 30000 and occupied_voxels(
        sheet, voxel
    ) == len(thinned(Scan(sheet), voxel).points)
    assert voxel_for(sheet, 10**7, 0.01) == 0.01  # already fewer: the smallest
    assert (
        0.7 * 30000
        < len(thinned(Scan(sheet), registration_voxel([Scan(sheet)], most_points=30000)).points)
        <= 1.2 * 30000
    )


def test_crop_projection_agrees_with_the_cameras_own():
    """The crop's single float32 matrix per view keeps the points the camera's own projection
    puts inside the enlarged image, but for those within a thousandth of a pixel of its edge."""
    from lfsynth.groundtruth.pose import from_rvec_tvec

    camera = _camera()
    world_from_scan = from_rvec_tvec([0.2, -0.1, 0.3], [0.5, -0.2, 0.1])
    rng = np.random.default_rng(11)
    points = rng.uniform(-4, 4, (200000, 3))
    keep = in_views(points, camera, world_from_scan)
    world = points @ world_from_scan[:3, :3].T + world_from_scan[:3, 3]
    V, H = camera.grid
    Y, X = camera.resolution
    expected, edge = np.zeros(len(points), bool), np.zeros(len(points), bool)
    for v, h in {(0, 0), (0, H - 1), (V - 1, 0), (V - 1, H - 1), camera.center_view}:
        pixels, depth = camera.project(world, v, h)
        with np.errstate(invalid="ignore"):
            bounds = np.c_[
                pixels[:, 0] + 0.15 * X,
                (1.15 * X) - pixels[:, 0],
                pixels[:, 1] + 0.15 * Y,
                (1.15 * Y) - pixels[:, 1],
            ]
            expected |= (depth > 0) & np.all(bounds >= 0, axis=1)
            edge |= (depth > 0) & np.any(np.abs(bounds) < 1e-3, axis=1)
    assert 0.05 < expected.mean() < 0.95
    assert np.array_equal(keep[~edge], expected[~edge])


def test_poisson_on_one_thread_repeats_bit_for_bit_and_on_two_within_a_micrometre():
    """On this smooth sheet; the default keeps one thread below a million points."""
    import open3d as o3d

    from lfsynth.groundtruth.meshing import _poisson

    rng = np.random.default_rng(8)
    n = 60000
    x, y = rng.uniform(-0.4, 0.4, (2, n))
    k1, k2 = 2 * np.pi / 0.3, 2 * np.pi / 0.4
    gradient = np.c_[
        -0.02 * k1 * np.cos(k1 * x) * np.cos(k2 * y),
        0.02 * k2 * np.sin(k1 * x) * np.sin(k2 * y),
        np.ones(n),
    ]
    points, normals = (
        np.c_[x, y, 0.02 * np.sin(k1 * x) * np.cos(k2 * y)],
        gradient / np.linalg.norm(gradient, axis=1, keepdims=True),
    )
    one, again = _poisson(points, normals, 8, threads=1), _poisson(points, normals, 8, threads=1)
    assert np.array_equal(one[0], again[0]) and np.array_equal(one[1], again[1])
    two = _poisson(points, normals, 8, threads=2)
    assert len(two[0]) == len(one[0]) and len(two[1]) == len(one[1])
    caster = o3d.t.geometry.RaycastingScene()
    caster.add_triangles(
        o3d.core.Tensor(one[0].astype(np.float32)), o3d.core.Tensor(one[1].astype(np.uint32))
    )
    assert caster.compute_distance(o3d.core.Tensor(two[0].astype(np.float32))).numpy().max() < 1e-6


def test_register_settings_keep_their_flat_form_for_one_release():
    """The flat keywords of lfsynth 0.1 build the same nested settings (with a warning), read
    back as attributes, and the report's flat ``settings`` keep their keys and order."""
    from lfsynth.groundtruth.register_settings import FLAT_NAMES, RefineSettings, TruthSettings

    with pytest.warns(DeprecationWarning, match="flat keywords"):
        old = RegisterSettings(coverage="center", refine="photometric", units="mm")
    new = RegisterSettings(
        units="mm",
        truth=TruthSettings(coverage="center"),
        refinement=RefineSettings(mode="photometric"),
    )
    assert (
        old
        == new
        == RegisterSettings.from_flat(coverage="center", refine="photometric", units="mm")
    )
    assert (new.coverage, new.refine, new.units, new.poisson_depth) == (
        "center",
        "photometric",
        "mm",
        None,
    )
    assert list(new.flat()) == list(FLAT_NAMES)
    with pytest.raises(TypeError):
        RegisterSettings(colour=True)
