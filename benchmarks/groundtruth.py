"""Scan registration: time for 9×9 views of 1024² against a 5M-triangle mesh; accuracy on
synthetic truth.

The scan is a relief panel (a mesh scan of ~5M triangles, binary PLY, in its own frame) seen
by a 9×9 light field of 1024² px whose views are flat grey (their content does not change the
cost of geometric registration). Picks are 40 true surface points with 0.5 px noise.
Registration = reading the scan, picks, pose, hole closing; GT = depth, normals, labels, edges,
validity and depth 1-sigma for all 81 views, written to HDF5. A second run meshes a point-cloud
scan (``--cloud-points``) to time Poisson reconstruction. Each figure comes from the job's own
timings (``/meta/provenance`` groundtruth.timings_s).

The accuracy part renders ``scanned_objects`` (3×3 of 384×512, Mitsuba), simulates scans and
picks (``lfsynth.simulation.scanner``) and registers them with each option set, printing pose
errors, the pose's reprojection error against the true projection, the median relative depth
error over all views, valid pixels over true surface pixels (outside the simulated holes) and
the share of valid pixels whose true error is within 2σ.
The stations part writes what a terrestrial scanner session exports: ``--stations`` (5) stations
2–5 m from a relief panel in a room (back wall, floor), each keeping what it sees (Open3D ray
casting, 80° grazing cut, range noise), ``--points`` (20 M) points in all, in one E57 file in
millimetres, registered by the file; the light field is 9×9 of 1024² looking at the panel.
It prints the registration time (reading to the ray caster, from the job's timings), the GT
time, peak memory and the depth error of the centre view against the true surface.
Run: ``.venv/bin/python benchmarks/groundtruth.py [--part speed|accuracy|stations|all]
[--triangles 5e6] [--size 1024] [--grid 9] [--points 2e7] [--stations 5]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

import numpy as np


def picks_and_capture(
    folder: str,
    camera,
    surface,
    scan_from_world: np.ndarray,
    rng: np.random.Generator,
    spread: tuple[float, float],
    scene: str,
) -> tuple[str, str]:
    """Write ``picks.csv`` (40 true points of ``surface`` (world) seen in the centre view, at
    pixels uniform in ``spread`` × the image size, with 0.5 px noise; points in the scan frame)
    and ``capture.h5`` (flat grey views: their content does not change the cost of geometric
    registration); returns their paths."""
    from lfsynth.core.raycast import RayCaster, Surface
    from lfsynth.core.writer import LightFieldWriter
    from lfsynth.groundtruth.picks import write_picks

    size = camera.width
    cv, ch = camera.center_view
    pixels = rng.uniform(spread[0] * size, spread[1] * size, (40, 2))
    origin = camera.world_from_camera(cv, ch)[:3, 3]
    dirs = camera.back_project(pixels, np.ones(len(pixels)), cv, ch) - origin
    hits = RayCaster([Surface(surface, 1)]).cast(origin, dirs, normals=False)
    world = origin + dirs * hits.t[:, None]
    picks_path = os.path.join(folder, "picks.csv")
    write_picks(
        picks_path,
        pixels + rng.normal(0, 0.5, pixels.shape),
        world @ scan_from_world[:3, :3].T + scan_from_world[:3, 3],
    )
    lf_path = os.path.join(folder, "capture.h5")
    grey = np.full((camera.height, camera.width, 3), 128, np.uint8)
    with LightFieldWriter(
        lf_path, camera, source="benchmark", scene=scene, category="capture"
    ) as writer:
        for v, h in writer.pending():
            writer.write_view(v, h, grey)
    return picks_path, lf_path


def make_inputs(folder: str, triangles: float, size: int, grid: int, cloud_points: int) -> dict:
    from lfsynth.core.camera import CameraGrid
    from lfsynth.groundtruth.pose import from_rvec_tvec
    from lfsynth.groundtruth.scans import Scan, save_scan
    from lfsynth.synthesis.scene import shapes, transform
    from lfsynth.synthesis.scene.transforms import look_at

    segments = int(np.sqrt(triangles / 2))
    relief = shapes.relief(0.6, 0.6, amplitude=0.02, feature_m=0.05, segments=segments, seed=1).mesh
    world_from_object = transform(translate=(0.0, 1.0, 0.0), rotate_deg=(90.0, 0.0, 0.0))
    vertices = relief.vertices @ world_from_object[:3, :3].T + world_from_object[:3, 3]
    camera = CameraGrid(
        grid=(grid, grid),
        resolution=(size, size),
        baseline_m=(0.005, 0.005),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=1.0,
        world_from_center=look_at(eye=(0.0, 0.0, 0.0), target=(0.0, 1.0, 0.0)),
    )
    scan_from_world = from_rvec_tvec([0.3, -0.2, 0.5], [0.1, -0.2, 0.3])
    scan_path = os.path.join(folder, "relief.ply")
    save_scan(
        Scan(vertices @ scan_from_world[:3, :3].T + scan_from_world[:3, 3], faces=relief.faces),
        scan_path,
    )
    rng = np.random.default_rng(0)
    picks_path, lf_path = picks_and_capture(
        folder,
        camera,
        relief.__class__(vertices, relief.faces),
        scan_from_world,
        rng,
        (0.2, 0.8),
        "relief",
    )
    cloud_path = os.path.join(folder, "relief_cloud.ply")
    if cloud_points:
        from lfsynth.simulation.scanner import sample_surface

        spacing = np.sqrt(0.36 / cloud_points)
        points, normals = sample_surface(vertices, relief.faces, spacing, rng)
        points = points + normals * rng.normal(0, 2e-4, (len(points), 1))
        R, t = scan_from_world[:3, :3], scan_from_world[:3, 3]
        save_scan(Scan(points @ R.T + t, normals @ R.T), cloud_path)
    return {
        "lf": lf_path,
        "scan": scan_path,
        "cloud": cloud_path if cloud_points else None,
        "picks": picks_path,
        "triangles": len(relief.faces),
    }


def run(inputs: dict, scan: str, out: str) -> dict:
    from lfsynth.groundtruth.register import register

    t = time.perf_counter()
    report = register(inputs["lf"], [(scan, "object")], inputs["picks"], out)
    report["wall_s"] = time.perf_counter() - t
    return report


ACCURACY_RUNS = [
    ("picks only (pycolmap)", False, {}, {}),
    ("picks only (opencv)", False, {}, {"method": "opencv"}),
    ("--auto", False, {}, {"auto": True}),
    ("--refine photometric", False, {}, {"refine": "photometric"}),
    ("--split --auto (ICP)", False, {"split": True}, {"auto": True}),
    ("glass --transparent --auto", True, {"transparent": ["pane"]}, {"auto": True}),
    (
        "3 stations, E57 in mm, scanner colours, --auto",
        False,
        {"stations": 3, "scan_format": "e57", "units": "mm", "scanner_colors": True},
        {"auto": True, "units": "mm"},
    ),
    (
        "3 unaligned stations, PTX in mm, intensity only, --auto --refine photometric",
        False,
        {
            "stations": 3,
            "scan_format": "ptx",
            "units": "mm",
            "aligned": False,
            "intensity_only": True,
        },
        {"auto": True, "refine": "photometric", "units": "mm"},
    ),
]
"""(name, glass scene, simulate_scans options, RegisterSettings.from_flat options) per row."""


def _depth_scores(lf_path: str, out: str, truth: dict) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Relative depth errors and "within 2 sigma" flags of the registered GT over the true
    surface of the scanned objects (holes left out), and the valid and surface pixel counts."""
    from lfsynth.core.lightfield import LightField

    rel, inside, valid_n, surface_n = [], [], 0, 0
    with LightField(lf_path) as a, LightField(out) as b:
        cam = a.camera
        labels = [
            k for k, v in a.label_names.items() if v in truth["objects"] + truth["transparent"]
        ]
        for v, h in cam.views():
            true = a.gt("depth", v, h)
            surface = np.isin(a.gt("labels", v, h), labels) & np.isfinite(true)
            ys, xs = np.nonzero(surface)
            world = cam.back_project(np.stack([xs, ys], 1).astype(float), true[ys, xs], v, h)
            for centre in truth["holes_world"]:
                gone = np.linalg.norm(world - centre, axis=1) < truth["hole_radius_m"]
                surface[ys[gone], xs[gone]] = False
            valid = b.gt("valid", v, h) & surface
            err = np.abs(b.gt("depth", v, h)[valid] - true[valid])
            rel.append(err / true[valid])
            inside.append(err <= 2 * b.gt("depth_sigma", v, h)[valid])
            valid_n += valid.sum()
            surface_n += surface.sum()
    return np.concatenate(rel), np.concatenate(inside), valid_n, surface_n


