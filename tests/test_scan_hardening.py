"""Scan and picks readers of the registration stage against untrusted input.

Every bad file gives one :class:`InputError` naming the file and the problem: a declared size is
checked before Open3D allocates for it, truncated data is not filled with zeros (or with
uninitialised memory), garbage text is not dropped silently, and nothing native reaches the
terminal. Inputs that crash Open3D itself are run in a child process, so that a regression
fails the test instead of killing the test run.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lfsynth.cli.main import main
from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.picks import MAX_PICK_ROWS, read_picks

EXAMPLES = settings(
    max_examples=50,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _ply_header(
    vertices: int,
    fmt: str = "binary_little_endian",
    faces: int | None = None,
    vertex_props=("float x", "float y", "float z"),
) -> bytes:
    """A PLY header with ``vertices`` vertices of ``vertex_props`` and optionally ``faces``
    triangles (``list uchar int vertex_indices``)."""
    text = f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {vertices}\n" + "".join(
        f"property {p}\n" for p in vertex_props
    )
    if faces is not None:
        text += f"element face {faces}\nproperty list uchar int vertex_indices\n"
    return (text + "end_header\n").encode()


def _triangle_ply(faces: bytes, count: int = 1) -> bytes:
    """A binary PLY of 3 vertices and ``count`` face records ``faces`` (raw bytes)."""
    return _ply_header(3, faces=count) + np.eye(3, dtype="<f4").tobytes() + faces


@pytest.fixture
def no_open3d(monkeypatch):
    """Open3D's readers fail the test when called: the file must be refused before them."""
    import open3d as o3d

    def refuse(*args, **kwargs):
        raise AssertionError("Open3D was asked to read a file that should have been refused")

    monkeypatch.setattr(o3d.io, "read_point_cloud", refuse)
    monkeypatch.setattr(o3d.io, "read_triangle_mesh", refuse)


def _refused(path, *words):
    with pytest.raises(InputError) as info:
        scanlib.load_scan(path)
    assert info.value.path == str(path) and "\n" not in info.value.problem
    for word in words:
        assert word in info.value.problem, info.value.problem
    return info.value.problem


# ----- PLY -----------------------------------------------------------------------------------
def test_ply_declaring_two_billion_vertices_is_refused_before_open3d(tmp_path, no_open3d):
    path = tmp_path / "huge.ply"
    path.write_bytes(_ply_header(2_000_000_000) + b"\0" * 120)
    _refused(path, "2000000000", "more than the limit")
    ascii_path = tmp_path / "huge_ascii.ply"
    ascii_path.write_bytes(_ply_header(limits.MAX_SCAN_POINTS + 1, "ascii") + b"1 2 3\n")
    _refused(ascii_path, "more than the limit")


def test_ply_header_is_bounded_and_parsed(tmp_path, no_open3d):
    long = tmp_path / "long.ply"
    long.write_bytes(b"ply\nformat ascii 1.0\n" + b"comment padding\n" * 10000)
    _refused(long, "no end_header")
    for name, header, words in [
        ("notply.ply", b"hello\n", ["not a PLY file"]),
        (
            "format.ply",
            b"ply\nformat binary_middle_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n",
            ["format"],
        ),
        (
            "type.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n",
            ["malformed property"],
        ),
        (
            "count.ply",
            b"ply\nformat ascii 1.0\nelement vertex -3\nproperty float x\nend_header\n",
            ["not a non-negative integer"],
        ),
        (
            "noxyz.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
            ["lacks the property z"],
        ),
        (
            "noprops.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n",
            ["no properties"],
        ),
    ]:
        (tmp_path / name).write_bytes(header)
        _refused(tmp_path / name, *words)


