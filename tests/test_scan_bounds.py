"""Scanner exports against what they declare and the geometry they hold (issue 29, items 3, 5, 12).

An E57 point count is bounded by the bytes of its binary section before anything is allocated,
a short read is refused rather than filled from uninitialised memory, and XML nested too deep
is refused before libE57Format parses it. Coordinates of every format are finite and bounded,
station poses rigid (no scale, shear or mirror; unit quaternions), PTX registered axes read and
checked. The E57 files are written by pye57 and edited (tests/fuzz_cases_scans.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fuzz_cases_scans import IDENTITY, e57_edited, first_coordinate, ptx_text, write_plain_e57
from helpers import SHARED

from lfsynth.cli.main import main
from lfsynth.core.errors import InputError
from lfsynth.groundtruth import e57_header, e57_scans
from lfsynth.groundtruth.picks import read_picks
from lfsynth.groundtruth.scan_formats import load_scans, read_e57, read_ptx
from lfsynth.groundtruth.scans import load_scan

pye57 = pytest.importorskip("pye57")
SCANS = SHARED / "scans"


def _refused(path, *words, reader=load_scans) -> str:
    with pytest.raises(InputError) as info:
        reader(str(path))
    assert info.value.path == str(path) and "\n" not in info.value.problem
    for word in words:
        assert word in info.value.problem, info.value.problem
    return info.value.problem


@pytest.fixture
def plain_e57(tmp_path) -> Path:
    """A pye57-written E57 of one scan of 500 single-precision points (16 bytes each)."""
    return write_plain_e57(tmp_path / "plain.e57")


def _count(declared: int):
    return lambda xml: xml.replace(b'recordCount="500"', f'recordCount="{declared}"'.encode())


# ----- E57: declared counts against the bytes present -----------------------------------------
@pytest.mark.parametrize(
    "declared, where",
    [
        (50_000_000, "binary section"),
        (120_000_000, "binary section"),
        (510, "binary section"),
        (501, "cartesianX data"),
    ],
)
def test_e57_count_beyond_its_data_is_refused_before_anything_is_read(
    tmp_path, plain_e57, monkeypatch, declared, where
):
    def no_read(*args, **kwargs):
        raise AssertionError("points were read for a count the file cannot hold")

    monkeypatch.setattr(e57_scans, "_read_e57_fields", no_read)
    monkeypatch.setattr(pye57.E57, "read_scan", no_read)  # the reader before this fix
    path = e57_edited(plain_e57, tmp_path / "more.e57", _count(declared))
    _refused(path, f"declares {declared} points", f"more than the file's {where}")


def test_e57_short_read_is_refused_not_filled_from_uninitialised_memory(
    tmp_path, plain_e57, monkeypatch
):
    """The second line of defence: with the byte bound out of the way, the 10 points the data
    lacks are still not invented."""
    monkeypatch.setattr(e57_header, "check_e57_records", lambda *args: None)
    path = e57_edited(plain_e57, tmp_path / "plus10.e57", _count(510))
    _refused(path, "declares 510 points, its data holds 500")
    (scan,) = read_e57(
        str(e57_edited(plain_e57, tmp_path / "same.e57", lambda xml: xml))
    )  # the edit alone changes nothing
    assert len(scan.points) == 500 and np.all(np.isfinite(scan.points))


# ----- E57: the XML section ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "edit, words",
    [
        (
            lambda x: x.replace(
                b"</e57Root>", b'<d type="Structure">' * 200_000 + b"</d>" * 200_000 + b"</e57Root>"
            ),
            ["nests elements deeper than 64"],
        ),
        (
            lambda x: x.replace(
                b"<e57Root", b'<!DOCTYPE e57Root [<!ENTITY a "aaaa">]>\n<e57Root', 1
            ),
            ["DOCTYPE"],
        ),
    ],
)
def test_e57_xml_too_deep_or_with_a_doctype_is_refused_before_libe57_parses_it(
    tmp_path, plain_e57, monkeypatch, edit, words
):
    def no_parse(*args, **kwargs):
        raise AssertionError("libE57Format was asked to parse the XML")

    path = e57_edited(plain_e57, tmp_path / "deep.e57", edit)
    monkeypatch.setattr(pye57, "E57", no_parse)
    _refused(path, *words)


# ----- E57: poses and coordinates ---------------------------------------------------------------
@pytest.mark.parametrize(
    "w, x, norm", [(b"0", b"", "norm 0"), (b"2", b"", "norm 2"), (b"1", b"1", "norm 1.41421")]
)
def test_e57_pose_must_be_a_unit_quaternion(tmp_path, plain_e57, w, x, norm):
    def edit(xml):
        xml = xml.replace(b'<w type="Float">1</w>', b'<w type="Float">' + w + b"</w>")
        if x:  # the rotation's x is the first <x type="Float"/>
            xml = xml.replace(b'<x type="Float"/>', b'<x type="Float">' + x + b"</x>", 1)
        return xml

    path = e57_edited(plain_e57, tmp_path / "q.e57", edit)
    _refused(path, "not a unit quaternion", norm)


def test_e57_with_an_infinite_coordinate_gives_exactly_one_line(
    tmp_path, plain_e57, plates_h5, capfd
):
    def inf_x(logical):
        at = first_coordinate(logical)
        logical[at : at + 4] = np.float32(np.inf).tobytes()

    path = e57_edited(plain_e57, tmp_path / "inf.e57", data_edit=inf_x)
    assert (
        main(
            [
                "groundtruth",
                "pick",
                str(plates_h5),
                "--scan",
                str(path),
                "-o",
                str(tmp_path / "picks.csv"),
            ]
        )
        == 2
    )
    err = capfd.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and err[0].startswith(f"lfsynth: error: {path}: ")
        and "non-finite coordinates" in err[0]
    ), err
    assert not (tmp_path / "picks.csv").exists()


def test_every_shared_e57_reads_with_finite_points():
    files = sorted((SCANS / "e57").glob("*.e57"))
    if not files:
        pytest.skip("../shared/data/scans/e57 not present")
    for path in files:  # ColourRepresentation.e57 holds 16-bit colours, once refused
        for scan in read_e57(str(path)):
            assert len(scan.points) and np.all(np.isfinite(scan.points)), path.name
            assert scan.colors is None or (scan.colors.min() >= 0 and scan.colors.max() <= 1)


# ----- PTS, PLY: coordinates --------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad, words",
    [
        ("nan 0.1 2", "non-finite"),
        ("0.1 inf 2", "non-finite"),
        ("0.1 0.1 1e308", "beyond +-1e+12"),
        ("-2e13 0 2", "beyond"),
    ],
)
def test_pts_coordinates_must_be_finite_and_bounded(tmp_path, bad, words):
    rows = [f"{0.01 * i:.2f} {0.02 * i:.2f} 2.0" for i in range(20)]
    path = tmp_path / "bad.pts"
    path.write_text("20\n" + "\n".join(rows[:7] + [bad] + rows[8:]) + "\n")
    assert "point 7" in _refused(path, words)
    _refused(path, words, reader=load_scan)  # `groundtruth pick` reads it so


def test_ply_coordinates_of_1e308_are_refused(tmp_path):
    path = tmp_path / "huge.ply"
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty "
        "double z\nend_header\n0 0 0\n1 0 0\n0 1e308 0\n"
    )
    _refused(path, "beyond +-1e+12", "point 2", reader=load_scan)


def test_picks_beyond_the_coordinate_bound_are_refused(tmp_path):
    path = tmp_path / "picks.csv"
    path.write_text("name,x_px,y_px,X_m,Y_m,Z_m\np1,1,2,0.1,0.2,2\np2,3,4,0.1,0.2,1e308\n")
    _refused(path, "beyond +-1e+12", "point 1", reader=read_picks)


# ----- PTX: the station matrix and the registered pose ------------------------------------------
@pytest.mark.parametrize(
    "matrix, axes, words",
    [
        (
            "1 0 0 0\n0.5 1 0 0\n0 0 1 0\n0 0 0 1\n",
            "1 0 0\n0 1 0\n0 0 1\n",
            ["line 7", "scales or shears"],
        ),  # determinant 1
        (
            "1.5 0 0 0\n0 1.5 0 0\n0 0 1.5 0\n0 0 0 1\n",
            "1.5 0 0\n0 1.5 0\n0 0 1.5\n",
            ["line 7", "scales by 1.5"],
        ),
        ("1 0 0 0\n0 1 0 0\n0 0 -1 0\n0 0 0 1\n", "1 0 0\n0 1 0\n0 0 -1\n", ["line 7", "mirrors"]),
        (IDENTITY, "1 0 0\n1 1 0\n0 0 1\n", ["lines 3-6", "registered pose", "scales or shears"]),
        (IDENTITY, "0 0 0\n0 0 0\n0 0 0\n", ["lines 3-6", "registered pose"]),
        (IDENTITY, "0 1 0\n1 0 0\n0 0 1\n", ["lines 3-6", "mirrors"]),
    ],
)
def test_ptx_matrix_and_registered_axes_must_be_rigid(tmp_path, matrix, axes, words):
    path = tmp_path / "bad.ptx"
    path.write_text(ptx_text(matrix, axes, points=20))
    _refused(path, "not a rigid transform", *words, reader=read_ptx)


def _rotation_z(rad: float) -> np.ndarray:
    c, s = math.cos(rad), math.sin(rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _station(R: np.ndarray, t, R_header: np.ndarray, t_header, seed: int) -> str:
    """A PTX station: its matrix (R, t), written transposed, and its registered pose."""
    matrix = (
        "".join(f"{R[0, k]:.9f} {R[1, k]:.9f} {R[2, k]:.9f} 0\n" for k in range(3))
        + " ".join(f"{v:.9f}" for v in t)
        + " 1\n"
    )
    axes = "".join(
        f"{R_header[0, k]:.9f} {R_header[1, k]:.9f} {R_header[2, k]:.9f}\n" for k in range(3)
    )
    return ptx_text(
        matrix, axes, " ".join(f"{v:.9f}" for v in t_header) + "\n", points=20, seed=seed
    )


def test_ptx_stations_share_one_user_coordinate_system(tmp_path):
    """Leica: lines 3-6 are the scanner's registered pose; the matrix adds the export's user
    coordinate system (UCS). One UCS for the file passes (and each origin is where the matrix
    puts the scanner); headers that disagree with their matrices otherwise are refused."""
    ucs_R, ucs_t = _rotation_z(0.4), np.array([10.0, -2.0, 0.5])
    poses = [(_rotation_z(0.0), np.zeros(3)), (_rotation_z(1.1), np.array([3.0, 1.0, 0.0]))]
    stations = [
        _station(ucs_R @ R, ucs_R @ t + ucs_t, R, t, seed=i) for i, (R, t) in enumerate(poses)
    ]
    good = tmp_path / "ucs.ptx"
    good.write_text("".join(stations))
    first, second = read_ptx(str(good))
    assert np.allclose(second.origin, ucs_R @ poses[1][1] + ucs_t, atol=1e-6) and np.allclose(
        first.origin, ucs_t
    )
    bad = tmp_path / "disagree.ptx"
    bad.write_text(
        stations[0] + _station(ucs_R @ poses[1][0], ucs_t, _rotation_z(2.0), np.zeros(3), seed=5)
    )
    _refused(bad, "station 1", "user coordinate system", reader=read_ptx)


def test_shared_ptx_files_keep_their_readings():
    folder = SCANS / "ptx"
    if not folder.is_dir():
        pytest.skip("../shared/data/scans/ptx not present")
    (scan,) = read_ptx(str(folder / "PDAL_complex-transform.ptx"))
    assert np.allclose(scan.origin, [-3.028748, -3.819741, -1.384333])
    # PDAL reads this station's z scaled by 2; lfsynth takes rigid poses only (for now)
    _refused(
        folder / "PDAL_multiple-and-transform.ptx",
        "line 7",
        "scales or shears (singular values 2 1 1",
        reader=read_ptx,
    )
    assert len(load_scans(str(folder / "PDAL_test.pts"))[0].points) == 19
