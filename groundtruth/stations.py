"""Registration of scanner stations to one another, from any start: the ``align`` step.

Stations come registered (the poses of an E57/PTX export), roughly aligned (scans of one
session) or not at all (separate files, each in its own scanner frame, metres and tens of
degrees apart). Each further station is placed onto those already placed:

1. **The given start is checked**: point-to-plane ICP from it (:func:`.align.align_scan`); a
   station registered by its file is only evaluated there, not moved.
2. **Else global registration**: FPFH features on a voxel grid and RANSAC on their matches
   (Open3D), then ICP from that start.
3. **Gates**: a placement counts when at least ``min_fitness`` of the station's points lie
   within the ICP threshold (3 finest voxels) of the placed stations and their RMS distance is
   at most ``max_rmse_ratio`` of that threshold. A station that passes from no start — after
   every other station has been tried, since it may overlap only a later one — is refused with
   one line naming it and its best overlap.
4. **Multiway refinement** (three stations or more): an Open3D pose graph over every pair of
   stations that overlap, each edge a pairwise ICP, optimised with the first station fixed.

The first scan holds the picks' frame and never moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.align import align_scan
from lfsynth.groundtruth.scans import (
    Scan,
    extent,
    merged,
    point_spacing,
    to_open3d,
    with_station_normals,
)


@dataclass(frozen=True)
class Gates:
    """Acceptance of a station placement.

    Attributes:
        min_fitness: least fraction of the station's points within the ICP threshold of the
            stations placed before it.
        max_rmse_ratio: largest RMS distance of those points, as a fraction of the threshold
            (a wrong placement's distances fill the threshold ball: ≈ 0.6; a right one's are
            the scan noise).
    """

    min_fitness: float = 0.15
    max_rmse_ratio: float = 0.4


@dataclass(frozen=True)
class Placement:
    """How one station was placed: ``reference_from_station`` float64 [4, 4]; ``method``
    ``reference`` | ``file`` | ``icp`` | ``global``; ``fitness``, ``rmse_m`` at the gate."""

    reference_from_station: np.ndarray
    method: str
    fitness: float
    rmse_m: float

    def report(self, scan: Scan) -> dict:
        return {
            "scan": scan.path,
            "station": scan.station,
            "method": self.method,
            "target_from_source": self.reference_from_station.tolist(),
            "fitness": self.fitness,
            "rmse_m": self.rmse_m,
        }


def register_stations(
    scans: list[Scan],
    camera_in_reference: np.ndarray,
    gates: Gates = Gates(),
    *,
    registered_by_file: list[bool] | None = None,
    voxel_m: float | None = None,
    say=None,
) -> list[Placement]:
    """Place every scan in the frame of ``scans[0]``; returns one :class:`Placement` per scan.

    Args:
        scans: opaque point-cloud scans (scan frame of each, m); the first is the reference.
        camera_in_reference: float64 [3], the light-field camera in the reference frame: the
            direction normals face where a scan records no scanner.
        registered_by_file: per scan, True where its file already registers it to the first
            (a station of the same E57/PTX): it is evaluated at that pose and kept when it
            passes the gates.
        voxel_m: finest ICP voxel (default: twice the reference's median point spacing).

    Raises:
        InputError: a scan that cannot be registered to the others (names it and its overlap).
    """
    say = say or (lambda message: None)
    registered_by_file = registered_by_file or [False] * len(scans)
    voxel = voxel_m if voxel_m is not None else 2.0 * point_spacing(scans[0].points)
    with_normals = _OrientedScans(scans, camera_in_reference)
    placements: dict[int, Placement] = {0: Placement(np.eye(4), "reference", 1.0, 0.0)}
    waiting = list(range(1, len(scans)))
    best: dict[int, tuple[float, float]] = {}
    progress = True
    while waiting and progress:
        progress = False
        for i in list(waiting):
            placement, seen = _try_placing(
                i, scans, placements, registered_by_file[i], with_normals, voxel, gates
            )
            if placement is None:
                best[i] = max(best.get(i, (0.0, np.inf)), *seen)
                continue
            placements[i] = placement
            waiting.remove(i)
            progress = True
            say(
                f"placed {scans[i].name} ({placement.method}): overlap {placement.fitness:.2f}, "
                f"RMSE {placement.rmse_m * 1e3:.2f} mm"
            )
    if waiting:
        raise _unregistered(scans, waiting[0], best[waiting[0]], placements, voxel, gates)
    ordered = [placements[i] for i in range(len(scans))]
    movable = [i for i in range(1, len(scans)) if ordered[i].method != "file"]
    if len(scans) >= 3 and movable:
        ordered = _pose_graph([with_normals(j) for j in range(len(scans))], ordered, voxel, gates)
    return ordered


class _OrientedScans:
    """``scans`` with normals, estimated on first use (only where ICP or the pose graph needs
    them): call with a scan's index."""

    def __init__(self, scans: list[Scan], camera_in_reference: np.ndarray):
        self._scans = scans
        self._camera = camera_in_reference
        self._oriented: dict[int, Scan] = {}

    def __call__(self, j: int) -> Scan:
        if j not in self._oriented:
            self._oriented[j] = with_station_normals(self._scans[j], self._camera)
        return self._oriented[j]


def _try_placing(
    i: int,
    scans: list[Scan],
    placements: dict[int, Placement],
    registered_by_file: bool,
    with_normals: _OrientedScans,
    voxel: float,
    gates: Gates,
) -> tuple[Placement | None, list[tuple[float, float]]]:
    """Place ``scans[i]`` onto the stations in ``placements``: at its file's pose where its file
    registers it (positions only), else by :func:`_place`. Returns the placement (None when no
    start passes the gates) and the (fitness, RMSE) of every attempt."""
    # a station its file registers goes where that file's placed stations went
    same_file = [
        j for j in sorted(placements) if registered_by_file and scans[j].path == scans[i].path
    ]
    start = placements[same_file[0]].reference_from_station if same_file else np.eye(4)
    placement, seen = None, []
    if same_file:  # positions only
        placement, overlap = _checked(
            scans[i],
            merged(
                [
                    scans[j].transformed(placements[j].reference_from_station)
                    for j in sorted(placements)
                ]
            ),
            start,
            voxel,
            gates,
        )
        seen.append(overlap)
    if placement is None:
        placed = merged(
            [
                with_normals(j).transformed(placements[j].reference_from_station)
                for j in sorted(placements)
            ]
        )
        placement, overlap = _place(with_normals(i), placed, start, voxel, gates)
        seen.append(overlap)
    return placement, seen


def _unregistered(
    scans: list[Scan],
    i: int,
    best: tuple[float, float],
    placements: dict[int, Placement],
    voxel: float,
    gates: Gates,
) -> InputError:
    """The one-line error for ``scans[i]``, which passed the gates from no start; ``best`` its
    best (fitness, RMSE)."""
    fitness, rmse = best
    others = ", ".join(scans[j].name for j in sorted(placements))
    threshold = 3.0 * voxel
    return InputError(
        scans[i].path,
        f"{scans[i].name} cannot be registered to {others}: at best {fitness:.0%} of its "
        f"points lie within {threshold * 1e3:.1f} mm of them, RMSE {rmse * 1e3:.1f} mm (a "
        f"placement needs {gates.min_fitness:.0%} and at most "
        f"{gates.max_rmse_ratio * threshold * 1e3:.1f} mm); is it a scan of the same objects?",
    )


def _checked(
    scan: Scan, placed: Scan, start: np.ndarray, voxel: float, gates: Gates
) -> tuple[Placement | None, tuple[float, float]]:
    """The placement its file gives ``scan`` (``start``), evaluated against ``placed``
    (reference frame) and gated, or None; and its (fitness, RMSE)."""
    import open3d as o3d

    threshold = 3.0 * voxel
    result = o3d.pipelines.registration.evaluate_registration(
        to_open3d(scan), to_open3d(placed), threshold, start
    )
    fitness, rmse = float(result.fitness), float(result.inlier_rmse)
    return (
        Placement(start, "file", fitness, rmse)
        if _passes(fitness, rmse, threshold, gates)
        else None
    ), (fitness, rmse)


def _place(
    scan: Scan, placed: Scan, start: np.ndarray, voxel: float, gates: Gates
) -> tuple[Placement | None, tuple[float, float]]:
    """A gated placement of ``scan`` onto ``placed`` (reference frame; both with normals) by
    ICP from ``start``, else by global registration, or None; and the best (fitness, RMSE)
    seen."""
    threshold = 3.0 * voxel
    seen = []
    icp = align_scan(scan, placed, init=start, voxel_m=voxel)
    if _passes(icp.fitness, icp.rmse_m, threshold, gates):
        return Placement(icp.target_from_source, "icp", icp.fitness, icp.rmse_m), (
            icp.fitness,
            icp.rmse_m,
        )
    seen.append((icp.fitness, icp.rmse_m))
    refined = align_scan(scan, placed, init=global_alignment(scan, placed, voxel), voxel_m=voxel)
    if _passes(refined.fitness, refined.rmse_m, threshold, gates):
        return Placement(refined.target_from_source, "global", refined.fitness, refined.rmse_m), (
            refined.fitness,
            refined.rmse_m,
        )
    seen.append((refined.fitness, refined.rmse_m))
    return None, max(seen)


def _passes(fitness: float, rmse: float, threshold: float, gates: Gates) -> bool:
    return fitness >= gates.min_fitness and rmse <= gates.max_rmse_ratio * threshold


def global_alignment(source: Scan, target: Scan, voxel_m: float, seed: int = 0) -> np.ndarray:
    """float64 [4, 4] ``target_from_source`` from FPFH feature matches and RANSAC (Open3D), for
    scans with unit normals in unrelated frames. Features are computed on a grid of
    ``feature_voxel = max(5 × voxel_m, extent / 150)`` with radius 5 feature voxels."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    size = max(5.0 * voxel_m, extent(target.points) / 150.0)
    clouds, features = [], []
    for scan in (source, target):
        cloud = to_open3d(scan).voxel_down_sample(size)
        cloud.normalize_normals()
        clouds.append(cloud)
        features.append(
            reg.compute_fpfh_feature(
                cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=5.0 * size, max_nn=100)
            )
        )
    o3d.utility.random.seed(seed)  # RANSAC's samples: the same scans give the same start
    distance = 1.5 * size
    with o3d.utility.VerbosityContextManager(
        o3d.utility.VerbosityLevel.Error
    ):  # "too few correspondences" is the gates' call
        result = reg.registration_ransac_based_on_feature_matching(
            clouds[0],
            clouds[1],
            features[0],
            features[1],
            True,
            distance,
            reg.TransformationEstimationPointToPoint(False),
            3,
            [
                reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
                reg.CorrespondenceCheckerBasedOnDistance(distance),
            ],
            reg.RANSACConvergenceCriteria(100000, 0.999),
        )
    return np.asarray(result.transformation, np.float64)


def _pose_graph(
    scans: list[Scan], placements: list[Placement], voxel: float, gates: Gates
) -> list[Placement]:
    """Multiway refinement: a pose graph over every overlapping pair (pairwise ICP edges),
    optimised with the first scan fixed (stations registered by their file are nodes like the
    rest)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    threshold = 3.0 * voxel
    clouds = [to_open3d(s).voxel_down_sample(voxel) for s in scans]
    graph = reg.PoseGraph()
    for p in placements:
        graph.nodes.append(reg.PoseGraphNode(p.reference_from_station))
    edges = 0
    for i in range(len(scans)):
        for j in range(i + 1, len(scans)):
            j_from_i_start = (
                np.linalg.inv(placements[j].reference_from_station)
                @ placements[i].reference_from_station
            )
            pair = align_scan(scans[i], scans[j], init=j_from_i_start, voxel_m=voxel, levels=1)
            if not _passes(pair.fitness, pair.rmse_m, threshold, gates):
                continue
            information = reg.get_information_matrix_from_point_clouds(
                clouds[i], clouds[j], threshold, pair.target_from_source
            )
            # neighbours in the station order are the odometry; other pairs close loops and may
            # be pruned
            graph.edges.append(
                reg.PoseGraphEdge(i, j, pair.target_from_source, information, uncertain=j != i + 1)
            )
            edges += 1
    if edges < len(scans) - 1:
        return placements  # too few overlaps for a graph: the sequential placements stand
    option = reg.GlobalOptimizationOption(
        max_correspondence_distance=threshold, edge_prune_threshold=0.25, reference_node=0
    )
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        reg.global_optimization(
            graph,
            reg.GlobalOptimizationLevenbergMarquardt(),
            reg.GlobalOptimizationConvergenceCriteria(),
            option,
        )
    reference_from_first = np.linalg.inv(np.asarray(graph.nodes[0].pose))
    refined = []
    for p, node in zip(placements, graph.nodes):
        pose = reference_from_first @ np.asarray(node.pose)
        refined.append(
            Placement(
                pose,
                p.method if p.method == "reference" else p.method + " + pose graph",
                p.fitness,
                p.rmse_m,
            )
        )
    return refined
