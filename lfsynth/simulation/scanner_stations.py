"""Scanner stations of the simulated scans: where they stand, how they are levelled, what each
sees (Open3D ray casting) and how their scans are written (PLY, E57, PTX, PTS)."""

from __future__ import annotations

import math
import os
from dataclasses import replace
from enum import StrEnum

import numpy as np

from lfsynth.groundtruth.pose import from_rvec_tvec
from lfsynth.groundtruth.scan_formats import (
    metres_per_unit,
    scaled,
    write_e57,
    write_pts,
    write_ptx,
)
from lfsynth.groundtruth.scans import Scan, save_scan


def random_rigid(rng: np.random.Generator, max_angle_deg: float, max_shift_m: float) -> np.ndarray:
    """A random 4×4 rigid transform: rotation up to ``max_angle_deg`` about a random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return from_rvec_tvec(
        axis * np.radians(rng.uniform(0.5, 1.0) * max_angle_deg),
        rng.uniform(-max_shift_m, max_shift_m, 3),
    )


class ScanFormat(StrEnum):
    """The scan files the simulator writes: PLY (with normals), E57 and PTX (all stations in one
    file, with their scanner positions), PTS (one file per station)."""

    PLY = "ply"
    E57 = "e57"
    PTX = "ptx"
    PTS = "pts"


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
    if scan_format in (ScanFormat.E57, ScanFormat.PTX):
        name = f"scan.{scan_format}"
        bare = [replace(scan, normals=None) for scan in written]  # scanners export no normals
        write = write_e57 if scan_format == ScanFormat.E57 else write_ptx
        write(os.path.join(out_dir, name), bare)
        return [{"path": name, "role": "object", "stations": len(scans)}]
    if scan_format not in (ScanFormat.PLY, ScanFormat.PTS):
        raise ValueError(f"unknown scan format {scan_format!r} (ply, e57, ptx, pts)")
    entries = []
    for k, scan in enumerate(written):
        name = f"scan_{k}.{scan_format}"
        if scan_format == ScanFormat.PLY:
            save_scan(scan, os.path.join(out_dir, name))
        else:
            write_pts(os.path.join(out_dir, name), scan)
        entries.append({"path": name, "role": "object"})
    return entries
