"""Scan registration and registered ground truth against synthetic truth.

A Mitsuba render of ``scanned_objects`` with a known camera is the capture; its objects are
"scanned" (resampled, 0.2 mm noise, outliers, holes, an unknown rigid transform) and picked
with 0.5 px noise. Registration must recover the pose, the renderer's ground truth, masks and
calibrated uncertainty.

The CLI's pick and register commands (and their refusals of bad input) run on the same
capture.
"""

from __future__ import annotations

import json
from dataclasses import replace

import h5py
import numpy as np
import pytest
from helpers_groundtruth import compare_depth, hole_pixels, reprojection_offsets

from lfsynth.cli.main import main
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.core.validate import validate as validate_file
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.align import align_scan
from lfsynth.groundtruth.meshing import mesh_from_points
from lfsynth.groundtruth.photometric import refine_photometric
from lfsynth.groundtruth.picks import Picks, read_picks, write_picks
from lfsynth.groundtruth.pose import estimate_pose, from_rvec_tvec, pose_error, rvec_tvec
from lfsynth.groundtruth.register import (
    MeshSettings,
    RefineSettings,
    RegisterSettings,
    TruthSettings,
    photometric_views,
    register,
)
from lfsynth.groundtruth.scan_formats import load_scans
from lfsynth.groundtruth.scan_truth import ScanCaster, Uncertainty, depth_sigma
from lfsynth.simulation.scanner import return_intensity, scanner_colours, simulate_scans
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


def test_register_recovers_pose_depth_masks_and_uncertainty(capture):
    root, scene, truth = capture
    out = root / "registered.h5"
    report = register(
        str(root / "lf.h5"),
        _scans(root, truth),
        str(root / "sim" / "picks.csv"),
        str(out),
        RegisterSettings(refinement=RefineSettings(auto=True)),
    )
    assert validate_file(str(out)) == []
    center_from_scan = np.array(report["pose"]["center_from_scan"])
    true_pose = np.array(truth["center_from_scan"])
    rotation_deg, translation_m = pose_error(center_from_scan, true_pose)
    assert rotation_deg < 0.2 and translation_m < 5e-3, (rotation_deg, translation_m)
    # the pose's reprojection error over the visible surface, against the true projection
    offsets = reprojection_offsets(str(root / "lf.h5"), center_from_scan, true_pose)
    assert np.sqrt(np.mean(np.sum(offsets**2, axis=1))) < 0.15
    valid_fraction, median_rel, inside, _ = compare_depth(
        str(root / "lf.h5"), str(out), truth, truth["objects"]
    )
    assert median_rel <= 1e-3
    assert valid_fraction >= 0.9
    assert inside >= 0.9
    with LightField(str(out)) as lf:
        cam = lf.camera
        cv, ch = cam.center_view
        holes = hole_pixels(str(root / "lf.h5"), truth)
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
            RegisterSettings(
                truth=TruthSettings(coverage="center"), meshing=MeshSettings(poisson_depth=8)
            ),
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
        level["median_abs_residual_after"] < level["median_abs_residual_before"]
        for level in report["levels"]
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
        RegisterSettings(
            truth=TruthSettings(coverage="center"), meshing=MeshSettings(poisson_depth=8)
        ),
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
        RegisterSettings(
            units="mm",
            truth=TruthSettings(coverage="center"),
            refinement=RefineSettings(auto=True, mode=refine),
        ),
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
    offsets = reprojection_offsets(str(root / "lf.h5"), center_from_scan, true_pose)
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
            RegisterSettings(
                truth=TruthSettings(coverage="center"), meshing=MeshSettings(poisson_depth=7)
            ),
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
        RegisterSettings(refinement=RefineSettings(auto=True)),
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
    with h5py.File(export) as f:
        assert {
            "GT_DEPTH_FOREGROUND",
            "GT_DEPTH_BACKGROUND",
            "GT_DEPTH_FOREGROUND_MASK",
            "GT_DEPTH_BACKGROUND_MASK",
        } <= set(f)


# ----- the CLI: pick, register and bad input --------------------------------------------------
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
