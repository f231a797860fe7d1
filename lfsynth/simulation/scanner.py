"""Synthetic scans and picks with known truth, from a rendered lfsynth light field.

The scene's objects are "scanned": their surfaces are resampled uniformly (a scanner's point
spacing, not the render's triangles), moved into a scanner frame by an unknown rigid transform,
given normal-direction noise, outliers and holes, and coloured the way a scanner's texture
camera would see them (the centre view where visible). Picks are true surface points seen in
the centre view with pixel noise. ``truth.json`` holds what registration should recover.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace

import numpy as np

from lfsynth.core.lightfield import LightField
from lfsynth.groundtruth.photometric import sample_bilinear
from lfsynth.groundtruth.picks import write_picks
from lfsynth.groundtruth.pose import from_rvec_tvec
from lfsynth.groundtruth.scan_formats import (
    metres_per_unit,
    scaled,
    write_e57,
    write_pts,
    write_ptx,
)
from lfsynth.groundtruth.scans import Scan, save_scan


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, spacing_m: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Uniform random points on a triangle mesh, about one per ``spacing_m²``.

    Returns float64 [N, 3] points and [N, 3] unit face normals.
    """
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    n = max(int(round(area.sum() / spacing_m**2)), 1)
    tri = rng.choice(len(faces), n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    points = (
        (1 - s)[:, None] * a[tri] + (s * (1 - r2))[:, None] * b[tri] + (s * r2)[:, None] * c[tri]
    )
    normals = cross[tri] / np.maximum(np.linalg.norm(cross[tri], axis=1, keepdims=True), 1e-300)
    return points, normals


def random_rigid(rng: np.random.Generator, max_angle_deg: float, max_shift_m: float) -> np.ndarray:
    """A random 4×4 rigid transform: rotation up to ``max_angle_deg`` about a random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return from_rvec_tvec(
        axis * np.radians(rng.uniform(0.5, 1.0) * max_angle_deg),
        rng.uniform(-max_shift_m, max_shift_m, 3),
    )


def simulate_scans(
    lf_path: str,
    scene,
    out_dir: str,
    *,
    objects: list[str] | None = None,
    transparent: list[str] | None = None,
    spacing_m: float = 1.5e-3,
    noise_m: float = 2e-4,
    outlier_fraction: float = 0.01,
    holes: int = 3,
    hole_radius_m: float = 0.015,
    split: bool = False,
    picks: int = 40,
    pick_noise_px: float = 0.5,
    seed: int = 0,
    stations: int = 0,
    scan_format: str = "ply",
    units: str = "m",
    aligned: bool = True,
    scanner_colors: bool = False,
    intensity_only: bool = False,
) -> dict:
    """Write scans (``scan.ply``, or ``scan_a.ply`` + ``scan_b.ply`` with ``split``; ``glass.ply``
    for ``transparent`` objects), ``picks.csv`` and ``truth.json`` into ``out_dir``.

    Args:
        lf_path: the light field rendered from ``scene`` (its centre view colours the scans).
        scene: the :class:`lfsynth.synthesis.scene.Scene` it was rendered from.
        objects: names of the scanned opaque objects (default: all but the backdrop, floor and
            emitters, and the ``transparent`` ones).
        transparent: names of glass objects scanned separately (two-layer ground truth).
        split: two overlapping scans of the opaque objects, the second moved by a further small
            unknown transform that scan-to-scan ICP must recover.
        stations: > 0: scan the opaque objects from that many scanner stations instead
            (:func:`station_positions`), each keeping the points it sees (:func:`seen_from`)
            with noise along its rays growing with range; the stations' poses are known to the
            file, as a scanner's registered export holds them.
        scan_format: ``ply`` (one file per station, with normals), ``e57`` or ``ptx`` (all
            stations in ``scan.e57`` / ``scan.ptx`` with their scanner positions), ``pts`` (one
            file per station); only ``ply`` without ``stations``.
        units: what the scan files' coordinates are written in (``m``, ``mm``, ``cm``, ``in``;
            the picks stay in metres).
        aligned: False: every station in its own scanner frame (origin at the scanner, a
            random heading about the up direction and up to 2° of tilt), as an unregistered
            export or separate station files hold them; the picks are in the first station's
            frame and ``truth["stations"][k]["scan_from_station"]`` places station ``k``.
        scanner_colors: colours as a scanner's own camera records them (:func:`scanner_colours`:
            another exposure, white balance and tone curve than the light field's), not the
            light field's.
        intensity_only: no colours; an intensity in [0, 1] per point instead
            (:func:`return_intensity`), as a scanner without a camera records; needs an E57,
            PTX or PTS file (PLY holds no intensity).
    Returns the truth document.
    """
    rng = np.random.default_rng(seed)
    transparent = list(transparent or [])
    by_name = {o.name: o for o in scene.objects}
    if objects is None:
        objects = [
            o.name
            for o in scene.objects
            if o.material.material_class not in ("emitter",)
            and o.name not in ("backdrop", "floor")
            and o.name not in transparent
        ]
    for name in objects + transparent:
        if name not in by_name:
            raise ValueError(f"scene {scene.name!r} has no object {name!r}")
    os.makedirs(out_dir, exist_ok=True)
    with LightField(lf_path) as lf:
        camera = lf.camera
        cv, ch = camera.center_view
        image = lf.center.astype(np.float32) / 255.0
        depth = lf.gt("depth", cv, ch)
        labels = lf.gt("labels", cv, ch)
        edges = lf.gt("edges", cv, ch) if "edges" in lf.gt_names() else np.zeros(depth.shape, bool)
    scan_from_world = random_rigid(rng, 30.0, 0.4)
    world_from_center = camera.world_from_camera(cv, ch)
    center_from_scan = np.linalg.inv(world_from_center) @ np.linalg.inv(scan_from_world)

    def sampled(names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        pts, nrm = [], []
        for name in names:
            p, n = sample_surface(
                by_name[name].mesh.vertices, by_name[name].mesh.faces, spacing_m, rng
            )
            pts.append(p)
            nrm.append(n)
        return np.concatenate(pts), np.concatenate(nrm)

    def finished(points: np.ndarray, normals: np.ndarray, role: str, hole_centres: list) -> Scan:
        """Colours as the scanner's texture camera sees them, holes cut, outliers added, in
        the scanner frame."""
        pixels, seen = seen_in_centre(points)
        # the scanner's texture camera: bilinear colour where the centre view sees the point
        sampled_colours = sample_bilinear(
            image, np.nan_to_num(pixels[:, 0]), np.nan_to_num(pixels[:, 1])
        )
        colors = np.where(seen[:, None], sampled_colours, 0.5).astype(np.float32)
        intensity = None
        if intensity_only:
            colors, intensity = None, return_intensity(colors)
        elif scanner_colors:
            colors = scanner_colours(colors)
        keep = np.ones(len(points), bool)
        for centre in hole_centres:
            keep &= np.linalg.norm(points - np.asarray(centre), axis=1) > hole_radius_m
        points, normals = points[keep], normals[keep]
        colors = None if colors is None else colors[keep]
        intensity = None if intensity is None else intensity[keep]
        n_out = int(outlier_fraction * len(points))
        if n_out:
            lo, hi = points.min(axis=0), points.max(axis=0)
            pad = 0.1 * (hi - lo)
            stray = rng.uniform(lo - pad, hi + pad, (n_out, 3))
            stray_n = rng.normal(size=(n_out, 3))
            points = np.concatenate([points, stray])
            normals = np.concatenate(
                [normals, stray_n / np.linalg.norm(stray_n, axis=1, keepdims=True)]
            )
            colors = (
                None
                if colors is None
                else np.concatenate([colors, rng.random((n_out, 3)).astype(np.float32)])
            )
            intensity = (
                None
                if intensity is None
                else np.concatenate([intensity, rng.random(n_out).astype(np.float32)])
            )
        return Scan(points, normals, colors, role=role, intensity=intensity).transformed(
            scan_from_world
        )

    def seen_in_centre(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """float64 [N, 2] centre-view pixels of world points, and bool [N] where the centre
        view sees them (inside the image, at the GT depth there)."""
        pixels, z = camera.project(points, cv, ch)
        x, y = (
            np.round(np.nan_to_num(pixels[:, 0])).astype(int),
            np.round(np.nan_to_num(pixels[:, 1])).astype(int),
        )
        inside = np.isfinite(z) & (x >= 0) & (y >= 0) & (x < camera.width) & (y < camera.height)
        xs, ys = np.where(inside, x, 0), np.where(inside, y, 0)
        return pixels, inside & (np.abs(depth[ys, xs] - z) < max(10 * noise_m, 2e-3))

    def holes_in(points: np.ndarray) -> list:
        """Hole centres on surface points the centre view sees."""
        if holes <= 0:
            return []
        seen = seen_in_centre(points)[1]
        return (
            [points[i].tolist() for i in rng.choice(np.flatnonzero(seen), holes, replace=False)]
            if seen.any()
            else []
        )

    def scan_of(names: list[str], role: str, with_holes: bool) -> tuple[Scan, list]:
        points, normals = sampled(names)
        points = points + normals * rng.normal(0.0, noise_m, (len(points), 1))
        hole_centres = holes_in(points) if with_holes else []
        return finished(points, normals, role, hole_centres), hole_centres

    truth = {
        "center_from_scan": center_from_scan.tolist(),
        "scan_from_world": scan_from_world.tolist(),
        "noise_m": noise_m,
        "spacing_m": spacing_m,
        "outlier_fraction": outlier_fraction,
        "pick_noise_px": pick_noise_px,
        "objects": objects,
        "transparent": transparent,
        "scans": [],
    }
    truth["units"] = units
    truth["hole_radius_m"] = hole_radius_m
    to_units = 1.0 / metres_per_unit(units)
    if intensity_only and scan_format == "ply":
        raise ValueError("intensity-only scans need a format that holds intensity (e57, ptx, pts)")
    truth["colours"] = (
        "intensity" if intensity_only else "scanner" if scanner_colors else "light field"
    )
    if scan_format != "ply" and not stations:
        raise ValueError(
            f"scan format {scan_format!r} needs stations (the scanner positions it records)"
        )
    if stations:
        points, normals = sampled(objects)
        truth["holes_world"] = holes_in(points)
        occluders = [o for o in scene.objects if o.material.material_class != "emitter"]
        positions = station_positions(
            points.mean(axis=0), world_from_center[:3, 3], -world_from_center[:3, 1], stations, rng
        )  # camera y points down
        up = -world_from_center[:3, 1]
        station_from_world = [station_frame(origin, up, rng) for origin in positions]
        if not aligned:  # the picks' frame is the first station's
            scan_from_world = station_from_world[0]
            center_from_scan = np.linalg.inv(world_from_center) @ np.linalg.inv(scan_from_world)
            truth["center_from_scan"], truth["scan_from_world"] = (
                center_from_scan.tolist(),
                scan_from_world.tolist(),
            )
        station_scans, scan_from_station = [], []
        for k, origin in enumerate(positions):
            if k:  # every station samples the surface anew, as a scanner does
                points, normals = sampled(objects)
            seen = seen_from(origin, points, normals, occluders)
            rays = points[seen] - origin
            ranges = np.linalg.norm(rays, axis=1, keepdims=True)
            # range noise along the ray, growing with range (noise_m at 2 m)
            noisy = (
                points[seen]
                + rays
                / ranges
                * rng.normal(0.0, 1.0, (int(seen.sum()), 1))
                * noise_m
                * ranges
                / 2.0
            )
            scan = finished(noisy, normals[seen], "object", truth["holes_world"])
            scan = replace(
                scan,
                origin=scan_from_world[:3, :3] @ origin + scan_from_world[:3, 3],
                station=f"station {k}",
            )
            placed = (
                np.eye(4) if aligned else scan_from_world @ np.linalg.inv(station_from_world[k])
            )
            station_scans.append(scan.transformed(np.linalg.inv(placed)))
            scan_from_station.append(placed)
        truth["stations"] = [
            {"origin_world": o.tolist(), "points": len(sc.points), "scan_from_station": t.tolist()}
            for o, sc, t in zip(positions, station_scans, scan_from_station)
        ]
        truth["aligned"] = aligned
        truth["scans"] = write_stations(out_dir, station_scans, scan_format, units)
    else:
        scan, truth["holes_world"] = scan_of(objects, "object", True)
        if split:
            # two overlapping halves along the scan's main axis, the second moved a little
            axis = np.linalg.svd(scan.points - scan.points.mean(axis=0), full_matrices=False)[2][0]
            s = (scan.points - scan.points.mean(axis=0)) @ axis
            overlap = 0.15 * (s.max() - s.min())
            first, second = scan.select(s < overlap), scan.select(s > -overlap)
            a_from_b = random_rigid(rng, 1.0, 0.004)
            save_scan(scaled(first, to_units), os.path.join(out_dir, "scan_a.ply"))
            save_scan(
                scaled(second.transformed(np.linalg.inv(a_from_b)), to_units),
                os.path.join(out_dir, "scan_b.ply"),
            )
            truth["scans"] = [
                {"path": "scan_a.ply", "role": "object"},
                {"path": "scan_b.ply", "role": "object", "scan_a_from_this": a_from_b.tolist()},
            ]
        else:
            save_scan(scaled(scan, to_units), os.path.join(out_dir, "scan.ply"))
            truth["scans"] = [{"path": "scan.ply", "role": "object"}]
    if transparent:
        glass, _ = scan_of(transparent, "transparent", False)
        save_scan(scaled(glass, to_units), os.path.join(out_dir, "glass.ply"))
        truth["scans"].append({"path": "glass.ply", "role": "transparent"})
    # picks: true points of the scanned opaque objects seen in the centre view, away from edges
    label_of = {o.name: o.label for o in scene.objects}
    wanted = np.isin(labels, [label_of[n] for n in objects]) & np.isfinite(depth) & ~edges
    ys, xs = np.nonzero(wanted)
    chosen = rng.choice(len(ys), min(picks, len(ys)), replace=False)
    pixels = np.stack([xs[chosen], ys[chosen]], axis=1).astype(np.float64)
    world = camera.back_project(pixels, depth[ys[chosen], xs[chosen]], cv, ch)
    points = world @ scan_from_world[:3, :3].T + scan_from_world[:3, 3]
    noisy = pixels + rng.normal(0.0, pick_noise_px, pixels.shape)
    write_picks(os.path.join(out_dir, "picks.csv"), noisy, points)
    truth["picks"] = {"count": int(len(chosen)), "true_pixels": pixels.tolist()}
    with open(os.path.join(out_dir, "truth.json"), "w") as fh:
        json.dump(truth, fh, indent=1)
    return truth


#: The simulated scanner camera: exposure, white balance (R, G, B gains) and tone-curve gamma.
SCANNER_CAMERA = {"exposure": 1.5, "white_balance": (0.8, 1.0, 1.3), "gamma": 1.0 / 1.6}


def scanner_colours(srgb: np.ndarray) -> np.ndarray:
    """float32 [N, 3] colours a scanner's own camera records of surface points the light field
    shows as ``srgb`` [N, 3] in [0, 1]: linear light times :data:`SCANNER_CAMERA`'s exposure and
    white balance, clipped, under its power-law tone curve instead of sRGB."""
    from lfsynth.core.color import linear_from_srgb

    linear = linear_from_srgb(np.asarray(srgb, np.float32))
    cam = SCANNER_CAMERA
    return (
        np.clip(linear * cam["exposure"] * np.asarray(cam["white_balance"], np.float32), 0.0, 1.0)
        ** cam["gamma"]
    ).astype(np.float32)


def return_intensity(srgb: np.ndarray) -> np.ndarray:
    """float32 [N] return intensity in [0, 1] of surface points the light field shows as
    ``srgb`` [N, 3]: a laser's return follows the surface's reflectance at its own wavelength,
    modelled as the linear luminance, compressed (``0.1 + 0.8 · Y^0.7``)."""
    from lfsynth.core.color import linear_from_srgb

    luminance = linear_from_srgb(np.asarray(srgb, np.float32)) @ np.array(
        [0.2126, 0.7152, 0.0722], np.float32
    )
    return (0.1 + 0.8 * np.clip(luminance, 0.0, 1.0) ** 0.7).astype(np.float32)


def station_positions(
    centre: np.ndarray,
    camera_position: np.ndarray,
    up: np.ndarray,
    count: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """float64 [count, 3] scanner positions (world, m) around ``centre``: 2–5 m from it and
    0–0.5 m above it (``up``: the scene's up direction). The first is within 20° of the
    light-field camera's direction; the others alternate right and left of it, each 20–35°
    beyond the last on its side (up to 90° for five stations), so that each sees its own side
    of the objects and none stands behind the scene's backdrop."""
    up = np.asarray(up, np.float64) / np.linalg.norm(up)
    toward = np.asarray(camera_position, np.float64) - centre
    toward -= up * (toward @ up)
    toward /= max(np.linalg.norm(toward), 1e-12)
    side = np.cross(up, toward)
    first = math.radians(rng.uniform(-20, 20))
    reached = {1: first, -1: first}
    positions = []
    for k in range(count):
        if k == 0:
            azimuth = first
        else:
            sign = 1 if k % 2 else -1
            reached[sign] += sign * math.radians(rng.uniform(20, 35))
            azimuth = reached[sign]
        direction = math.cos(azimuth) * toward + math.sin(azimuth) * side
        positions.append(centre + rng.uniform(2.0, 5.0) * direction + rng.uniform(0.0, 0.5) * up)
    return np.array(positions)


def station_frame(
    origin: np.ndarray, up: np.ndarray, rng: np.random.Generator, max_tilt_deg: float = 2.0
) -> np.ndarray:
    """float64 [4, 4] ``station_from_world`` of a levelled scanner at ``origin`` (world, m): its
    z axis within ``max_tilt_deg`` of ``up``, a random heading about it, its origin at the
    scanner."""
    up = np.asarray(up, np.float64) / np.linalg.norm(up)
    x = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    world_from_level = np.eye(4)
    world_from_level[:3, :3] = np.stack([x, np.cross(up, x), up], axis=1)
    heading = from_rvec_tvec(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]), np.zeros(3))
    world_from_station = world_from_level @ heading @ random_rigid(rng, max_tilt_deg, 0.0)
    world_from_station[:3, 3] = origin
    return np.linalg.inv(world_from_station)