def test_truncated_and_header_only_binary_ply_are_refused(tmp_path):
    rng = np.random.default_rng(0)
    path = scanlib.save_scan(scanlib.Scan(rng.normal(size=(100, 3))), tmp_path / "cloud.ply")
    data = open(path, "rb").read()
    header = data[: data.index(b"end_header\n") + 11]
    (tmp_path / "half.ply").write_bytes(data[: len(data) // 2])
    _refused(tmp_path / "half.ply", "truncated", "100 vertex")
    (tmp_path / "header_only.ply").write_bytes(header)
    _refused(tmp_path / "header_only.ply", "truncated", "0 bytes after the header")
    big_endian = tmp_path / "be.ply"
    big_endian.write_bytes(
        _ply_header(4, "binary_big_endian") + np.arange(12, dtype=">f4").tobytes()
    )
    assert np.array_equal(scanlib.load_scan(big_endian).points, np.arange(12.0).reshape(4, 3))


@pytest.mark.parametrize(
    "body, words",
    [
        (b"1 2 3\n4 5 6\n", ["2 data line(s)", "3 vertex"]),  # a missing line
        (b"1 2 3\n4 x 6\n7 8 9\n", ["line 10", "'4 x 6'"]),  # not a number
        (b"1 2 3\n4 6\n7 8 9\n", ["line 10 holds 2 numbers"]),  # a short line
        (b"1 2 3\n4 5 6\n7 8 9\n1 2 3\n", ["4 data line(s)"]),  # a line too many
    ],
    ids=["missing-line", "not-a-number", "short-line", "extra-line"],
)
def test_truncated_or_malformed_ascii_ply_is_refused(tmp_path, body, words):
    path = tmp_path / "cloud.ply"
    path.write_bytes(_ply_header(3, "ascii") + body)
    _refused(path, *words)


def test_ascii_ply_with_blank_lines_and_crlf_is_read(tmp_path):
    path = tmp_path / "crlf.ply"
    path.write_bytes(
        _ply_header(3, "ascii", faces=1).replace(b"\n", b"\r\n")
        + b"0 0 0\r\n1 0 0\r\n\r\n0 1 0\r\n3 0 1 2\r\n\r\n"
    )
    scan = scanlib.load_scan(path)
    assert scan.is_mesh and len(scan.points) == 3 and scan.faces.tolist() == [[0, 1, 2]]


@pytest.mark.parametrize(
    "faces, count, words",
    [
        (struct.pack("<B3i", 3, 0, 1, 7), 1, ["face 0 refers to vertex 7"]),
        (struct.pack("<B3i", 3, 0, 1, -1), 1, ["vertex -1"]),
        (
            struct.pack("<B3i", 3, 0, 1, 2) + struct.pack("<B2i", 2, 0, 1) + bytes(4),
            2,
            ["face 1", "list of 2", "at least 3"],
        ),
        (struct.pack("<B3i", 200, 0, 1, 2), 1, ["truncated", "face 0"]),
    ],
    ids=["index-too-large", "index-negative", "two-indices", "list-past-the-end"],
)
def test_binary_ply_face_lists_are_checked(tmp_path, faces, count, words):
    path = tmp_path / "mesh.ply"
    path.write_bytes(_triangle_ply(faces, count))
    _refused(path, *words)


@pytest.mark.parametrize(
    "face, words",
    [
        ("3 0 1 9", ["line 14", "refers to vertex 9"]),
        ("3 0 1", ["line 14", "holds 3 numbers"]),
        ("3 0 1 2 5", ["holds 5 numbers"]),
        ("3 0 1.5 2", ["not integers"]),
    ],
    ids=["index-too-large", "short-list", "long-line", "fractional-index"],
)
def test_ascii_ply_face_lists_are_checked(tmp_path, face, words):
    path = tmp_path / "mesh.ply"
    path.write_bytes(_ply_header(3, "ascii", faces=1) + f"0 0 0\n1 0 0\n0 1 0\n{face}\n".encode())
    _refused(path, *words)


def test_ply_vertex_properties_open3d_misreads_are_refused_or_dropped(tmp_path):
    swapped = tmp_path / "zyx.ply"
    swapped.write_bytes(
        _ply_header(2, "ascii", vertex_props=("float z", "float y", "float x")) + b"1 2 3\n4 5 6\n"
    )
    _refused(swapped, "out of order")
    twice = tmp_path / "twice.ply"
    twice.write_bytes(
        _ply_header(1, "ascii", vertex_props=("float x", "float y", "float z", "float x"))
        + b"1 2 3 4\n"
    )
    _refused(twice, "declared twice")
    # a partial set of normals or colours would come back from uninitialised memory: dropped
    partial = tmp_path / "partial.ply"
    partial.write_bytes(
        _ply_header(
            2, "ascii", vertex_props=("float x", "float y", "float z", "float nx", "uchar red")
        )
        + b"1 2 3 1 9\n4 5 6 1 9\n"
    )
    scan = scanlib.load_scan(partial)
    assert (
        scan.normals is None
        and scan.colors is None
        and scan.points.tolist() == [[1, 2, 3], [4, 5, 6]]
    )


def test_ply_faces_open3d_cannot_triangulate_are_refused_quietly(tmp_path, capfd):
    path = tmp_path / "pentagon.ply"
    path.write_bytes(_triangle_ply(struct.pack("<B5i", 5, 0, 1, 2, 0, 1)))
    _refused(path, "none of the 1 faces")
    assert capfd.readouterr().err == ""  # RPly's and Open3D's complaints are silenced


def test_inputs_that_crash_open3d_give_one_line_in_a_child(tmp_path):
    pcd = b"VERSION 0.7\nFIELDS x y z normal_x normal_y\nSIZE 4 4 4 4 4\nTYPE F F F F F\nCOUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n"
    cases = {
        "empty_face.ply": (
            _triangle_ply(
                struct.pack("<B", 0) + struct.pack("<B3i", 3, 0, 1, 2) + bytes(12), count=2
            ),
            "face 0 has a 'vertex_indices' list of 0",
        ),
        "empty_face_ascii.ply": (
            _ply_header(3, "ascii", faces=1) + b"0 0 0\n1 0 0\n0 1 0\n0\n",
            "list of 0",
        ),
        "polygon.ply": (
            _triangle_ply(struct.pack("<B4i", 4, 0, 1, 2, 99999)),
            "refers to vertex 99999",
        ),
        "two_normals.pcd": (
            pcd + b"1 2 3 0 0\n4 5 6 0 0\n",
            "normal_x, normal_y (normal_x, normal_y, normal_z all or none",
        ),
    }
    for name, (data, _) in cases.items():
        (tmp_path / name).write_bytes(data)
    script = textwrap.dedent(f"""
        from lfsynth.core.errors import InputError
        from lfsynth.groundtruth.scans import load_scan
        for name in {list(cases)!r}:
            try:
                load_scan({str(tmp_path)!r} + "/" + name)
                print(name, "was read", flush=True)
            except InputError as exc:
                print(name, exc.problem, flush=True)
    """)
    child = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert child.returncode == 0, (child.returncode, child.stdout, child.stderr[-2000:])
    for line, (name, (_, words)) in zip(child.stdout.splitlines(), cases.items()):
        assert line.startswith(name) and words in line, line


# ----- STL -----------------------------------------------------------------------------------
def _binary_stl(
    triangles: np.ndarray, count: int | None = None, header: bytes = b"binary"
) -> bytes:
    records = np.zeros(
        len(triangles), [("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")]
    )
    records["corners"] = triangles
    return (
        header.ljust(80, b" ")
        + struct.pack("<I", len(triangles) if count is None else count)
        + records.tobytes()
    )


TRIANGLES = np.array(
    [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 0], [0, 1, 0], [0, 0, 1]]], np.float32
)


