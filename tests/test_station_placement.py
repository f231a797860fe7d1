"""Stations a file registers: kept where the file puts them, or moved by ICP when it is wrong.

Two stations of one rippled wall, in one file: the second either exactly where the file
places it, or with the file's pose off by 1° and 3 cm (a stale registration). The placement is
checked against a transform chosen here, not one lfsynth computed.
"""

from __future__ import annotations

import numpy as np

from lfsynth.groundtruth.pose import from_rvec_tvec, pose_error
from lfsynth.groundtruth.scans import Scan
from lfsynth.groundtruth.stations import register_stations


def _station(
    rng: np.random.Generator, origin: np.ndarray, x_range: tuple[float, float], n: int = 40_000
) -> Scan:
    """Points of the wall z = 0.03 sin(9x) cos(7y) over ``x_range`` × [-0.6, 0.6] m with 0.3 mm
    noise, seen by a scanner at ``origin``, in one file ``stations.e57``."""
    x, y = rng.uniform(*x_range, n), rng.uniform(-0.6, 0.6, n)
    points = np.c_[x, y, 0.03 * np.sin(9 * x) * np.cos(7 * y) + rng.normal(0, 3e-4, n)]
    return Scan(
        points,
        path="stations.e57",
        origin=np.asarray(origin, float),
        station=f"at {origin[0]:+.1f} m",
    )


def _two_stations(file_error: np.ndarray) -> list[Scan]:
    rng = np.random.default_rng(2)
    first = _station(rng, np.array([-0.3, 0.0, 2.0]), (-0.6, 0.4))
    second = _station(rng, np.array([0.3, 0.0, 2.5]), (-0.4, 0.6))
    return [
        first,
        second.transformed(np.linalg.inv(file_error)),
    ]  # the file's frame is off by file_error


def test_a_station_its_file_places_right_is_kept_where_it_is():
    scans = _two_stations(np.eye(4))
    placements = register_stations(
        scans, np.array([0.0, 0.0, 2.0]), registered_by_file=[False, True]
    )
    assert placements[1].method == "file" and np.array_equal(
        placements[1].reference_from_station, np.eye(4)
    )
    assert placements[1].fitness > 0.7  # the 80% of it the first station also saw


def test_a_station_its_file_places_wrong_is_moved_by_icp_onto_the_first():
    file_error = from_rvec_tvec(np.radians([0.6, -0.5, 0.6]), [0.03, -0.02, 0.01])  # about 1°, 4 cm
    scans = _two_stations(file_error)
    messages = []
    placements = register_stations(
        scans, np.array([0.0, 0.0, 2.0]), registered_by_file=[False, True], say=messages.append
    )
    assert placements[1].method == "icp", messages
    rotation_deg, translation_m = pose_error(placements[1].reference_from_station, file_error)
    assert rotation_deg < 0.05 and translation_m < 1e-3, (rotation_deg, translation_m)
