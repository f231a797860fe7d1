"""Property-based tests (Hypothesis) of the readers lfsynth's core owns: PFM, parameters.cfg,
image headers, JSON documents and lfsynth HDF5 attributes.

For any input a reader either returns a value that satisfies its contract or raises
InputError naming the file; nothing else escapes. (The capture and scan readers have theirs in
test_capture_hardening_*.py and test_scan_hardening.py.)
"""

from __future__ import annotations

import struct
import zlib

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import lfsynth
from lfsynth import CameraGrid, InputError
from lfsynth.core.images import image_header, read_image
from lfsynth.core.jsontext import parse_json
from lfsynth.core.pfm import read_pfm, write_pfm
from lfsynth.interop.hci2016 import read_cfg
from lfsynth.simulation.testpattern import write_test_pattern

EXAMPLES = settings(
    max_examples=50,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@EXAMPLES
@given(
    image=hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=12),
        elements=st.floats(width=32, allow_nan=True),
    ),
    little=st.booleans(),
    colour=st.booleans(),
)
def test_pfm_round_trips_bit_exactly(tmp_path, image, little, colour):
    image = np.repeat(image[..., None], 3, axis=2) if colour else image
    path = tmp_path / "x.pfm"
    write_pfm(path, image, little_endian=little)
    back = read_pfm(path)
    assert back.dtype == np.float32 and back.shape == image.shape
    np.testing.assert_array_equal(back.view(np.uint32), image.view(np.uint32))


@EXAMPLES
@given(
    data=st.binary(max_size=300),
    header=st.sampled_from(
        [b"", b"Pf\n", b"PF\n", b"Pf\n4 3\n", b"Pf\n4 3\n-1\n", b"PF\n2 2\n1.0\n"]
    ),
)
def test_pfm_reader_returns_a_consistent_image_or_input_error(tmp_path, data, header):
    path = tmp_path / "x.pfm"
    path.write_bytes(header + data)
    try:
        image = read_pfm(path)
    except InputError as exc:
        assert exc.path == str(path) and "\n" not in exc.problem
        return
    channels = 1 if image.ndim == 2 else image.shape[2]
    assert image.dtype == np.float32 and image.size * 4 == len(header + data) - _header_bytes(
        header + data
    )
    assert channels in (1, 3)


def _header_bytes(data: bytes) -> int:
    """Bytes of the three header lines and the ``#`` comment lines before them."""
    pos, lines = 0, 0
    while lines < 3:
        end = data.index(b"\n", pos)
        lines += not data[pos:end].strip().startswith(b"#")
        pos = end + 1
    return pos


CFG = """[intrinsics]
focal_length_mm = {f}
image_resolution_x_px = {x}
image_resolution_y_px = {y}
sensor_size_mm = {s}

[extrinsics]
num_cams_x = {n}
num_cams_y = {n}
baseline_mm = {b}
focus_distance_m = {z}
center_cam_x_m = 0
center_cam_y_m = 0
center_cam_z_m = 0
center_cam_rx_rad = 0
center_cam_ry_rad = 0
center_cam_rz_rad = 0
"""
numbers = st.one_of(
    st.integers(-(10**6), 10**9).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["", "abc", "1e400", "-0", "0x10", "%(x)s"]),
)


@EXAMPLES
@given(f=numbers, x=numbers, y=numbers, s=numbers, n=numbers, b=numbers, z=numbers)
def test_cfg_values_give_a_valid_camera_or_input_error(tmp_path, f, x, y, s, n, b, z):
    path = tmp_path / "parameters.cfg"
    path.write_text(CFG.format(f=f, x=x, y=y, s=s, n=n, b=b, z=z))
    try:
        _, values = read_cfg(path)
        camera = CameraGrid.from_hci2016(values)
    except InputError as exc:
        assert exc.path == str(path)
        return
    except (
        ValueError
    ):  # the camera model refuses what the cfg allows (e.g. a grid beyond the limit)
        return
    assert camera.V >= 1 and camera.width >= 1 and camera.focal_length_px > 0


def _png(width: int, height: int, depth: int, colour: int, body: bytes) -> bytes:
    def chunk(kind, data):
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(body))
        + chunk(b"IEND", b"")
    )


@EXAMPLES
@given(
    width=st.integers(0, 2**31 - 1),
    height=st.integers(0, 2**31 - 1),
    depth=st.sampled_from([1, 2, 7, 8, 16]),
    colour=st.integers(0, 7),
    body=st.binary(max_size=64),
)
def test_png_headers_are_checked_before_decoding(tmp_path, width, height, depth, colour, body):
    path = tmp_path / "x.png"
    path.write_bytes(_png(width, height, depth, colour, body))
    try:
        image = read_image(path)
    except InputError as exc:
        assert exc.path == str(path) and "\n" not in exc.problem
        return
    assert image.shape[:2] == image_header(path)[:2] == (height, width)
    assert width * height <= lfsynth.core.limits.MAX_PIXELS


@EXAMPLES
@given(
    doc=st.recursive(
        st.none()
        | st.booleans()
        | st.integers()
        | st.floats(allow_nan=False)
        | st.text(max_size=8),
        lambda inner: (
            st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4)
        ),
        max_leaves=30,
    ),
    depth=st.integers(0, 200),
)
def test_json_is_parsed_or_refused_by_nesting(doc, depth):
    import json

    text = "[" * depth + json.dumps(doc) + "]" * depth
    try:
        parsed = parse_json(text, "doc.json", expect=None)
    except InputError as exc:
        assert "nested deeper" in exc.problem
        return
    unwrapped = parsed
    for _ in range(depth):
        unwrapped = unwrapped[0]
    assert unwrapped == doc


@pytest.fixture(scope="module")
def base_h5(tmp_path_factory):
    path = tmp_path_factory.mktemp("props") / "base.h5"
    write_test_pattern(
        str(path),
        CameraGrid(grid=(2, 3), resolution=(8, 12), baseline_m=(0.01, 0.01), focus_distance_m=2.0),
    )
    return path


attribute_values = st.one_of(
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12).filter(lambda t: "\x00" not in t),
    st.binary(max_size=12).filter(lambda b: b"\x00" not in b),
    hnp.arrays(
        st.sampled_from([np.int64, np.float64, np.uint8]), hnp.array_shapes(max_dims=2, max_side=5)
    ),
)


@EXAMPLES
@given(
    where=st.sampled_from(
        [
            ("/", "lfsynth_format"),
            ("/", "complete"),
            ("camera", "grid"),
            ("camera", "resolution"),
            ("camera", "baseline_m"),
            ("camera", "focus_distance_m"),
            ("camera", "world_from_center"),
            ("gt", "reference_view"),
            ("gt/labels", "names"),
            ("gt/material", "classes"),
            ("gt/depth", "coverage"),
        ]
    ),
    value=attribute_values,
)
def test_any_attribute_value_opens_or_gives_input_error(tmp_path, base_h5, where, value):
    path = tmp_path / "x.h5"
    path.write_bytes(base_h5.read_bytes())
    with h5py.File(path, "r+") as f:
        if where[0] in f or where[0] == "/":
            f[where[0]].attrs[where[1]] = value
    try:
        with lfsynth.open(path) as lf:
            lf.view(0, 0)
            lf.label_names, lf.material_classes, lf.layers  # noqa: B018
            for name in lf.gt_names():
                lf.gt(name)
    except InputError as exc:
        assert exc.path == str(path) and "\n" not in exc.problem
