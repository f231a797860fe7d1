"""Picks readers against untrusted input, and properties of the scan and picks readers on any
bytes (split from tests/test_scan_hardening.py): every bad file gives one :class:`InputError`
naming the file and the problem; what is read round-trips.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers_scan_hardening import EXAMPLES, ply_header
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lfsynth.core.errors import InputError
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.picks import MAX_PICK_ROWS, read_picks

# ----- picks ---------------------------------------------------------------------------------
HEADER = "name,x_px,y_px,X_m,Y_m,Z_m\n"


@pytest.mark.parametrize(
    "name, content, words",
    [
        ("list.json", b"[1, 2]", ["type list"]),
        ("points.json", b'{"points": 5}', ["'points' is int"]),
        ("missing.json", b'{"picks": []}', ["'points' is missing"]),
        ("item.json", b'{"points": [3]}', ["point 0 is a JSON int"]),
        (
            "nan.json",
            b'{"points": [{"pixel": [1, 2], "scan": [1, 2, 3]}, {"pixel": [NaN, 1], "scan": [1, '
            b"2, 3]}]}",
            ["point 1", "not a finite number"],
        ),
        (
            "inf.json",
            b'{"points": [{"pixel": [1, 2], "scan": [1, 2, 1e999]}]}',
            ["point 0", "not a finite number"],
        ),
        (
            "bool.json",
            b'{"points": [{"pixel": [true, 2], "scan": [1, 2, 3]}]}',
            ["point 0", "not a number"],
        ),
        (
            "short.json",
            b'{"points": [{"pixel": [1], "scan": [1, 2, 3]}]}',
            ["'pixel' needs 2 numbers"],
        ),
        ("deep.json", b"[" * 100000 + b"]" * 100000, ["nested deeper than 64"]),
        ("latin1.json", '{"points": [], "note": "café"}'.encode("latin-1"), ["not UTF-8"]),
        (
            "nan.csv",
            (HEADER + "p1,1,2,3,4,5\np2,1,2,nan,4,5\n").encode(),
            ["line 3", "not a finite number"],
        ),
        ("inf.csv", (HEADER + "p1,1,2,3,4,1e400\n").encode(), ["line 2", "not a finite number"]),
        ("text.csv", (HEADER + "p1,1,two,3,4,5\n").encode(), ["line 2", "'two' is not a number"]),
        ("latin1.csv", (HEADER + "caf\xe9,1,2,3,4,5\n").encode("latin-1"), ["not UTF-8"]),
        ("columns.csv", b"name,x,y\n", ["lacks column(s)"]),
        ("field.csv", (HEADER + 'p1,"' + "1" * 200000 + '",2,3,4,5\n').encode(), ["malformed CSV"]),
    ],
)
def test_bad_picks_files_give_one_line(tmp_path, name, content, words):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(InputError) as info:
        read_picks(path)
    assert info.value.path == str(path) and "\n" not in info.value.problem
    for word in words:
        assert word in info.value.problem, info.value.problem


def test_huge_picks_files_are_refused_before_parsing(tmp_path):
    rows = tmp_path / "rows.csv"
    rows.write_text(HEADER + "p,1,2,3,4,5\n" * MAX_PICK_ROWS)
    with pytest.raises(InputError, match="more than the limit of 1000000"):
        read_picks(rows)
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:  # sparse: 65 MB of nothing
        fh.truncate(65 * 2**20)
    with pytest.raises(
        InputError, match="picks file of 68.2 MB is larger than the 67.1 MB such a file may hold"
    ):
        read_picks(big)


def test_picks_with_a_bom_and_quoted_names_are_read(tmp_path):
    path = tmp_path / "picks.csv"
    path.write_bytes(b"\xef\xbb\xbf" + (HEADER + '"corner, left",1,2,3,4,5\np2,,,,,\n').encode())
    picks = read_picks(path)
    assert (
        picks.names == ("corner, left",)
        and picks.pixels.tolist() == [[1, 2]]
        and picks.points.tolist() == [[3, 4, 5]]
    )


# ----- properties ----------------------------------------------------------------------------
@EXAMPLES
@given(
    vertices=st.integers(0, 12),
    faces=st.none() | st.integers(0, 6),
    fmt=st.sampled_from(["binary_little_endian", "binary_big_endian"]),
    body=st.binary(max_size=400),
)
def test_any_bytes_after_a_binary_ply_header_give_the_declared_points_or_input_error(
    tmp_path_factory, vertices, faces, fmt, body
):
    path = tmp_path_factory.mktemp("ply") / "scan.ply"
    path.write_bytes(ply_header(vertices, fmt, faces) + body)
    try:
        scan = scanlib.load_scan(path)
    except InputError as exc:
        assert exc.path == str(path) and "\n" not in exc.problem
        return
    # what was read is the file's data, neither zeros for missing bytes nor memory contents
    written = np.frombuffer(
        body[: 12 * vertices], ("<" if fmt == "binary_little_endian" else ">") + "f4"
    ).reshape(-1, 3)
    assert scan.points.shape == (vertices, 3) and np.array_equal(scan.points, written)
    if scan.is_mesh:
        assert scan.faces.min() >= 0 and scan.faces.max() < vertices


@EXAMPLES
@given(
    vertices=st.integers(0, 6),
    faces=st.none() | st.integers(0, 4),
    body=st.text(alphabet="0123456789 -.\nex#", max_size=200),
)
def test_any_text_after_an_ascii_ply_header_gives_the_declared_points_or_input_error(
    tmp_path_factory, vertices, faces, body
):
    path = tmp_path_factory.mktemp("ply") / "scan.ply"
    path.write_bytes(ply_header(vertices, "ascii", faces) + body.encode())
    try:
        scan = scanlib.load_scan(path)
    except InputError as exc:
        assert exc.path == str(path) and "\n" not in exc.problem
        return
    lines = [line.split() for line in body.splitlines() if line.strip()]
    assert scan.points.tolist() == [[float(v) for v in line] for line in lines[:vertices]]


@EXAMPLES
@given(
    suffix=st.sampled_from([".xyz", ".pts", ".pcd", ".stl", ".obj", ".ply"]),
    data=st.binary(max_size=300)
    | st.text(alphabet="0123456789 -.\nvf/e", max_size=300).map(str.encode),
)
def test_any_bytes_as_a_scan_give_a_scan_or_input_error(tmp_path_factory, suffix, data):
    path = tmp_path_factory.mktemp("scan") / f"scan{suffix}"
    path.write_bytes(data)
    try:
        scan = scanlib.load_scan(path)
    except InputError as exc:
        assert exc.path == str(path) and "\n" not in exc.problem
        return
    assert len(scan.points) and np.all(np.isfinite(scan.points))


@EXAMPLES
@given(suffix=st.sampled_from([".csv", ".json"]), text=st.text(max_size=300), prefix=st.booleans())
def test_any_text_as_picks_gives_finite_picks_or_input_error(
    tmp_path_factory, suffix, text, prefix
):
    path = tmp_path_factory.mktemp("picks") / f"picks{suffix}"
    if prefix:  # start like a real file, so that the rows get parsed
        text = (HEADER if suffix == ".csv" else '{"points": [') + text
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        picks = read_picks(path)
    except InputError as exc:
        assert exc.path == str(path) and "\n" not in exc.problem
        return
    assert picks.pixels.shape == (len(picks), 2) and picks.points.shape == (len(picks), 3)
    assert np.all(np.isfinite(picks.pixels)) and np.all(np.isfinite(picks.points))


@EXAMPLES
@given(
    points=hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 40), st.just(3)),
        elements=st.floats(-1e3, 1e3, allow_nan=False),
    ),
    suffix=st.sampled_from([".ply", ".pcd", ".xyz"]),
)
def test_random_clouds_round_trip(tmp_path_factory, points, suffix):
    path = scanlib.save_scan(
        scanlib.Scan(points), tmp_path_factory.mktemp("cloud") / f"cloud{suffix}"
    )
    back = scanlib.load_scan(path)
    tolerance = {".ply": 0.0, ".pcd": 1e-4, ".xyz": 1e-6}[suffix]  # PCD: float32; XYZ: 10 decimals
    assert not back.is_mesh and back.points.shape == points.shape
    assert np.allclose(back.points, points, rtol=tolerance, atol=tolerance)


def test_picks_round_trip_through_json_text(tmp_path):
    doc = {
        "points": [{"name": f"p{i}", "pixel": [i, 2 * i], "scan": [i, 0.5, -i]} for i in range(8)]
    }
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    picks = read_picks(path)
    assert len(picks) == 8 and picks.names[3] == "p3" and picks.points[3].tolist() == [3, 0.5, -3]


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
def test_normals_and_colours_round_trip(tmp_path, suffix):
    rng = np.random.default_rng(3)
    points = rng.normal(size=(50, 3))
    normals = points / np.linalg.norm(points, axis=1, keepdims=True)
    colors = rng.uniform(size=(50, 3)).astype(np.float32)
    back = scanlib.load_scan(
        scanlib.save_scan(scanlib.Scan(points, normals, colors), tmp_path / f"cloud{suffix}")
    )
    assert np.allclose(back.points, points, atol=1e-6) and np.allclose(
        back.normals, normals, atol=1e-6
    )
    assert np.allclose(back.colors, colors, atol=1 / 255)


def test_obj_material_files_outside_the_scan_folder_are_not_followed(tmp_path):
    """An OBJ's ``mtllib`` (and the textures its material file names) must stay in its folder."""
    (tmp_path / "scan").mkdir()
    mesh = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    (tmp_path / "scan" / "outside.obj").write_text("mtllib ../secret.mtl\n" + mesh)
    (tmp_path / "scan" / "m.mtl").write_text("newmtl m\nmap_Kd /etc/passwd\n")
    (tmp_path / "scan" / "texture.obj").write_text("mtllib m.mtl\n" + mesh)
    (tmp_path / "scan" / "ok.mtl").write_text("newmtl m\nmap_Kd -s 1 1 1 albedo.png\n")
    (tmp_path / "scan" / "fine.obj").write_text("mtllib ok.mtl\n" + mesh)
    for name, word in (("outside.obj", "mtllib"), ("texture.obj", "m.mtl")):
        with pytest.raises(InputError, match=rf"{name}: .*{word}.*outside the scan's folder"):
            scanlib.load_scan(tmp_path / "scan" / name)
    assert len(scanlib.load_scan(tmp_path / "scan" / "fine.obj").faces) == 1
