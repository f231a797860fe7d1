"""Scan and picks readers of the registration stage against untrusted input.

Every bad file gives one :class:`InputError` naming the file and the problem: a declared size is
checked before Open3D allocates for it, truncated data is not filled with zeros (or with
uninitialised memory), garbage text is not dropped silently, and nothing native reaches the
terminal. Inputs that crash Open3D itself are run in a child process, so that a regression
fails the test instead of killing the test run.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from helpers_scan_hardening import ply_header, refused, triangle_ply

from lfsynth.cli.main import main
from lfsynth.core import limits
from lfsynth.groundtruth import scans as scanlib


@pytest.fixture
def no_open3d(monkeypatch):
    """Open3D's readers fail the test when called: the file must be refused before them."""
    import open3d as o3d

    def refuse(*args, **kwargs):
        raise AssertionError("Open3D was asked to read a file that should have been refused")

    monkeypatch.setattr(o3d.io, "read_point_cloud", refuse)
    monkeypatch.setattr(o3d.io, "read_triangle_mesh", refuse)


# ----- PLY -----------------------------------------------------------------------------------
def test_ply_declaring_two_billion_vertices_is_refused_before_open3d(tmp_path, no_open3d):
    path = tmp_path / "huge.ply"
    path.write_bytes(ply_header(2_000_000_000) + b"\0" * 120)
    refused(path, "2000000000", "more than the limit")
    ascii_path = tmp_path / "huge_ascii.ply"
    ascii_path.write_bytes(ply_header(limits.MAX_SCAN_POINTS + 1, "ascii") + b"1 2 3\n")
    refused(ascii_path, "more than the limit")


def test_ply_header_is_bounded_and_parsed(tmp_path, no_open3d):
    long = tmp_path / "long.ply"
    long.write_bytes(b"ply\nformat ascii 1.0\n" + b"comment padding\n" * 10000)
    refused(long, "no end_header")
    for name, header, words in [
        ("notply.ply", b"hello\n", ["not a PLY file"]),
        (
            "format.ply",
            b"ply\nformat binary_middle_endian 1.0\nelement vertex 1\nproperty float "
            b"x\nend_header\n",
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
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
            b"y\nend_header\n1 2\n",
            ["lacks the property z"],
        ),
        (
            "noprops.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n",
            ["no properties"],
        ),
    ]:
        (tmp_path / name).write_bytes(header)
        refused(tmp_path / name, *words)


def test_truncated_and_header_only_binary_ply_are_refused(tmp_path):
    rng = np.random.default_rng(0)
    path = scanlib.save_scan(scanlib.Scan(rng.normal(size=(100, 3))), tmp_path / "cloud.ply")
    data = open(path, "rb").read()
    header = data[: data.index(b"end_header\n") + 11]
    (tmp_path / "half.ply").write_bytes(data[: len(data) // 2])
    refused(tmp_path / "half.ply", "truncated", "100 vertex")
    (tmp_path / "header_only.ply").write_bytes(header)
    refused(tmp_path / "header_only.ply", "truncated", "0 bytes after the header")
    big_endian = tmp_path / "be.ply"
    big_endian.write_bytes(
        ply_header(4, "binary_big_endian") + np.arange(12, dtype=">f4").tobytes()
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
    path.write_bytes(ply_header(3, "ascii") + body)
    refused(path, *words)


def test_ascii_ply_with_blank_lines_and_crlf_is_read(tmp_path):
    path = tmp_path / "crlf.ply"
    path.write_bytes(
        ply_header(3, "ascii", faces=1).replace(b"\n", b"\r\n")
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
    path.write_bytes(triangle_ply(faces, count))
    refused(path, *words)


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
    path.write_bytes(ply_header(3, "ascii", faces=1) + f"0 0 0\n1 0 0\n0 1 0\n{face}\n".encode())
    refused(path, *words)


def test_ply_vertex_properties_open3d_misreads_are_refused_or_dropped(tmp_path):
    swapped = tmp_path / "zyx.ply"
    swapped.write_bytes(
        ply_header(2, "ascii", vertex_props=("float z", "float y", "float x")) + b"1 2 3\n4 5 6\n"
    )
    refused(swapped, "out of order")
    twice = tmp_path / "twice.ply"
    twice.write_bytes(
        ply_header(1, "ascii", vertex_props=("float x", "float y", "float z", "float x"))
        + b"1 2 3 4\n"
    )
    refused(twice, "declared twice")
    # a partial set of normals or colours would come back from uninitialised memory: dropped
    partial = tmp_path / "partial.ply"
    partial.write_bytes(
        ply_header(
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
    path.write_bytes(triangle_ply(struct.pack("<B5i", 5, 0, 1, 2, 0, 1)))
    refused(path, "none of the 1 faces")
    assert capfd.readouterr().err == ""  # RPly's and Open3D's complaints are silenced


def test_inputs_that_crash_open3d_give_one_line_in_a_child(tmp_path):
    pcd = (
        b"VERSION 0.7\nFIELDS x y z normal_x normal_y\nSIZE 4 4 4 4 4\nTYPE F F F F F\n"
        b"COUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n"
    )
    cases = {
        "empty_face.ply": (
            triangle_ply(
                struct.pack("<B", 0) + struct.pack("<B3i", 3, 0, 1, 2) + bytes(12), count=2
            ),
            "face 0 has a 'vertex_indices' list of 0",
        ),
        "empty_face_ascii.ply": (
            ply_header(3, "ascii", faces=1) + b"0 0 0\n1 0 0\n0 1 0\n0\n",
            "list of 0",
        ),
        "polygon.ply": (
            triangle_ply(struct.pack("<B4i", 4, 0, 1, 2, 99999)),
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
        refused(tmp_path / name, *words)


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
    refused(bad, "line 5", "not an ASCII STL line")
    missing = tmp_path / "missing.stl"
    missing.write_text(f"solid test\n{facets.replace('  vertex 0.0 0.0 1.0', '')}endsolid test\n")
    refused(missing, "5 vertex lines for 2 facets")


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
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {sizes}\nTYPE {types}\nCOUNT "
        f"{counts}\nWIDTH {width}\nHEIGHT 1\n"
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
        refused(tmp_path / name, *words)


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
    refused(path, *words)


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
    refused(path, *words)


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
    refused(tmp_path / "bad.pts", "line 3")
    (tmp_path / "nan.xyz").write_bytes(b"1 2 3\nnan 5 6\n")
    refused(tmp_path / "nan.xyz", "non-finite coordinates")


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
    refused(path, *words)


def test_obj_with_texture_references_and_colours_is_read(tmp_path):
    path = tmp_path / "mesh.obj"
    path.write_bytes(
        b"# mesh\no thing\nv 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nvt 0 0\nvn 0 0 1\nf 1/1/1 "
        b"2/1/1 3/1/1\n"
    )
    scan = scanlib.load_scan(path)
    assert scan.is_mesh and len(scan.faces) == 1


def test_existing_messages_are_kept(tmp_path):
    refused(tmp_path / "nope.ply", "scan file not found")
    (tmp_path / "scan.las").write_bytes(b"LASF")
    refused(tmp_path / "scan.las", "unknown scan type '.las'")
    flat = tmp_path / "flat.ply"
    flat.write_bytes(ply_header(3, "ascii", faces=1) + b"0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n")
    refused(flat, "all triangles are degenerate")


def test_cli_prints_one_line_for_bad_scans(tmp_path, plates_h5, capfd):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(ply_header(2_000_000_000) + b"\0" * 12)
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