def seen_from(
    origin: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    occluders,
    max_incidence_deg: float = 80.0,
) -> np.ndarray:
    """bool [N]: the surface points (world, with outward unit normals) a scanner at ``origin``
    records: nothing of ``occluders`` (scene objects) in between (Open3D ray casting), and the
    ray no more grazing than ``max_incidence_deg`` to the surface (no return beyond)."""
    import open3d as o3d

    caster = o3d.t.geometry.RaycastingScene()
    for obj in occluders:
        caster.add_triangles(
            o3d.core.Tensor(np.asarray(obj.mesh.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(obj.mesh.faces, np.uint32)),
        )
    rays = points - origin
    ranges = np.linalg.norm(rays, axis=1)
    directions = rays / ranges[:, None]
    hits = caster.cast_rays(
        o3d.core.Tensor(
            np.hstack([np.broadcast_to(origin, points.shape), directions]).astype(np.float32)
        )
    )["t_hit"].numpy()
    facing = np.einsum("ij,ij->i", -directions, normals) > math.cos(math.radians(max_incidence_deg))
    return facing & (hits >= ranges - 2e-3)


def write_stations(out_dir: str, scans: list[Scan], scan_format: str, units: str) -> list[dict]:
    """Write station scans (scanner frame, m) in ``scan_format`` and ``units``; returns the
    ``scans`` entries of the truth document."""
    factor = 1.0 / metres_per_unit(units)
    written = [scaled(scan, factor) for scan in scans]
    if scan_format in ("e57", "ptx"):
        name = f"scan.{scan_format}"
        bare = [replace(scan, normals=None) for scan in written]  # scanners export no normals
        (write_e57 if scan_format == "e57" else write_ptx)(os.path.join(out_dir, name), bare)
        return [{"path": name, "role": "object", "stations": len(scans)}]
    if scan_format not in ("ply", "pts"):
        raise ValueError(f"unknown scan format {scan_format!r} (ply, e57, ptx, pts)")
    entries = []
    for k, scan in enumerate(written):
        name = f"scan_{k}.{scan_format}"
        save_scan(scan, os.path.join(out_dir, name)) if scan_format == "ply" else write_pts(
            os.path.join(out_dir, name), scan
        )
        entries.append({"path": name, "role": "object"})
    return entries