def test_binary_stl_size_must_match_its_triangle_count(tmp_path, no_open3d):
    for name, data, words in [
        (
            "short.stl",
            _binary_stl(TRIANGLES, count=5),
            ["declares 5 triangles", "334 bytes expected"],
        ),
        ("long.stl", _binary_stl(TRIANGLES, count=1), ["declares 1 triangles"]),
        ("huge.stl", _binary_stl(TRIANGLES[:1], count=2**31), ["2147483648"]),
        ("tiny.stl", b"\0" * 40, ["shorter than its 84-byte header"]),
    ]:
        (tmp_path / name).write_bytes(data)
        _refused(tmp_path / name, *words)


def test_binary_and_ascii_stl_are_told_apart(tmp_path):
    solid = tmp_path / "solid_header.stl"  # a binary STL whose header starts with "solid"
    solid.write_bytes(_binary_stl(TRIANGLES, header=b"solid exported by a CAD tool"))
    assert len(scanlib.load_scan(solid).faces) == 2
    facets = "".join(
        "facet normal 0 0 1\n outer loop\n"
        + "".join(f"  vertex {x} {y} {z}\n" for x, y, z in t)
        + " endloop\nendfacet\n"
        for t in TRIANGLES
    )
    text = tmp_path / "ascii.stl"
    text.write_text(f"solid test\n{facets}endsolid test\n")
    back = scanlib.load_scan(text)
    assert back.is_mesh and len(back.faces) == 2
    bad = tmp_path / "bad.stl"
    bad.write_text(
        f"solid test\n{facets.replace('vertex 1.0 0.0 0.0', 'vertex 1.0 zero 0.0')}endsolid test\n"
    )
    _refused(bad, "line 5", "not an ASCII STL line")
    missing = tmp_path / "missing.stl"
    missing.write_text(f"solid test\n{facets.replace('  vertex 0.0 0.0 1.0', '')}endsolid test\n")
    _refused(missing, "5 vertex lines for 2 facets")


