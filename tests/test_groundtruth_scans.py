"""Scans for registration: point-cloud and mesh formats round trip, outlier removal, noise
estimation, Poisson meshing and hole filling, on synthetic clouds and meshes."""

from __future__ import annotations

import numpy as np
import pytest

from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.meshing import fill_holes, mesh_from_points
from lfsynth.synthesis.scene import shapes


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
    mesh = shapes.box((0.1, 0.2, 0.3)).mesh
    path = scanlib.save_scan(
        scanlib.Scan(mesh.vertices, faces=mesh.faces), tmp_path / f"box{suffix}"
    )
    back = scanlib.load_scan(path)
    assert back.is_mesh and len(back.faces) == len(mesh.faces)

    def area(s):
        edges = np.cross(
            s.points[s.faces[:, 1]] - s.points[s.faces[:, 0]],
            s.points[s.faces[:, 2]] - s.points[s.faces[:, 0]],
        )
        return 0.5 * np.linalg.norm(edges, axis=1).sum()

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