def _reprojection(lf_path: str, truth: dict, estimate: np.ndarray, true_pose: np.ndarray) -> float:
    """RMS (px) of the true surface points of the centre view projected with the estimated pose."""
    from lfsynth.core.lightfield import LightField
    from lfsynth.groundtruth.pose import project

    with LightField(lf_path) as a:
        cam = a.camera
        labels = [
            k for k, v in a.label_names.items() if v in truth["objects"] + truth["transparent"]
        ]
        cv, ch = cam.center_view
        true = a.gt("depth", cv, ch)
        ys, xs = np.nonzero(np.isin(a.gt("labels", cv, ch), labels) & np.isfinite(true))
    center_from_world = np.linalg.inv(cam.world_from_camera(cv, ch))
    world = cam.back_project(np.stack([xs, ys], 1).astype(float), true[ys, xs], cv, ch)
    scan_from_center = np.linalg.inv(true_pose)
    points = (world @ center_from_world[:3, :3].T + center_from_world[:3, 3]) @ scan_from_center[
        :3, :3
    ].T + scan_from_center[:3, 3]
    offsets = project(points, estimate, cam.K(cv, ch)) - np.stack([xs, ys], 1)
    return float(np.sqrt(np.mean(np.sum(offsets**2, axis=1))))


def accuracy(folder: str) -> None:
    from lfsynth.groundtruth.pose import pose_error
    from lfsynth.groundtruth.register import RegisterSettings, register
    from lfsynth.simulation.scanner import simulate_scans
    from lfsynth.synthesis.render.pipeline import RenderSettings, render_lightfield
    from lfsynth.synthesis.scene.scripts import build_scene

    print(
        "| run | rotation error | translation error | reprojection vs truth | median rel. "
        "depth error | valid / surface | error <= 2 sigma | time |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for index, (name, glass, sim, options) in enumerate(ACCURACY_RUNS):
        scene = build_scene("scanned_objects", {"glass": "true"} if glass else None)
        lf_path = os.path.join(folder, f"lf_{glass}.h5")
        if not os.path.exists(lf_path):
            render_lightfield(
                scene,
                lf_path,
                RenderSettings(spp=16),
                scene.camera.replace(grid=(3, 3), resolution=(384, 512)),
            )
        sim_dir = os.path.join(folder, f"run{index}")
        truth = simulate_scans(lf_path, scene, sim_dir, seed=1, **sim)
        out = os.path.join(folder, "accuracy.h5")
        t = time.perf_counter()
        report = register(
            lf_path,
            [(os.path.join(sim_dir, s["path"]), s["role"]) for s in truth["scans"]],
            os.path.join(sim_dir, "picks.csv"),
            out,
            RegisterSettings.from_flat(**options),
            overwrite=True,
        )
        elapsed = time.perf_counter() - t
        estimate = np.array(report["pose"]["center_from_scan"])
        true_pose = np.array(truth["center_from_scan"])
        rotation, translation = pose_error(estimate, true_pose)
        rel, inside, valid_n, surface_n = _depth_scores(lf_path, out, truth)
        reprojection = _reprojection(lf_path, truth, estimate, true_pose)
        print(
            f"| {name} | {rotation:.4f} deg | {1e3 * translation:.2f} mm | {reprojection:.4f} "
            f"px | {np.median(rel):.1e} | "
            f"{100 * valid_n / surface_n:.1f}% | {100 * inside.mean():.2f}% | {elapsed:.1f} s |"
        )


def _stations_room() -> list:
    """The scanned room: a relief before a back wall, over a floor (world frame meshes)."""
    from lfsynth.core.mesh import TriMesh
    from lfsynth.synthesis.scene import shapes, transform

    relief = shapes.relief(0.6, 0.6, amplitude=0.02, feature_m=0.05, segments=400, seed=1).mesh
    parts = [
        (relief, transform(translate=(0.0, 1.0, 0.0), rotate_deg=(90.0, 0.0, 0.0))),
        (
            shapes.rectangle(4.0, 2.5).mesh,
            transform(translate=(0.0, 2.6, 0.6), rotate_deg=(90.0, 0.0, 0.0)),
        ),  # back wall
        (
            shapes.rectangle(4.0, 4.0).mesh,
            transform(translate=(0.0, 0.6, -0.65), rotate_deg=(0.0, 0.0, 0.0)),
        ),
    ]  # floor
    return [TriMesh(m.vertices @ T[:3, :3].T + T[:3, 3], m.faces) for m, T in parts]


def _surface_area(meshes) -> float:
    """Total triangle area (m²) of the meshes."""
    return sum(
        0.5
        * np.linalg.norm(
            np.cross(
                m.vertices[m.faces[:, 1]] - m.vertices[m.faces[:, 0]],
                m.vertices[m.faces[:, 2]] - m.vertices[m.faces[:, 0]],
            ),
            axis=1,
        ).sum()
        for m in meshes
    )


def _station_scan(caster, meshes, origin, spacing, rng):
    """One station's scan (world frame): the surface sampled anew, what the station sees, with
    range noise of 1e-4 of the range."""
    import open3d as o3d

    from lfsynth.groundtruth.scans import Scan
    from lfsynth.simulation.scanner import sample_surface

    sampled = [sample_surface(m.vertices, m.faces, spacing, rng) for m in meshes]
    world = np.concatenate([p for p, _ in sampled])
    normals = np.concatenate([n for _, n in sampled])
    rays = world - origin
    ranges = np.linalg.norm(rays, axis=1)
    directions = rays / ranges[:, None]
    hits = caster.cast_rays(
        o3d.core.Tensor(
            np.hstack([np.broadcast_to(origin, world.shape), directions]).astype(np.float32)
        )
    )["t_hit"].numpy()
    seen = (hits >= ranges - 2e-3) & (
        np.abs(np.einsum("ij,ij->i", directions, normals)) > np.cos(np.radians(80.0))
    )
    noisy = (
        world[seen]
        + directions[seen] * rng.normal(0.0, 1.0, (int(seen.sum()), 1)) * 1e-4 * ranges[seen, None]
    )
    return Scan(noisy, intensity=rng.random(int(seen.sum())).astype(np.float32), origin=origin)


def make_stations(folder: str, points_total: float, stations: int, size: int, grid: int) -> dict:
    """The stations inputs (see the module docstring): ``{"lf", "scan", "picks", "truth"}``."""
    import open3d as o3d

    from lfsynth.core.camera import CameraGrid
    from lfsynth.core.raycast import RayCaster, Surface
    from lfsynth.groundtruth.pose import from_rvec_tvec
    from lfsynth.groundtruth.scan_formats import scaled, write_e57
    from lfsynth.groundtruth.scans import Scan
    from lfsynth.simulation.scanner import station_positions
    from lfsynth.synthesis.scene.transforms import look_at

    rng = np.random.default_rng(0)
    meshes = _stations_room()
    caster = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        caster.add_triangles(
            o3d.core.Tensor(m.vertices.astype(np.float32)),
            o3d.core.Tensor(m.faces.astype(np.uint32)),
        )
    # each station sees about 80% of the surface
    spacing = np.sqrt(_surface_area(meshes) / (points_total / (0.8 * stations)))
    camera = CameraGrid(
        grid=(grid, grid),
        resolution=(size, size),
        baseline_m=(0.005, 0.005),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=1.0,
        world_from_center=look_at(eye=(0.0, 0.0, 0.0), target=(0.0, 1.0, 0.0)),
    )
    positions = station_positions(
        np.array([0.0, 1.0, 0.0]), np.zeros(3), np.array([0.0, 0.0, 1.0]), stations, rng
    )
    scan_from_world = from_rvec_tvec([0.3, -0.2, 0.5], [0.1, -0.2, 0.3])
    scans = []
    for k, origin in enumerate(positions):
        seen = _station_scan(caster, meshes, origin, spacing, rng)
        scan = Scan(seen.points, intensity=seen.intensity, origin=origin, station=f"station {k}")
        scans.append(scan.transformed(scan_from_world))
        print(f"  station {k}: {len(seen.points) / 1e6:.1f}M points", flush=True)
    scan_path = os.path.join(folder, "stations.e57")
    write_e57(scan_path, [scaled(s, 1000.0) for s in scans])
    picks_path, lf_path = picks_and_capture(
        folder, camera, meshes[0], scan_from_world, rng, (0.3, 0.7), "stations"
    )  # picks on the relief
    cv, ch = camera.center_view
    truth_depth = RayCaster([Surface(m, i + 1) for i, m in enumerate(meshes)]).view(
        camera, cv, ch, second_layer=False
    )["depth"]
    return {
        "lf": lf_path,
        "scan": scan_path,
        "picks": picks_path,
        "points": int(sum(len(s.points) for s in scans)),
        "truth_depth": truth_depth,
    }


def stations_benchmark(
    folder: str, points_total: float, stations: int, size: int, grid: int, center_only: bool
) -> None:
    from lfsynth.core.lightfield import LightField
    from lfsynth.groundtruth.register import RegisterSettings, register

    t = time.perf_counter()
    inputs = make_stations(folder, points_total, stations, size, grid)
    print(
        f"inputs: {stations} stations, {inputs['points'] / 1e6:.1f}M points in one E57 (mm), "
        f"{os.path.getsize(inputs['scan']) / 1e9:.2f} GB; "
        f"{grid}x{grid} views of {size}² ({time.perf_counter() - t:.1f} s to make)",
        flush=True,
    )
    out = os.path.join(folder, "stations_gt.h5")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    report = register(
        inputs["lf"],
        [(inputs["scan"], "object")],
        inputs["picks"],
        out,
        RegisterSettings.from_flat(units="mm", coverage="center" if center_only else "all"),
        log=lambda m: print("  " + m, flush=True),
    )
    timings = report["timings_s"]
    registration = timings["total_s"] - timings["groundtruth_s"]
    with LightField(out) as lf:
        cv, ch = lf.camera.center_view
        valid = lf.gt("valid", cv, ch) if not center_only else lf.gt("valid")
        depth = lf.gt("depth", cv, ch) if not center_only else lf.gt("depth")
    true = inputs["truth_depth"]
    rel = np.abs(depth[valid] - true[valid]) / true[valid]
    steps = ", ".join(
        f"{k[:-2]} {v:.1f}" for k, v in timings.items() if k not in ("total_s", "groundtruth_s")
    )
    print(
        f"registration {registration:.1f} s ({steps}); GT of "
        f"{'the centre view' if center_only else f'{grid * grid} views'} "
        f"{timings['groundtruth_s']:.1f} s; "
        f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB (before "
        f"registration {before / 1024:.0f} MB); "
        f"centre view: {100 * valid.mean():.1f}% valid, median relative depth error "
        f"{np.median(rel):.1e}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--triangles", type=float, default=5e6)
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--grid", type=int, default=9)
    parser.add_argument(
        "--cloud-points",
        type=int,
        default=1_000_000,
        help="points of the point-cloud scan for the Poisson run (0: skip)",
    )
    parser.add_argument(
        "--points", type=float, default=2e7, help="scan points of the stations part (default 20 M)"
    )
    parser.add_argument("--stations", type=int, default=5)
    parser.add_argument(
        "--center-only", action="store_true", help="stations part: GT of the centre view only"
    )
    parser.add_argument("--part", choices=["speed", "accuracy", "stations", "all"], default="all")
    args = parser.parse_args()
    if args.part in ("stations", "all"):
        with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as folder:
            stations_benchmark(
                folder, args.points, args.stations, args.size, args.grid, args.center_only
            )
    if args.part in ("accuracy", "all"):
        with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as folder:
            accuracy(folder)
    if args.part not in ("speed", "all"):
        return
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as folder:
        t = time.perf_counter()
        inputs = make_inputs(folder, args.triangles, args.size, args.grid, args.cloud_points)
        print(
            f"inputs: {inputs['triangles'] / 1e6:.2f}M-triangle mesh scan, "
            f"{args.grid}x{args.grid} views of {args.size}² ({time.perf_counter() - t:.1f} s "
            "to make)"
        )
        report = run(inputs, inputs["scan"], os.path.join(folder, "mesh_gt.h5"))
        t = report["timings_s"]
        views = args.grid**2
        print(
            f"mesh scan: registration {t['total_s'] - t['groundtruth_s']:.1f} s (read "
            f"{t['read_s']:.1f}, pose {t['pose_s']:.2f}, hole closing {t['mesh_s']:.1f}); "
            f"GT of {views} views {t['groundtruth_s']:.1f} s = "
            f"{t['groundtruth_s'] / views:.2f} s/view "
            f"({views * args.size**2 / t['groundtruth_s'] / 1e6:.2f} Mpx/s); pose RMS "
            f"{report['pose']['reprojection_rms_px']:.3f} px; "
            f"valid {100 * report['valid_fraction_of_hits']:.1f}% of hit pixels",
            flush=True,
        )
        if inputs["cloud"]:
            report = run(inputs, inputs["cloud"], os.path.join(folder, "cloud_gt.h5"))
            t = report["timings_s"]
            print(
                f"point-cloud scan ({args.cloud_points / 1e6:.1f}M points): registration "
                f"{t['total_s'] - t['groundtruth_s']:.1f} s "
                f"(Poisson meshing {t['mesh_s']:.1f} s), GT {t['groundtruth_s']:.1f} s"
            )
        print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