# ----- PCD -----------------------------------------------------------------------------------
def _pcd(
    points: int,
    data: str = "binary",
    fields="x y z",
    sizes="4 4 4",
    types="F F F",
    counts="1 1 1",
    width: int | None = None,
) -> bytes:
    width = points if width is None else width
    return (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {sizes}\nTYPE {types}\nCOUNT {counts}\nWIDTH {width}\nHEIGHT 1\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n"
    ).encode()


def test_pcd_declared_counts_and_sizes_are_checked(tmp_path, no_open3d):
    for name, data, words in [
        ("huge.pcd", _pcd(2_000_000_000) + b"\0" * 24, ["2000000000", "more than the limit"]),
        ("short.pcd", _pcd(10) + b"\0" * 24, ["truncated", "120 expected"]),
        ("wh.pcd", _pcd(10, width=5) + b"\0" * 120, ["WIDTH x HEIGHT"]),
        (
            "compressed.pcd",
            _pcd(10, "binary_compressed") + struct.pack("<II", 1000, 120) + b"\0" * 20,
            ["compressed", "1000 declared"],
        ),
        (
            "unpacked.pcd",
            _pcd(10, "binary_compressed") + struct.pack("<II", 20, 10**9) + b"\0" * 20,
            ["1000000000 bytes uncompressed"],
        ),
        ("data.pcd", _pcd(1, "gzip"), ["DATA 'gzip'"]),
        (
            "fields.pcd",
            _pcd(1, fields="x y z", sizes="4 4", types="F F F"),
            ["one entry per field"],
        ),
        ("nodata.pcd", b"VERSION 0.7\nFIELDS x y z\n", ["no DATA line"]),
        (
            "rgb.pcd",
            _pcd(1, "ascii", fields="x y z rgb", sizes="4 4 4 1", types="F F F U", counts="1 1 1 3")
            + b"1 2 3 4 5 6\n",
            ["SIZE 1 COUNT 3"],
        ),
    ]:
        (tmp_path / name).write_bytes(data)
        _refused(tmp_path / name, *words)


@pytest.mark.parametrize(
    "body, words",
    [
        (b"1 2 3\n", ["1 line(s)", "POINTS 3"]),
        (b"1 2 3\n1 x 3\n1 2 3\n", ["line 13", "'1 x 3'"]),
        (b"1 2 3\n1 2\n1 2 3\n", ["line 13 is not 3 numbers"]),
    ],
    ids=["missing-lines", "not-a-number", "short-line"],
)
def test_truncated_or_malformed_ascii_pcd_is_refused(tmp_path, body, words):
    path = tmp_path / "cloud.pcd"
    path.write_bytes(_pcd(3, "ascii") + body)
    _refused(path, *words)


# ----- XYZ / PTS / OBJ -----------------------------------------------------------------------
@pytest.mark.parametrize(
    "text, words",
    [
        (b"1 2 3\nfoo bar baz\n4 5 6\n", ["line 2", "'foo bar baz'"]),
        (b"1 2 3\n4 5\n", ["line 2 is not 3 or more numbers"]),
        (b"1,2,3\n", ["line 1"]),
        (bytes(range(256)) * 4, ["line 1"]),
        (b"1 " * 40000 + b"\n", []),  # a line longer than a text scan's
        (b"\n \n", ["no points could be read"]),
    ],
    ids=["words", "two-numbers", "commas", "binary", "long-line", "blank"],
)
def test_garbage_in_text_clouds_is_refused(tmp_path, text, words):
    path = tmp_path / "cloud.xyz"
    path.write_bytes(text)
    _refused(path, *words)


