"""Scan registration and registered ground truth against synthetic truth.

A Mitsuba render of ``scanned_objects`` with a known camera is the capture; its objects are
"scanned" (resampled, 0.2 mm noise, outliers, holes, an unknown rigid transform) and picked
with 0.5 px noise. Registration must recover the pose, the renderer's ground truth, masks and
calibrated uncertainty.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfsynth.cli.main import main
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.core.validate import validate as validate_file
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.align import align_scan
from lfsynth.groundtruth.meshing import fill_holes, mesh_from_points
from lfsynth.groundtruth.picks import Picks, check_picks, read_picks, write_picks
from lfsynth.groundtruth.pose import estimate_pose, from_rvec_tvec, pose_error, project, rvec_tvec
from lfsynth.groundtruth.register import RegisterSettings, register
from lfsynth.groundtruth.scan_formats import load_scans
from lfsynth.groundtruth.scan_truth import ScanCaster, Uncertainty, depth_sigma
from lfsynth.simulation.scanner import simulate_scans
from lfsynth.synthesis.render.pipeline import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene


def _render(path, glass: bool):
    scene = build_scene("scanned_objects", {"glass": "true"} if glass else None)
    camera = scene.camera.replace(grid=(3, 3), resolution=(384, 512))
    render_lightfield(scene, str(path), RenderSettings(spp=8), camera)
    return scene


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    root = tmp_path_factory.mktemp("gt")
    scene = _render(root / "lf.h5", glass=False)
    truth = simulate_scans(str(root / "lf.h5"), scene, str(root / "sim"), seed=1, spacing_m=2e-3)
    return root, scene, truth


def _scans(root, truth, folder="sim"):
    return [(str(root / folder / s["path"]), s["role"]) for s in truth["scans"]]


def _compare(lf_path, out_path, truth, names):
    """Per-pixel comparison with the renderer's GT over all views. Surface pixels: the truth
    sees a scanned object there, and not inside a simulated scan hole (no data to register)."""
    stats = {"valid": 0, "surface": 0, "rel": [], "inside_2sigma": []}
    with LightField(lf_path) as a, LightField(out_path) as b:
        labels = [k for k, v in a.label_names.items() if v in names]
        for v, h in a.camera.views():
            true = a.gt("depth", v, h)
            surface = np.isin(a.gt("labels", v, h), labels) & np.isfinite(true)
            ys, xs = np.nonzero(surface)
            world = a.camera.back_project(np.stack([xs, ys], 1).astype(float), true[ys, xs], v, h)
            for centre in truth.get("holes_world", []):
                inside = np.linalg.norm(world - centre, axis=1) < truth["hole_radius_m"]
                surface[ys[inside], xs[inside]] = False
            valid = b.gt("valid", v, h) & surface
            err = np.abs(b.gt("depth", v, h)[valid] - true[valid])
            stats["valid"] += valid.sum()
            stats["surface"] += surface.sum()
            stats["rel"].append(err / true[valid])
            stats["inside_2sigma"].append(err <= 2 * b.gt("depth_sigma", v, h)[valid])
    rel, inside = np.concatenate(stats["rel"]), np.concatenate(stats["inside_2sigma"])
    return (
        stats["valid"] / stats["surface"],
        float(np.median(rel)),
        float(inside.mean()),
        float(np.max(rel)),
    )


def _hole_pixels(lf_path, truth):
    """bool [Y, X] centre-view pixels well inside the simulated scan holes."""
    with LightField(lf_path) as lf:
        cam = lf.camera
        cv, ch = cam.center_view
        true = lf.gt("depth", cv, ch)
    centres = np.array(truth["holes_world"])
    pixels, z = cam.project(centres, cv, ch)
    ys, xs = np.mgrid[0 : cam.height, 0 : cam.width]
    mask = np.zeros(true.shape, bool)
    for (x0, y0), zz in zip(pixels, z):
        r = 0.6 * truth["hole_radius_m"] * cam.focal_length_px / zz
        mask |= ((xs - x0) ** 2 + (ys - y0) ** 2 < r**2) & (np.abs(true - zz) < 0.01)
    return mask


def _reprojection_offsets(lf_path, center_from_scan, true_pose):
    """float64 [N, 2] px: where ``center_from_scan`` projects the visible scanned surface of the
    centre view (true points taken to the scan frame by ``true_pose``) minus its true pixels."""
    with LightField(lf_path) as lf:
        cam = lf.camera
        cv, ch = cam.center_view
        depth = lf.gt("depth", cv, ch)
        ys, xs = np.nonzero(np.isfinite(depth) & (lf.gt("labels", cv, ch) > 1))
    center_from_world = np.linalg.inv(cam.world_from_camera(cv, ch))
    world = cam.back_project(np.stack([xs, ys], 1).astype(float), depth[ys, xs], cv, ch)
    scan_from_center = np.linalg.inv(true_pose)
    scan_points = (
        world @ center_from_world[:3, :3].T + center_from_world[:3, 3]
    ) @ scan_from_center[:3, :3].T + scan_from_center[:3, 3]
    return project(scan_points, center_from_scan, cam.K(cv, ch)) - np.stack([xs, ys], 1)


def test_register_recovers_pose_depth_masks_and_uncertainty(capture):
    root, scene, truth = capture
    out = root / "registered.h5"
    report = register(
        str(root / "lf.h5"),
        _scans(root, truth),
        str(root / "sim" / "picks.csv"),
        str(out),
        RegisterSettings(auto=True),
    )
    assert validate_file(str(out)) == []
    center_from_scan = np.array(report["pose"]["center_from_scan"])
    true_pose = np.array(truth["center_from_scan"])
    rotation_deg, translation_m = pose_error(center_from_scan, true_pose)
    assert rotation_deg < 0.2 and translation_m < 5e-3, (rotation_deg, translation_m)
    # the pose's reprojection error over the visible surface, against the true projection
    offsets = _reprojection_offsets(str(root / "lf.h5"), center_from_scan, true_pose)
    assert np.sqrt(np.mean(np.sum(offsets**2, axis=1))) < 0.15
    valid_fraction, median_rel, inside, _ = _compare(
        str(root / "lf.h5"), str(out), truth, truth["objects"]
    )
    assert median_rel <= 1e-3
    assert valid_fraction >= 0.9
    assert inside >= 0.9
    with LightField(str(out)) as lf:
        cam = lf.camera
        cv, ch = cam.center_view
        holes = _hole_pixels(str(root / "lf.h5"), truth)
        assert holes.sum() > 20 and not lf.gt("valid", cv, ch)[holes].any()
        edges = lf.gt("edges", cv, ch)
        assert edges.any() and not (lf.gt("valid", cv, ch) & edges).any()
        sigma = lf.gt("depth_sigma", cv, ch)
        assert np.all(np.isfinite(sigma[lf.gt("valid", cv, ch)])) and np.all(
            sigma[lf.gt("valid", cv, ch)] > 0
        )
        disparity = lf.gt("disparity", cv, ch)
        assert np.allclose(
            disparity, cam.disparity_from_depth(lf.gt("depth", cv, ch)), equal_nan=True, atol=1e-4
        )
        provenance = lf.meta("provenance")["groundtruth"]
        assert (
            provenance["pose"]["reprojection_rms_px"] < 1.0
            and provenance["automatic"]["matches"] >= 12
        )


def test_pycolmap_and_opencv_agree_and_covariance_is_calibrated(capture):
    root, _, truth = capture
    picks = read_picks(str(root / "sim" / "picks.csv"))
    with LightField(str(root / "lf.h5")) as lf:
        cam = lf.camera
    K = cam.K(*cam.center_view)
    a = estimate_pose(picks, K, cam.resolution, "pycolmap")
    b = estimate_pose(picks, K, cam.resolution, "opencv")
    # nearly the same optimum (pycolmap refines with a robust loss); an unconverted 0.5 px
    # pixel-centre shift of COLMAP would move the pose by ~0.1 deg and ~5 mm here
    rotation_deg, translation_m = pose_error(a.center_from_scan, b.center_from_scan)
    assert rotation_deg < 0.02 and translation_m < 1e-3
    assert abs(a.rms_px - b.rms_px) < 0.01 and 0.4 < a.sigma_px < 0.9
    # Monte Carlo: re-noise the true pixels; the spread of the estimates matches the covariance
    rng = np.random.default_rng(5)
    true_pixels = np.array(truth["picks"]["true_pixels"])
    samples = []
    for _ in range(150):
        noisy = Picks(
            true_pixels + rng.normal(0, 0.5, true_pixels.shape), picks.points, picks.names
        )
        pose = estimate_pose(noisy, K, cam.resolution, "opencv")
        samples.append(np.concatenate(rvec_tvec(pose.center_from_scan)))
    spread = np.std(samples, axis=0)
    predicted = np.sqrt(np.diag(b.covariance)) * 0.5 / b.sigma_px
    assert np.all(np.abs(spread / predicted - 1) < 0.3), spread / predicted


def test_depth_sigma_matches_monte_carlo_of_the_pose(capture):
    root, _, truth = capture
    with LightField(str(root / "lf.h5")) as lf:
        cam = lf.camera.replace(resolution=(72, 96))  # the same camera at a quarter of the pixels
    cv, ch = cam.center_view
    scan = mesh_from_points(
        scanlib.remove_outliers(scanlib.load_scan(str(root / "sim" / "scan.ply")))[0]
    )
    pose = np.array(truth["center_from_scan"])
    rng = np.random.default_rng(0)
    covariance = np.diag([2e-4, 2e-4, 2e-4, 1e-3, 1e-3, 1e-3]) ** 2
    base = ScanCaster([scan], cam.world_from_camera(cv, ch) @ pose).view(
        cam, 2, 0, Uncertainty(pose, covariance)
    )
    depths = []
    for _ in range(40):
        params = np.concatenate(rvec_tvec(pose)) + rng.multivariate_normal(np.zeros(6), covariance)
        moved = from_rvec_tvec(params[:3], params[3:])
        depths.append(
            ScanCaster([scan], cam.world_from_camera(cv, ch) @ moved).view(cam, 2, 0)["depth"]
        )
    valid = base["valid"]
    spread = np.nanstd(np.array(depths)[:, valid], axis=0)
    ratio = spread / base["depth_sigma"][valid]
    assert valid.sum() > 200
    assert 0.75 < np.median(ratio) < 1.25, np.median(ratio)
    # the closed form used by the writer is the same function
    direct = depth_sigma(cam, 2, 0, base["depth"], base["normals"], Uncertainty(pose, covariance))
    assert np.allclose(direct[valid], base["depth_sigma"][valid], rtol=1e-5)


def test_depth_sigma_is_calibrated_over_repeated_registrations(capture, tmp_path):
    """Sixteen registrations of the same capture, each from new scans (two E57 stations, range
    noise) and new picks: the spread of each centre-view pixel's registered depth matches the
    depth_sigma those registrations write — >= 90 % of the depths lie within 2 sigma of the
    pixel's mean (and of the truth), and the median ratio of spread to sigma is between 0.5
    and 1.5, so sigma neither hides the spread nor drowns it."""
    root, scene, _ = capture
    depths, sigmas = [], []
    for r in range(16):
        folder = tmp_path / f"run{r}"
        truth = simulate_scans(
            str(root / "lf.h5"),
            scene,
            str(folder),
            seed=100 + r,
            spacing_m=3e-3,
            stations=2,
            scan_format="e57",
        )
        register(
            str(root / "lf.h5"),
            _scans(tmp_path, truth, f"run{r}"),
            str(folder / "picks.csv"),
            str(folder / "out.h5"),
            RegisterSettings(coverage="center", poisson_depth=8),
        )
        with LightField(str(folder / "out.h5")) as lf:
            valid = lf.gt("valid")
            depths.append(np.where(valid, lf.gt("depth"), np.nan))
            sigmas.append(np.where(valid, lf.gt("depth_sigma"), np.nan))
    with LightField(str(root / "lf.h5")) as lf:
        true = lf.gt("depth", *lf.camera.center_view)
    depths, sigmas = np.array(depths), np.array(sigmas)
    every = np.all(np.isfinite(depths), axis=0)
    assert every.sum() > 0.1 * every.size
    depths, sigmas, true = depths[:, every], sigmas[:, every], true[every]
    n = len(depths)
    z = (depths - depths.mean(axis=0)) / sigmas * np.sqrt(n / (n - 1))
    assert np.mean(np.abs(z) <= 2) >= 0.9
    assert np.mean(np.abs(depths - true) <= 2 * sigmas) >= 0.9
    ratio = depths.std(axis=0, ddof=1) / sigmas.mean(axis=0)
    assert 0.5 < np.median(ratio) < 1.5, np.median(ratio)


@pytest.mark.parametrize("colours", ["light field", "scanner", "intensity"])
def test_photometric_refinement_improves_a_rough_pose(capture, colours):
    """From a pose 0.08 deg and 5 mm off, photometric refinement against the centre and corner
    views comes within a fifth of that — with the light field's own colours, with a scanner
    camera's (another exposure, white balance and tone curve), and with a return intensity
    instead of colours."""
    from dataclasses import replace

    from lfsynth.groundtruth.photometric import refine_photometric
    from lfsynth.groundtruth.register import photometric_views
    from lfsynth.simulation.scanner import return_intensity, scanner_colours

    root, _, truth = capture
    true_pose = np.array(truth["center_from_scan"])
    with LightField(str(root / "lf.h5")) as lf:
        cam = lf.camera
        views = photometric_views(lf.view, cam)
    assert len(views) == 5
    scan = scanlib.remove_outliers(scanlib.load_scan(str(root / "sim" / "scan.ply")))[0]
    if colours == "scanner":
        scan = replace(scan, colors=scanner_colours(scan.colors))
    elif colours == "intensity":
        scan = replace(scan, colors=None, intensity=return_intensity(scan.colors))
    mesh = mesh_from_points(replace(scan, colors=scanlib.appearance(scan)))
    rvec, tvec = rvec_tvec(true_pose)
    start = from_rvec_tvec(
        rvec + np.array([1e-3, -8e-4, 5e-4]), tvec + np.array([3e-3, -2e-3, 4e-3])
    )
    caster = ScanCaster([mesh], cam.world_from_camera(*cam.center_view) @ start)
    refined, report = refine_photometric(views, caster, [mesh], [scan], cam, start)
    before, after = pose_error(start, true_pose), pose_error(refined, true_pose)
    assert after[0] < before[0] / 5 and after[1] < before[1] / 5, (before, after, report)
    assert all(
        l["median_abs_residual_after"] < l["median_abs_residual_before"] for l in report["levels"]
    )


def test_split_scans_are_aligned_by_icp(capture, tmp_path):
    root, scene, _ = capture
    truth = simulate_scans(
        str(root / "lf.h5"), scene, str(tmp_path / "split"), seed=2, split=True, spacing_m=2e-3
    )
    a = scanlib.remove_outliers(scanlib.load_scan(str(tmp_path / "split" / "scan_a.ply")))[0]
    b = scanlib.remove_outliers(scanlib.load_scan(str(tmp_path / "split" / "scan_b.ply")))[0]
    result = align_scan(b, a)
    rotation_deg, translation_m = pose_error(
        result.target_from_source, np.array(truth["scans"][1]["scan_a_from_this"])
    )
    assert rotation_deg < 0.05 and translation_m < 3e-4, (rotation_deg, translation_m)
    assert result.rmse_m < 1e-3 and result.fitness > 0.3
    out = tmp_path / "split.h5"
    report = register(
        str(root / "lf.h5"),
        [(str(tmp_path / "split" / s["path"]), s["role"]) for s in truth["scans"]],
        str(tmp_path / "split" / "picks.csv"),
        str(out),
        RegisterSettings(coverage="center", poisson_depth=8),
    )
    assert len(report["alignment"]) == 1
    with LightField(str(out)) as lf, LightField(str(root / "lf.h5")) as ref:
        assert lf.gt_coverage("depth") == "reference"
        valid = lf.gt("valid")
        true = ref.gt("depth", *ref.camera.center_view)
        rel = np.abs(lf.gt("depth")[valid] - true[valid]) / true[valid]
        assert valid.sum() > 0.15 * valid.size and np.median(rel) < 1e-3


@pytest.mark.parametrize(
    "scan_format, aligned, colours, refine",
    [
        ("e57", True, "scanner", "none"),
        ("ptx", False, "intensity", "photometric"),
        ("e57", False, "scanner", "photometric"),
    ],
)
def test_stations_in_one_scanner_file_in_millimetres_register(
    capture, tmp_path, scan_format, aligned, colours, refine
):
    """Three stations 2-5 m from the objects and 20-35 deg apart, each keeping what it sees
    (occlusion, grazing angles, range noise), written in millimetres into one E57 / PTX with
    their scanner positions — registered by the file, or each in its own scanner frame with a
    random heading (an unregistered export) — with a scanner camera's colours (another
    exposure, white balance and tone curve) or only a return intensity: registered with
    --units mm --auto, with and without --refine photometric, the pose reprojects the visible
    surface to within 0.1 px of the truth and the centre view's depth has a median relative
    error <= 1e-3."""
    root, scene, _ = capture
    folder = tmp_path / scan_format
    truth = simulate_scans(
        str(root / "lf.h5"),
        scene,
        str(folder),
        seed=4,
        spacing_m=2e-3,
        stations=3,
        scan_format=scan_format,
        units="mm",
        aligned=aligned,
        scanner_colors=colours == "scanner",
        intensity_only=colours == "intensity",
    )
    assert truth["scans"] == [{"path": f"scan.{scan_format}", "role": "object", "stations": 3}]
    stations = load_scans(str(folder / f"scan.{scan_format}"), units="mm")
    assert len(stations) == 3 and all(s.origin is not None and s.normals is None for s in stations)
    if colours == "intensity":
        assert all(s.colors is None and s.intensity is not None for s in stations)
    else:  # not the light field's colours: the scanner camera is brighter and bluer
        with LightField(str(root / "lf.h5")) as lf:
            mean_view = lf.center.reshape(-1, 3).mean(axis=0) / 255
        mean_scan = np.concatenate([s.colors for s in stations]).mean(axis=0)
        assert mean_scan[2] / mean_scan[0] > 1.2 * mean_view[2] / mean_view[0]
    counts = [s["points"] for s in truth["stations"]]
    assert min(counts) > 0.2 * max(counts)  # each station sees a good part, none all of it
    in_metres = load_scans(str(folder / f"scan.{scan_format}"), units="m")[0]
    assert np.allclose(in_metres.points / 1000, stations[0].points)  # the file holds millimetres
    out = tmp_path / "registered.h5"
    report = register(
        str(root / "lf.h5"),
        [(str(folder / s["path"]), s["role"]) for s in truth["scans"]],
        str(folder / "picks.csv"),
        str(out),
        RegisterSettings(coverage="center", units="mm", auto=True, refine=refine),
    )
    if refine == "photometric":
        assert report["photometric"]["views"] and "skipped" not in report["photometric"]
    if aligned:  # the file registers its stations: checked, not moved
        assert [a["method"] for a in report["alignment"]] == ["file", "file"]
    else:  # metres and tens of degrees apart: only global registration finds them
        for placed, station in zip(report["alignment"], truth["stations"][1:]):
            assert placed["method"].startswith("global"), placed
            rotation_deg, translation_m = pose_error(
                np.array(placed["target_from_source"]), np.array(station["scan_from_station"])
            )
            assert rotation_deg < 0.05 and translation_m < 1e-3, (rotation_deg, translation_m)
    center_from_scan = np.array(report["pose"]["center_from_scan"])
    true_pose = np.array(truth["center_from_scan"])
    offsets = _reprojection_offsets(str(root / "lf.h5"), center_from_scan, true_pose)
    assert np.mean(np.linalg.norm(offsets, axis=1)) <= 0.1
    with LightField(str(root / "lf.h5")) as lf:
        depth = lf.gt("depth", *lf.camera.center_view)
    with LightField(str(out)) as lf:
        valid = lf.gt("valid")
        rel = np.abs(lf.gt("depth")[valid] - depth[valid]) / depth[valid]
        assert valid.sum() > 0.15 * valid.size and np.median(rel) <= 1e-3


def test_a_station_of_other_objects_is_refused_by_name(capture, tmp_path):
    """Two unaligned stations of the objects and a third file scanning another surface (a
    rippled patch at their range): the two are placed, the third is refused with one line that
    names it, and no output is written."""
    root, scene, _ = capture
    truth = simulate_scans(
        str(root / "lf.h5"),
        scene,
        str(tmp_path / "sim"),
        seed=6,
        spacing_m=3e-3,
        stations=2,
        scan_format="ply",
        aligned=False,
    )
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.3, 0.3, (30000, 2))
    other = scanlib.Scan(
        np.c_[xy, 0.03 * np.sin(40 * xy[:, 0]) * np.cos(25 * xy[:, 1]) + 3.0], origin=np.zeros(3)
    )
    scanlib.save_scan(other, str(tmp_path / "other.ply"))
    specs = [(str(tmp_path / "sim" / s["path"]), s["role"]) for s in truth["scans"]] + [
        (str(tmp_path / "other.ply"), "object")
    ]
    out = tmp_path / "registered.h5"
    with pytest.raises(InputError) as caught:
        register(
            str(root / "lf.h5"),
            specs,
            str(tmp_path / "sim" / "picks.csv"),
            str(out),
            RegisterSettings(coverage="center", poisson_depth=7),
        )
    assert (
        caught.value.path.endswith("other.ply")
        and "cannot be registered to scan_0, scan_1" in str(caught.value)
        and "\n" not in str(caught.value)
    )
    assert not out.exists()


def test_separately_scanned_glass_gives_two_layers(tmp_path):
    scene = _render(tmp_path / "lf.h5", glass=True)
    truth = simulate_scans(
        str(tmp_path / "lf.h5"),
        scene,
        str(tmp_path / "sim"),
        seed=3,
        transparent=["pane"],
        spacing_m=2e-3,
    )
    out = tmp_path / "two_layer.h5"
    register(
        str(tmp_path / "lf.h5"),
        _scans(tmp_path, truth),
        str(tmp_path / "sim" / "picks.csv"),
        str(out),
        RegisterSettings(auto=True),
    )
    assert validate_file(str(out)) == []
    with LightField(str(tmp_path / "lf.h5")) as a, LightField(str(out)) as b:
        cv, ch = a.camera.center_view
        glass = b.gt("material", cv, ch) == b.material_classes.index("glass")
        pane = a.gt("labels", cv, ch) == [k for k, v in a.label_names.items() if v == "pane"][0]
        assert (glass & pane).sum() > 0.9 * pane.sum()  # the pane is layer 0 where it is seen
        true1 = a.gt("depth", cv, ch, layer=1)
        valid1 = b.gt("valid", cv, ch, layer=1)
        assert valid1.sum() > 1000 and not (valid1 & ~glass).any()
        rel = np.abs(b.gt("depth", cv, ch, layer=1)[valid1] - true1[valid1]) / true1[valid1]
        assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2
    export = tmp_path / "lf2013.h5"
    assert main(["export", str(out), "--format", "hci2013", str(export)]) == 0
    import h5py

    with h5py.File(export) as f:
        assert {
            "GT_DEPTH_FOREGROUND",
            "GT_DEPTH_BACKGROUND",
            "GT_DEPTH_FOREGROUND_MASK",
            "GT_DEPTH_BACKGROUND_MASK",
        } <= set(f)


# ----- scans ------------------------------------------------------------------------------------
def _plane_cloud(rng, n=20000):
    points = np.c_[rng.uniform(-0.1, 0.1, (n, 2)), rng.normal(0, 2e-4, n)]
    return points


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".xyz"])
def test_point_cloud_formats_round_trip(tmp_path, suffix):
    rng = np.random.default_rng(0)
    scan = scanlib.Scan(_plane_cloud(rng, 500))
    path = scanlib.save_scan(scan, tmp_path / f"cloud{suffix}")
    back = scanlib.load_scan(path)
    assert not back.is_mesh and np.allclose(back.points, scan.points, atol=1e-6)


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl"])
def test_mesh_formats_round_trip(tmp_path, suffix):
    from lfsynth.synthesis.scene import shapes

    mesh = shapes.box((0.1, 0.2, 0.3)).mesh
    path = scanlib.save_scan(
        scanlib.Scan(mesh.vertices, faces=mesh.faces), tmp_path / f"box{suffix}"
    )
    back = scanlib.load_scan(path)
    assert back.is_mesh and len(back.faces) == len(mesh.faces)
    area = lambda s: (
        0.5
        * np.linalg.norm(
            np.cross(
                s.points[s.faces[:, 1]] - s.points[s.faces[:, 0]],
                s.points[s.faces[:, 2]] - s.points[s.faces[:, 0]],
            ),
            axis=1,
        ).sum()
    )  # noqa: E731
    assert area(back) == pytest.approx(2 * (0.02 + 0.03 + 0.06), rel=1e-5)


@pytest.mark.parametrize("method", ["statistical", "radius", "density"])
def test_outlier_removal_drops_strays_and_keeps_the_surface(method):
    rng = np.random.default_rng(1)
    surface = _plane_cloud(rng)
    strays = rng.uniform([-0.1, -0.1, 0.005], [0.1, 0.1, 0.05], (200, 3))
    scan = scanlib.Scan(np.concatenate([surface, strays]))
    clean, removed = scanlib.remove_outliers(scan, method)
    kept_strays = np.sum(clean.points[:, 2] > 0.004)
    assert kept_strays < 20 and len(clean.points) - kept_strays > 0.97 * len(surface), (
        method,
        kept_strays,
        removed,
    )


def test_noise_sigma_measures_scan_noise():
    rng = np.random.default_rng(2)
    assert scanlib.noise_sigma(_plane_cloud(rng, 50000)) == pytest.approx(2e-4, rel=0.15)


def test_poisson_marks_hole_fills_and_drops_balloons():
    rng = np.random.default_rng(3)
    points = _plane_cloud(rng, 40000)
    hole = np.linalg.norm(points[:, :2] - [0.03, -0.02], axis=1) < 0.015
    scan = scanlib.Scan(points[~hole], np.tile([0.0, 0.0, 1.0], ((~hole).sum(), 1)))
    mesh = mesh_from_points(scan)
    centroids = mesh.points[mesh.faces].mean(axis=1)
    in_hole = np.linalg.norm(centroids[:, :2] - [0.03, -0.02], axis=1) < 0.01
    assert in_hole.sum() > 10 and mesh.filled[in_hole].all()
    # no surface far from the data survives (the closed Poisson balloon is trimmed)
    assert np.abs(centroids[:, 2]).max() < 0.01 and np.abs(centroids[:, :2]).max() < 0.11
    assert mesh.filled.mean() < 0.2


def test_fill_holes_marks_new_triangles():
    from lfsynth.synthesis.scene import shapes

    sphere = shapes.sphere(0.1, (16, 32)).mesh
    keep = np.ones(len(sphere.faces), bool)
    keep[100:110] = False
    scan = scanlib.Scan(
        sphere.vertices, faces=sphere.faces[keep], filled=np.zeros(keep.sum(), bool)
    )
    closed = fill_holes(scan)
    assert (
        len(closed.faces) > len(scan.faces)
        and closed.filled[len(scan.faces) :].all()
        and not closed.filled[: len(scan.faces)].any()
    )


# ----- picks and bad input -----------------------------------------------------------------
def test_picks_round_trip_csv_and_json(tmp_path):
    rng = np.random.default_rng(4)
    pixels, points = rng.uniform(0, 100, (8, 2)), rng.normal(size=(8, 3))
    for name in ("p.csv", "p.json"):
        write_picks(tmp_path / name, pixels, points)
        back = read_picks(tmp_path / name)
        assert np.allclose(back.pixels, pixels, atol=1e-3) and np.allclose(
            back.points, points, atol=1e-6
        )
    write_picks(tmp_path / "template.csv", pixels)  # unfilled rows are skipped
    assert len(read_picks(tmp_path / "template.csv")) == 0


@pytest.mark.parametrize(
    "case, message",
    [
        ("few", "a pose needs at least 6"),
        ("outside", "lies outside the"),
        ("collinear", "lie on one line"),
        ("duplicate", "duplicate"),
    ],
)
def test_bad_picks_are_rejected(case, message):
    rng = np.random.default_rng(6)
    pixels, points = rng.uniform(5, 40, (10, 2)), rng.normal(size=(10, 3))
    if case == "few":
        pixels, points = pixels[:4], points[:4]
    elif case == "outside":
        pixels[3] = (70.0, 20.0)
    elif case == "collinear":
        points = np.outer(np.arange(10.0), [1.0, 2.0, 3.0])
    elif case == "duplicate":
        pixels[5] = pixels[2]
    with pytest.raises(InputError, match=message):
        check_picks(
            Picks(pixels, points, tuple(f"p{i}" for i in range(len(pixels))), "picks.csv"), (48, 64)
        )


def test_cli_pick_register_and_bad_input(capture, tmp_path, capsys):
    root, _, truth = capture
    lf, scan = str(root / "lf.h5"), str(root / "sim" / "scan.ply")
    template = tmp_path / "picks.csv"
    assert (
        main(["groundtruth", "pick", lf, "--scan", scan, "-o", str(template), "--count", "12"]) == 0
    )
    assert (tmp_path / "picks_overlay.png").stat().st_size > 1000
    header = template.read_text().splitlines()
    assert header[0] == "name,x_px,y_px,X_m,Y_m,Z_m" and len(header) > 6
    assert (
        main(["groundtruth", "pick", lf, "--scan", scan, "-o", str(template)]) == 2
    )  # unfilled: kept, not rewritten
    assert "filled yet" in capsys.readouterr().err and template.read_text().splitlines() == header
    # a filled file is checked: pose, residuals, overlay with reprojections
    filled = root / "sim" / "picks.csv"
    assert main(["groundtruth", "pick", lf, "--scan", scan, "-o", str(filled)]) == 0
    assert "reprojection RMS" in capsys.readouterr().out
    out = tmp_path / "out.h5"
    assert (
        main(
            [
                "groundtruth",
                "register",
                lf,
                "--scan",
                scan,
                "--points",
                str(filled),
                "-o",
                str(out),
                "--center-only",
                "--method",
                "opencv",
            ]
        )
        == 0
    )
    assert (tmp_path / "out_gt.png").stat().st_size > 1000
    with LightField(str(out)) as f:
        assert f.gt_coverage("depth_sigma") == "reference"
    capsys.readouterr()
    # bad input: one line, exit 2, no output file
    bad_scan = tmp_path / "broken.ply"
    bad_scan.write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    few = tmp_path / "few.csv"
    write_picks(
        few,
        np.array(truth["picks"]["true_pixels"])[:4],
        np.zeros((4, 3)) + np.arange(4)[:, None] * [1, 0.5, 0.2],
    )
    outside = tmp_path / "outside.csv"
    rows = read_picks(str(filled))
    write_picks(outside, rows.pixels + [[1e4, 0]], rows.points)
    cases = [
        (["--scan", str(bad_scan), "--points", str(filled)], "broken.ply"),
        (["--scan", str(tmp_path / "missing.ply"), "--points", str(filled)], "scan file not found"),
        (["--scan", scan, "--points", str(few)], "at least 6"),
        (["--scan", scan, "--points", str(outside)], "outside"),
    ]
    for extra, message in cases:
        target = tmp_path / "bad.h5"
        assert main(["groundtruth", "register", lf, *extra, "-o", str(target)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and "Traceback" not in err[0], err
        assert not target.exists() and not (tmp_path / "bad.h5.partial").exists()
    json.loads((root / "sim" / "truth.json").read_text())
