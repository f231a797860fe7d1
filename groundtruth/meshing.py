"""Meshes for the ray caster from scans: Poisson surfaces of point clouds, closed mesh holes.

Triangles that Poisson invents where no scan point lies are *gaps*. Gap regions that reach the
trimmed boundary extrapolate an open surface past its edge (the closing "balloon") and are
removed, so they never occlude other objects; enclosed gap regions bridge holes of the scan and
are kept and marked ``filled`` for the validity mask. Holes of mesh scans are closed by new
triangles marked the same way.

A cloud seen from a light-field camera is meshed in octaves of distance from it
(:func:`distance_bands`), each octave in its own octree whose cell doubles with the distance:
the same relative depth resolution as the nearest surfaces, far walls at a quarter of the cost.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.scans import (
    QUICK_TREE,
    Scan,
    point_spacing,
    thinned_with_groups,
    with_normals,
)
from lfsynth.groundtruth.scans import extent as scan_extent

#: The bounding cube of Open3D's Poisson solve, as a multiple of the points' largest side
#: (Open3D's default).
POISSON_SCALE = 1.1
#: Clouds of more points are averaged to the octree's cells before the solve
#: (:func:`_averaged_to_cells`).
AVERAGED_ABOVE = 1_000_000
#: Solves this deep (tens of seconds) run on every core by default (:func:`_poisson`).
THREADED_DEPTH = 9


def mesh_from_points(
    scan: Scan,
    depth: int | None = None,
    fill_distance: float | None = None,
    trim_factor: float = 30.0,
    toward: np.ndarray | None = None,
    threads: int | None = None,
    viewpoint: np.ndarray | None = None,
) -> Scan:
    """Screened Poisson surface of a point-cloud scan (Open3D), with hole fills marked.

    Args:
        depth: octree depth (resolution ≈ scan extent / 2**depth); default: the depth whose
            cell is about twice the median point spacing, however deep that is (crop the scan
            to the views first: :mod:`.crop`), at least 5.
        fill_distance: a triangle whose centroid lies farther than this (m) from every scan point
            is a gap (default: the 99th percentile of the nearest-neighbour spacing, at least
            half the mean Poisson edge length). It is also how far a surface may extend past the
            last points of an open edge.
        trim_factor: triangles farther than ``trim_factor × fill_distance`` from every point are
            removed, and so are the gap regions they open: there Poisson extrapolates (closing
            open surfaces into balloons that would occlude other objects) rather than bridging a
            hole. Holes up to about this size stay bridged and marked.
        toward: orient estimated normals toward this point (scan frame).
        threads: of the Poisson solve (:func:`_poisson`).
        viewpoint: float64 [3], the light-field camera in the scan frame. With the default
            ``depth``, the points are then meshed in octaves of distance from it, the cell
            doubling with each (:func:`distance_bands`): relative depth resolution everywhere
            at least that of the nearest surfaces, at a fraction of the solve.

    Returns a mesh scan whose vertex colours are those of the nearest scan point and whose
    vertex ``sigma`` (when the points have one) is that of the surface there
    (:func:`_surface_sigma`).
    """
    if scan.is_mesh:
        return scan
    scan = with_normals(scan, toward=toward)
    bands = [(None, 1.0)]  # one octree over every point
    if depth is None:
        depth = poisson_depth(scan.points)
        if viewpoint is not None:
            # of the one octree, now the nearest band's
            cell = POISSON_SCALE * _largest_side(scan.points) / 2**depth
            bands = distance_bands(scan.points, viewpoint, cell)
    # the cell of the surface sigma (as the depth's doc has it)
    nominal = scan_extent(scan.points) / 2**depth
    parts = []
    for index, growth in bands:
        part = scan if len(bands) == 1 else scan.select(index)
        side = _largest_side(part.points)
        if len(bands) == 1:
            band_depth, cube = depth, POISSON_SCALE * side
        else:
            # the band's cell exactly growth × the nearest band's: the depth that reaches it, the
            # cube that makes it exact
            band_depth = max(int(np.ceil(np.log2(POISSON_SCALE * side / (growth * cell)))), 1)
            cube = growth * cell * 2**band_depth
        parts.append(
            _solved(part, band_depth, cube, growth * nominal, fill_distance, trim_factor, threads)
        )
    return parts[0] if len(parts) == 1 else _joined_bands(parts, scan)


def _joined_bands(parts: list[Scan], scan: Scan) -> Scan:
    """One mesh of the distance bands' meshes ``parts`` (vertices in order, faces offset), with
    the path and role of ``scan``."""
    offsets = np.cumsum([0] + [len(p.points) for p in parts[:-1]])

    def joined(name: str):
        if getattr(parts[0], name) is None:
            return None
        return np.concatenate([getattr(p, name) for p in parts])

    return Scan(
        joined("points"),
        None,
        joined("colors"),
        np.concatenate([p.faces + o for p, o in zip(parts, offsets)]),
        joined("filled"),
        scan.path,
        scan.role,
        sigma=joined("sigma"),
    )


#: Distance bands of fewer points join the band before them (:func:`distance_bands`).
BAND_POINTS = 20_000
#: Each band takes in this many of its cells beyond its ends, so neighbouring bands' surfaces
#: overlap rather than leave a crack (:func:`distance_bands`).
BAND_OVERLAP_CELLS = 4.0


def distance_bands(
    points: np.ndarray, viewpoint: np.ndarray, cell: float
) -> list[tuple[np.ndarray, float]]:
    """The points (float64 [N, 3], m) in octaves of distance from ``viewpoint`` (float64 [3]):
    ``[(indices int64 [K], growth)]``, band ``k`` the distances ``[d0·2**k, d0·2**(k+1))`` from
    the nearest (``d0`` the 0.5th percentile of the distances) and ``growth = 2**k`` its cell
    over ``cell`` (m), the nearest band's. A depth error is judged relative to the depth, so
    a surface twice as far needs a cell twice as large for the same relative resolution;
    the solve's cost goes as the surface area over the cell squared. Each band takes in
    :data:`BAND_OVERLAP_CELLS` of its own cells beyond its ends; a band of fewer than
    :data:`BAND_POINTS` points joins the band before it."""
    dist = np.linalg.norm(points - np.asarray(viewpoint, np.float64), axis=1)
    d0 = max(float(np.percentile(dist, 0.5)), 1e-9)
    octave = np.floor(np.log2(np.maximum(dist / d0, 1.0))).astype(np.int64)
    counts = np.bincount(octave)
    ends, k = [], 0  # [first octave, last octave] of each band
    while k < len(counts):
        last = k
        while last + 1 < len(counts) and counts[k : last + 1].sum() < BAND_POINTS:
            last += 1
        if ends and counts[k : last + 1].sum() < BAND_POINTS:
            ends[-1][1] = last
        else:
            ends.append([k, last])
        k = last + 1
    bands = []
    for first, last in ends:
        growth = 2.0**first
        margin = BAND_OVERLAP_CELLS * growth * cell
        lo = 0.0 if first == 0 else d0 * 2.0**first - margin
        hi = np.inf if last == len(counts) - 1 else d0 * 2.0 ** (last + 1) + margin
        bands.append((np.flatnonzero((dist >= lo) & (dist < hi)), growth))
    return bands


def _solved(
    scan: Scan,
    depth: int,
    cube: float,
    sigma_cell: float,
    fill_distance: float | None,
    trim_factor: float,
    threads: int | None,
) -> Scan:
    """The trimmed Poisson mesh of one octree (:func:`mesh_from_points`, whose arguments these
    are; each band of distance its own, its gaps measured against its own points): ``depth``
    in a cube of side ``cube`` (m) about the points' bounding box; ``sigma_cell`` (m) the cell
    of :func:`_surface_sigma`."""
    from scipy.spatial import cKDTree

    solved = _averaged_to_cells(scan, cube / 2**depth)
    vertices, faces = _poisson(
        solved.points,
        solved.normals,
        depth,
        scale=cube / _largest_side(solved.points),
        threads=threads,
    )
    if len(faces) == 0:
        raise InputError(scan.path, "Poisson meshing produced no surface")
    # Poisson closes the surface far beyond the data: drop triangles far from every point, mark
    # those not backed by points as filled.
    tree = cKDTree(scan.points, **QUICK_TREE)
    if fill_distance is None:
        probe = scan.points[
            np.random.default_rng(0).choice(
                len(scan.points), min(20000, len(scan.points)), replace=False
            )
        ]
        gaps = tree.query(probe, k=2)[0][:, 1]
        edge = np.linalg.norm(vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1).mean()
        fill_distance = max(float(np.percentile(gaps, 99)), 0.5 * float(edge))
    limit = fill_distance
    centroid_dist, _ = tree.query(vertices[faces].mean(axis=1), workers=-1)
    near = centroid_dist <= trim_factor * limit
    faces, centroid_dist = faces[near], centroid_dist[near]
    gap = centroid_dist > limit
    # gap regions: one that reaches the trimmed boundary extends an open surface past its edge
    # (a balloon) and is dropped; an enclosed one bridges a hole and is marked filled, unless
    # it is a pinhole of the random sampling (smaller than a disc of 3 fill distances)
    component, is_open = _gap_regions(faces, gap, len(vertices))
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    region_area = np.bincount(component[gap], weights=area[gap], minlength=len(is_open))
    pinhole = region_area < np.pi * (3.0 * limit) ** 2
    keep = ~gap | ~is_open[component]
    filled = gap & ~pinhole[component]
    faces, filled = faces[keep], filled[keep]
    used = np.unique(faces)
    remap = np.full(len(vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    vertices = vertices[used]
    faces = remap[faces]
    colors = sigma = None
    if (
        solved.colors is not None or solved.sigma is not None
    ):  # from the points Poisson solved: fewer, the same statistics
        k = min(8, len(solved.points)) if solved.sigma is not None else 1
        dist, near = (tree if solved is scan else cKDTree(solved.points, **QUICK_TREE)).query(
            vertices, k=k, workers=-1
        )
        dist, near = dist.reshape(len(vertices), -1), near.reshape(len(vertices), -1)
        if solved.colors is not None:
            colors = solved.colors[near[:, 0]]
        if solved.sigma is not None:
            sigma = _surface_sigma(solved.sigma, dist, near, cell=sigma_cell)
    return Scan(vertices, None, colors, faces, filled, scan.path, scan.role, sigma=sigma)


def _largest_side(points: np.ndarray) -> float:
    """The largest side (m) of the bounding box of the points (float64 [N, 3])."""
    return float(np.max(points.max(axis=0) - points.min(axis=0)))


def _averaged_to_cells(scan: Scan, cell: float, above: int | None = None) -> Scan:
    """The point cloud averaged on voxels of the octree's finest ``cell`` (m) where it has more
    than ``above`` points (default :data:`AVERAGED_ABOVE`), more than three to a cell, else as
    it is (averaging can move a surface's edge by up to half a cell, which a small cloud need
    not pay for). Poisson fits about one cell's points anyway (measured on a 5.7 M-point room
    scan at depth 10: the surface moved 34 µm median, 0.2 mm at the 99th percentile, against
    0.2 mm scan noise; the solve went from 78 s to 52 s), and the vertex colours and sigmas
    look up fewer points. The trimming of :func:`mesh_from_points` still measures against
    every scan point, so the surface ends where the scan does. An averaged point's ``sigma`` is
    that of the mean of its ``m`` points, their RMS sigma over √m, so the surface sigma
    (:func:`_surface_sigma`) still counts every scan point."""
    if len(scan.points) <= (AVERAGED_ABOVE if above is None else above):
        return scan
    averaged, group = thinned_with_groups(scan, cell)
    if 3 * len(averaged.points) > len(scan.points):
        return scan
    if scan.sigma is not None:
        count = np.bincount(group, minlength=len(averaged.points))
        mean_sq = (
            np.bincount(
                group, weights=scan.sigma.astype(np.float64) ** 2, minlength=len(averaged.points)
            )
            / count
        )
        averaged = replace(averaged, sigma=np.sqrt(mean_sq / count).astype(np.float32))
    return averaged


def _poisson(
    points: np.ndarray,
    normals: np.ndarray,
    depth: int,
    scale: float = POISSON_SCALE,
    threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Screened Poisson surface (Open3D) of points and unit normals (float64 [N, 3]) at octree
    ``depth`` in a cube ``scale`` × the points' largest side: (vertices float64 [V, 3], faces
    int64 [F, 3]).

    ``threads``: of the solve; default one per core this process may use at depth
    :data:`THREADED_DEPTH` or deeper or for more than :data:`AVERAGED_ABOVE` points, else one.
    Only one thread gives the same bits on every run: more sum in another order. Measured on a
    room scan at depth 10 (1.3 M points): the same vertices and triangles, within 0.3 µm of the
    one-thread surface, in 25 s on two threads against 39 s on one. Small solves take seconds
    and moved more (a test's glass pane, depth 6: its layer-1 depth error went from under 1e-3
    to 1.1e-3), so they keep one thread."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(normals)
    threads = threads or (
        len(os.sched_getaffinity(0))
        if depth >= THREADED_DEPTH or len(points) > AVERAGED_ABOVE
        else 1
    )
    mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
        cloud, depth=depth, scale=scale, linear_fit=False, n_threads=threads
    )
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.triangles, np.int64)


def poisson_depth(points: np.ndarray) -> int:
    """The octree depth whose cell is about twice the median point spacing of ``points``
    (float64 [N, 3], m) over their extent — no upper cap, so the mesh follows the scan — and
    at least 5."""
    return max(int(np.floor(np.log2(scan_extent(points) / (2.0 * point_spacing(points))))), 5)


def _surface_sigma(
    point_sigma: np.ndarray, dist: np.ndarray, near: np.ndarray, cell: float
) -> np.ndarray:
    """float32 [V] 1-sigma (m) of the Poisson surface at each vertex along its normal, from the
    distances and indices [V, k] of its ``k`` nearest scan points: their RMS sigma over ``√n``,
    ``n`` the points within one octree ``cell`` (the surface is a local least-squares fit to
    about those), estimated from the surface density the ``k``-th neighbour gives:
    ``n = k (cell / d_k)²``, at least 1."""
    k = dist.shape[1]
    count = np.maximum(k * (cell / np.maximum(dist[:, -1], 1e-12)) ** 2, 1.0)
    mean_sq = np.mean(point_sigma[near].astype(np.float64) ** 2, axis=1)
    return np.sqrt(mean_sq / count).astype(np.float32)


def _gap_regions(
    faces: np.ndarray, gap: np.ndarray, n_vertices: int
) -> tuple[np.ndarray, np.ndarray]:
    """Connected regions of gap triangles (sharing edges): int64 [F] region of each triangle
    and bool [R] whether the region touches the mesh boundary (an edge of one triangle only)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges = np.sort(
        np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1), axis=2
    )
    key = (edges[..., 0] * np.int64(n_vertices) + edges[..., 1]).ravel()
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    on_boundary = (counts[inverse] == 1).reshape(-1, 3).any(axis=1)
    order = np.argsort(key, kind="stable")
    tri = np.repeat(np.arange(len(faces)), 3)[order]
    same = key[order][1:] == key[order][:-1]
    a, b = tri[:-1][same], tri[1:][same]
    both = gap[a] & gap[b]
    graph = coo_matrix((np.ones(both.sum()), (a[both], b[both])), shape=(len(faces), len(faces)))
    _, component = connected_components(graph, directed=False)
    is_open = np.zeros(component.max() + 1, bool)
    np.logical_or.at(is_open, component[gap], on_boundary[gap])
    return component, is_open


def fill_holes(scan: Scan, max_hole_m: float = 1e6) -> Scan:
    """A mesh scan with its holes (boundary loops whose bounding sphere is up to ``max_hole_m``
    across) closed by new triangles, marked ``filled`` (Open3D's hole filling appends them after
    the originals)."""
    import open3d as o3d

    if not scan.is_mesh:
        raise ValueError("fill_holes() needs a mesh scan")
    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(scan.points)
    mesh.triangle.indices = o3d.core.Tensor(scan.faces)
    closed = mesh.fill_holes(
        hole_size=max_hole_m / 2.0
    )  # VTK's hole size is the bounding sphere's radius
    faces = closed.triangle.indices.numpy().astype(np.int64)
    points = closed.vertex.positions.numpy().astype(np.float64)
    if len(points) != len(scan.points) or not np.array_equal(faces[: len(scan.faces)], scan.faces):
        raise RuntimeError("hole filling changed the original triangles")
    filled = np.concatenate(
        [
            scan.filled if scan.filled is not None else np.zeros(len(scan.faces), bool),
            np.ones(len(faces) - len(scan.faces), bool),
        ]
    )
    return replace(scan, faces=faces, filled=filled, normals=None)
