"""Poisson meshing in octaves of distance from the light-field camera: an analytic floor.

A room scan's far walls need no finer cells than the same relative resolution the nearest
surfaces get; meshing each octave of distance with its own octree (the cell doubling) must
still give one crack-free surface where the bands meet, on the true plane.
"""

from __future__ import annotations

import numpy as np

from lfsynth.core.mesh import TriMesh
from lfsynth.core.raycast import RayCaster, Surface
from lfsynth.groundtruth.meshing import (
    BAND_OVERLAP_CELLS,
    BAND_POINTS,
    distance_bands,
    mesh_from_points,
)
from lfsynth.groundtruth.scans import Scan

FLOOR_Y = -0.5  # the floor plane y = -0.5 m below a viewpoint at the origin


def _floor(rng: np.random.Generator, n: int = 120_000, noise_m: float = 3e-4) -> Scan:
    """A 2 m wide floor from 0.8 to 4 m ahead of the origin (+z), points uniform on it with
    normal noise ``noise_m``, normals up (towards the viewpoint's side)."""
    x, z = rng.uniform(-1.0, 1.0, n), rng.uniform(0.8, 4.0, n)
    points = np.c_[x, FLOOR_Y + rng.normal(0.0, noise_m, n), z]
    return Scan(points, np.tile([0.0, 1.0, 0.0], (n, 1)), sigma=np.full(n, noise_m, np.float32))


def test_bands_are_octaves_of_distance_that_overlap_and_absorb_sparse_ones():
    rng = np.random.default_rng(0)
    points = _floor(rng).points
    cell = 0.01
    bands = distance_bands(points, np.zeros(3), cell)
    dist = np.linalg.norm(points, axis=1)
    d0 = np.percentile(dist, 0.5)
    assert [growth for _, growth in bands] == [
        1.0,
        2.0,
    ]  # the few points past 4·d0 join the second band
    near, far = (dist[index] for index, _ in bands)
    assert near.min() == dist.min() and far.max() == dist.max()
    # each band reaches its own cells past the boundary at 2·d0, so the two overlap
    assert (
        near.max() > 2 * d0 + 0.9 * BAND_OVERLAP_CELLS * cell
        and far.min() < 2 * d0 - 0.9 * BAND_OVERLAP_CELLS * 2 * cell
    )
    assert np.array_equal(np.union1d(*(index for index, _ in bands)), np.arange(len(points)))
    # a handful of strays far out make no band of their own
    strays = np.c_[rng.uniform(-1, 1, (BAND_POINTS // 10, 2)), np.full(BAND_POINTS // 10, 30.0)]
    with_strays = distance_bands(np.concatenate([points, strays]), np.zeros(3), cell)
    assert [growth for _, growth in with_strays] == [1.0, 2.0] and np.isin(
        np.arange(len(points), len(points) + len(strays)), with_strays[-1][0]
    ).all()


def test_a_floor_meshed_in_bands_is_one_surface_on_the_plane_with_coarser_far_cells():
    rng = np.random.default_rng(1)
    scan = _floor(rng)
    banded = mesh_from_points(scan, viewpoint=np.zeros(3))
    single = mesh_from_points(scan)
    d0 = np.percentile(np.linalg.norm(scan.points, axis=1), 0.5)

    def edges_at(mesh, lo, hi):
        centroid = mesh.points[mesh.faces].mean(axis=1)
        d = np.linalg.norm(centroid, axis=1)
        pick = (d > lo * d0) & (d < hi * d0)
        return np.median(
            np.linalg.norm(
                mesh.points[mesh.faces[pick, 0]] - mesh.points[mesh.faces[pick, 1]], axis=1
            )
        )

    near_edge, far_edge = edges_at(banded, 1.1, 1.7), edges_at(banded, 2.4, 3.6)
    assert 1.6 < far_edge / near_edge < 2.5  # the far octave's cell is twice the near one's
    assert (
        abs(edges_at(single, 2.4, 3.6) / near_edge - 1) < 0.25
    )  # one octree: the same cell everywhere
    assert len(banded.faces) < 0.7 * len(single.faces)

    # rays from the viewpoint to the floor between 1.05 and 3.6 m, densest across the band boundary
    x, z = np.meshgrid(
        np.linspace(-0.8, 0.8, 60),
        np.r_[np.linspace(1.05, 3.6, 120), 2 * d0 + np.linspace(-0.05, 0.05, 60)],
    )
    target = np.c_[x.ravel(), np.full(x.size, FLOOR_Y), z.ravel()]
    true_t = np.linalg.norm(target, axis=1)
    hits = RayCaster([Surface(TriMesh(banded.points, banded.faces), 1)]).cast(
        np.zeros(3), target / true_t[:, None], normals=False
    )
    assert np.all(np.isfinite(hits.t))  # no crack where the bands meet, no balloon in front
    relative = np.abs(hits.t - true_t) / true_t
    assert np.median(relative) < 1e-4 and relative.max() < 1e-3
