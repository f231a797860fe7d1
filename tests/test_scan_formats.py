"""Scanner exports: E57 written by pye57 (libE57Format, not lfsynth), PTX and PTS written by
hand after Leica's published layouts, with stations, poses, intensity, colours and units; normals
that face each station's scanner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lfsynth.core.errors import InputError
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.scan_formats import (
    load_scans,
    read_e57,
    read_ptx,
    write_e57,
    write_pts,
    write_ptx,
)

pye57 = pytest.importorskip("pye57")


def _quaternion_z(deg: float) -> np.ndarray:
    """(w, x, y, z) of a rotation by ``deg`` about z."""
    half = math.radians(deg) / 2
    return np.array([math.cos(half), 0.0, 0.0, math.sin(half)])


def test_e57_stations_come_in_the_file_frame_with_pose_intensity_and_colour(tmp_path):
    path = str(tmp_path / "two.e57")
    rng = np.random.default_rng(0)
    local = [rng.uniform(-1, 1, (500, 3)), rng.uniform(-1, 1, (300, 3))]
    poses = [
        (_quaternion_z(0), np.array([0.0, 0.0, 0.0])),
        (_quaternion_z(90), np.array([4.0, -1.0, 0.5])),
    ]
    e57 = pye57.E57(path, mode="w")  # the third-party writer
    for pts, (q, t) in zip(local, poses):
        e57.write_scan_raw(
            {
                "cartesianX": pts[:, 0],
                "cartesianY": pts[:, 1],
                "cartesianZ": pts[:, 2],
                "intensity": np.linspace(0, 1, len(pts)),
                "colorRed": np.full(len(pts), 255, np.uint8),
                "colorGreen": np.full(len(pts), 51, np.uint8),
                "colorBlue": np.zeros(len(pts), np.uint8),
            },
            rotation=q,
            translation=t,
        )
    e57.close()
    stations = read_e57(path)
    assert len(stations) == 2
    second = stations[1]
    # 90 deg about z: (x, y, z) -> (-y, x, z), then the translation
    expected = np.stack([-local[1][:, 1], local[1][:, 0], local[1][:, 2]], 1) + [4.0, -1.0, 0.5]
    assert np.allclose(
        second.points, expected, atol=1e-6
    )  # pye57 stores single-precision coordinates
    assert np.allclose(second.origin, [4.0, -1.0, 0.5]) and np.allclose(stations[0].origin, 0)
    assert second.intensity.min() == pytest.approx(0) and second.intensity.max() == pytest.approx(1)
    assert np.allclose(second.colors, [1.0, 0.2, 0.0], atol=1e-6)
    assert stations[0].station != second.station


def test_e57_written_by_lfsynth_reads_back_through_pye57(tmp_path):
    rng = np.random.default_rng(1)
    scans = [
        scanlib.Scan(
            rng.uniform(0, 1, (200, 3)) + o,
            colors=rng.uniform(0, 1, (200, 3)).astype(np.float32),
            intensity=rng.uniform(0, 1, 200).astype(np.float32),
            origin=np.array(o, float),
            station=f"s{i}",
        )
        for i, o in enumerate(([0, 0, 0], [3, 1, 0]))
    ]
    path = write_e57(str(tmp_path / "out.e57"), scans)
    theirs = pye57.E57(path)
    assert theirs.scan_count == 2
    data = theirs.read_scan(1, transform=True, ignore_missing_fields=True)
    assert np.allclose(
        np.stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]], 1),
        scans[1].points,
        atol=1e-6,
    )
    ours = read_e57(path)
    assert np.allclose(ours[1].points, scans[1].points, atol=1e-6) and np.allclose(
        ours[1].origin, [3, 1, 0]
    )
    assert np.allclose(ours[1].colors, scans[1].colors, atol=0.5 / 255 + 1e-6)


PTX = """\
2
2
0 0 0
1 0 0
0 1 0
0 0 1
1 0 0 0
0 1 0 0
0 0 1 0
0 0 0 1
1 2 3 0.25 255 0 0
0 0 0 0.5 0 0 0
4 5 6 0.75 0 255 0
7 8 9 1.0 0 0 255
1
2
10 0 0
0 1 0
-1 0 0
0 0 1
0 1 0 0
-1 0 0 0
0 0 1 0
10 0 0 1
1 0 0 0.5 10 20 30
0 2 0 0.5 10 20 30
"""


def test_ptx_stations_transformed_by_their_matrices_missing_returns_dropped(tmp_path):
    path = tmp_path / "two.ptx"
    path.write_text(PTX)
    first, second = read_ptx(str(path))
    assert np.allclose(
        first.points, [[1, 2, 3], [4, 5, 6], [7, 8, 9]]
    )  # the 0 0 0 line is no return
    assert np.allclose(first.intensity, [0.25, 0.75, 1.0]) and np.allclose(
        first.colors[0], [1, 0, 0]
    )
    # station 2: the matrix is written transposed; x' = -y, y' = x, then +10 in x
    assert np.allclose(second.points, [[10, 1, 0], [8, 0, 0]])
    assert np.allclose(second.origin, [10, 0, 0])
    # millimetres: everything, origins too, scaled to metres
    mm = load_scans(str(path), units="mm")
    assert np.allclose(mm[1].points, second.points / 1000) and np.allclose(
        mm[1].origin, [0.01, 0, 0]
    )


def test_ptx_round_trip_through_the_writer(tmp_path):
    rng = np.random.default_rng(2)
    scans = [
        scanlib.Scan(
            rng.uniform(0, 2, (50, 3)),
            intensity=rng.uniform(0, 1, 50).astype(np.float32),
            origin=np.array([1.0, 2.0, 0.5]),
        )
    ]
    back = read_ptx(write_ptx(str(tmp_path / "w.ptx"), scans))
    assert np.allclose(back[0].points, scans[0].points, atol=1e-6) and np.allclose(
        back[0].origin, [1, 2, 0.5]
    )


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "2\n2\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n1 2 3 0.5\n",
            "ends after 1 of a station's 4 points",
        ),
        (
            "100000000\n100000\n" + "0 0 0\n" * 4 + "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            "more than the file",
        ),
        ("2\nx\n", "line 2"),
        (
            "1\n1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n1 2 3 0.5\n",
            "not a rigid transform",
        ),
        (
            "1\n1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n1 2 3\n",
            "4 or 7 finite numbers",
        ),
    ],
)
def test_bad_ptx_gets_one_line_naming_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.ptx"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        read_ptx(str(path))
    assert "\n" not in str(info.value)


def test_bad_e57_is_refused(tmp_path):
    path = tmp_path / "bad.e57"
    path.write_bytes(b"ASTM-E57" + b"\0" * 100)
    with pytest.raises(InputError, match="E57"):
        read_e57(str(path))


def test_pts_keeps_intensity_and_colours(tmp_path):
    path = tmp_path / "c.pts"
    path.write_text("3\n0 0 1 -2048 255 0 0\n1 0 1 0 0 255 0\n0 1 1 2047 0 0 255\n")
    (scan,) = load_scans(str(path))
    assert np.allclose(scan.colors, np.eye(3))  # Open3D's xyz reading dropped these
    assert np.allclose(scan.intensity, [0, 2048 / 4095, 1])
    again = load_scans(write_pts(str(tmp_path / "w.pts"), scan))[0]
    assert (
        np.allclose(again.points, scan.points)
        and np.allclose(again.colors, scan.colors)
        and np.allclose(again.intensity, scan.intensity, atol=1e-3)
    )


def test_normals_face_the_station_that_saw_the_surface():
    """The back of an object, seen only by a station beyond it (the camera at the origin looks
    along +z): its normals face that station (+z), not the camera."""
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.2, 0.2, (2000, 2))
    back = np.column_stack([xy, np.full(len(xy), 2.0) + rng.normal(0, 1e-4, len(xy))])
    camera = np.zeros(3)
    seen_from_behind = scanlib.with_station_normals(
        scanlib.Scan(back, origin=np.array([0.0, 0.0, 4.5])), camera
    )
    assert np.all(seen_from_behind.normals[:, 2] > 0.99)
    unknown_scanner = scanlib.with_station_normals(scanlib.Scan(back), camera)
    assert np.all(unknown_scanner.normals[:, 2] < -0.99)  # without a station: towards the camera
    # a station's origin moves with the scan
    moved = scanlib.Scan(back, origin=np.array([0.0, 0.0, 4.5])).transformed(
        np.diag([1.0, -1.0, -1.0, 1.0])
    )
    assert np.allclose(moved.origin, [0, 0, -4.5])


def test_one_scan_reading_merges_the_stations(tmp_path):
    """``load_scan`` (what ``groundtruth pick`` reads) gives all stations as one cloud."""
    path = tmp_path / "two.ptx"
    path.write_text(PTX)
    scan = scanlib.load_scan(str(path))
    assert len(scan.points) == 5 and scan.origin is None and len(scan.intensity) == 5
