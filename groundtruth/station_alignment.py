"""Step 3 of :mod:`.register`: every further opaque scan placed onto the first, computed on
thinned copies without outliers (:mod:`.stations`) and applied to the scans.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.register_settings import RegisterSettings
from lfsynth.groundtruth.stations import Gates, register_stations

#: About how many points of each station the station registration keeps
#: (:func:`registration_voxel`).
REGISTRATION_POINTS = 300_000
#: Points of a station registration averages into each point it keeps, at most: a random share
#: of a denser station goes in (the averages only steady the fit; sorting every point into its
#: voxel cost seconds a station).
REGISTRATION_SHARE = 4


def align_stations(
    scans: list[scanlib.Scan], camera_in_scan: np.ndarray, settings: RegisterSettings, say
) -> tuple[list[scanlib.Scan], list[dict]]:
    """The scans with every further opaque one placed in the first scan's frame, and one report
    per placed scan. The placements (:func:`.stations.register_stations`; ``camera_in_scan``
    float64 [3] orients the normals of scans without a scanner position) are computed on copies
    thinned to :func:`registration_voxel` (from a random share of the points where a station
    has more than :data:`REGISTRATION_SHARE` for each point it keeps) and without outliers,
    then applied to the scans.

    Raises:
        InputError: a scan that cannot be registered (names it and its overlap).
    """
    objects = [i for i, s in enumerate(scans) if s.role == "object"]
    if not settings.stations.align or len(objects) < 2:
        return scans, []
    rng = np.random.default_rng(0)
    copies = []
    for i in objects:
        scan = scans[i]
        if not scan.is_mesh:  # positions only: registration estimates its own normals
            scan = replace(scan, normals=None, colors=None, intensity=None, sigma=None)
            if (
                len(scan.points) > REGISTRATION_SHARE * REGISTRATION_POINTS
            ):  # a random share, a few points to each voxel of the grid below
                scan = scan.select(
                    np.flatnonzero(
                        rng.random(len(scan.points))
                        < REGISTRATION_SHARE * REGISTRATION_POINTS / len(scan.points)
                    )
                )
        copies.append(scan)
    voxel = registration_voxel(copies)
    copies = [
        s
        if s.is_mesh
        else scanlib.remove_outliers(scanlib.thinned(s, voxel), settings.clouds.outliers)[0]
        for s in copies
    ]
    by_file = [
        s.origin is not None and any(t.path == s.path for t in copies[:k])
        for k, s in enumerate(copies)
    ]
    placements = register_stations(
        copies,
        camera_in_scan,
        Gates(min_fitness=settings.stations.min_overlap),
        registered_by_file=by_file,
        say=say,
    )
    placed = list(scans)
    for i, placement in zip(objects, placements):
        if not np.array_equal(
            placement.reference_from_station, np.eye(4)
        ):  # stations a file registers mostly stay
            placed[i] = scans[i].transformed(placement.reference_from_station)
    return placed, [p.report(s) for s, p in zip(copies[1:], placements[1:])]


def registration_voxel(scans: list[scanlib.Scan], most_points: int = REGISTRATION_POINTS) -> float:
    """The voxel (m) station registration works on: the first scan's median point spacing
    (:func:`.scans.sampled_spacing`), coarsened to 1/1500 of its extent, and further until the
    largest point cloud keeps about ``most_points`` (:func:`.scans.voxel_for`): millions of
    points add nothing to a rigid fit, and every step of the registration is linear in them or
    worse."""
    reference = scans[0].points
    sample = reference[
        np.random.default_rng(0).choice(len(reference), min(len(reference), 200000), replace=False)
    ]
    finest = max(scanlib.sampled_spacing(reference), scanlib.extent(sample) / 1500.0)
    clouds = [s.points for s in scans if not s.is_mesh]  # meshes are registered as they are
    return scanlib.voxel_for(max(clouds, key=len), most_points, finest) if clouds else finest