def test_text_clouds_keep_their_columns_and_comments(tmp_path):
    xyz = tmp_path / "cloud.xyz"
    xyz.write_bytes(b"# x y z\n1 2 3\n\n4 5 6 7\r\n")
    assert scanlib.load_scan(xyz).points.tolist() == [[1, 2, 3], [4, 5, 6]]
    pts = tmp_path / "cloud.pts"  # a count line, then x y z intensity r g b: all kept
    pts.write_bytes(b"2\n1 2 3 10 255 0 0\n4 5 6 10 0 255 0\n")
    scan = scanlib.load_scan(pts)
    assert scan.points.tolist() == [[1, 2, 3], [4, 5, 6]] and scan.colors.tolist() == [
        [1, 0, 0],
        [0, 1, 0],
    ]
    assert np.allclose(scan.intensity, (10 + 2048) / 4095)
    (tmp_path / "bad.pts").write_bytes(b"2\n1 2 3 10 255 0 0\n4 5 six\n")
    _refused(tmp_path / "bad.pts", "line 3")
    (tmp_path / "nan.xyz").write_bytes(b"1 2 3\nnan 5 6\n")
    _refused(tmp_path / "nan.xyz", "non-finite coordinates")


@pytest.mark.parametrize(
    "text, words",
    [
        (b"v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n", ["line 2", "'v 1 x 0'"]),
        (b"v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n", ["line 2"]),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", ["line 4"]),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3x\n", ["line 4"]),
        (b"v 0 0 0\nv 1 0 0\nf 1 2 3\n", ["no triangles could be read"]),
    ],
    ids=["word", "two-coordinates", "two-references", "reference-suffix", "missing-vertex"],
)
def test_garbage_in_obj_is_refused(tmp_path, text, words):
    path = tmp_path / "mesh.obj"
    path.write_bytes(text)
    _refused(path, *words)


def test_obj_with_texture_references_and_colours_is_read(tmp_path):
    path = tmp_path / "mesh.obj"
    path.write_bytes(
        b"# mesh\no thing\nv 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\n"
    )
    scan = scanlib.load_scan(path)
    assert scan.is_mesh and len(scan.faces) == 1


def test_existing_messages_are_kept(tmp_path):
    _refused(tmp_path / "nope.ply", "scan file not found")
    (tmp_path / "scan.las").write_bytes(b"LASF")
    _refused(tmp_path / "scan.las", "unknown scan type '.las'")
    flat = tmp_path / "flat.ply"
    flat.write_bytes(_ply_header(3, "ascii", faces=1) + b"0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n")
    _refused(flat, "all triangles are degenerate")


def test_cli_prints_one_line_for_bad_scans(tmp_path, plates_h5, capfd):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(_ply_header(2_000_000_000) + b"\0" * 12)
    garbage = tmp_path / "bad.xyz"
    garbage.write_bytes(b"1 2 3\n\x00\x01\x02\n")
    for scan, word in ((bad, "more than the limit"), (garbage, "line 2")):
        assert (
            main(
                [
                    "groundtruth",
                    "pick",
                    str(plates_h5),
                    "--scan",
                    str(scan),
                    "-o",
                    str(tmp_path / "picks.csv"),
                ]
            )
            == 2
        )
        err = capfd.readouterr().err.strip().splitlines()
        assert (
            len(err) == 1 and err[0].startswith(f"lfsynth: error: {scan}: ") and word in err[0]
        ), err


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
            b'{"points": [{"pixel": [1, 2], "scan": [1, 2, 3]}, {"pixel": [NaN, 1], "scan": [1, 2, 3]}]}',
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
    path.write_bytes(_ply_header(vertices, fmt, faces) + body)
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
    path.write_bytes(_ply_header(vertices, "ascii", faces) + body.encode())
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
