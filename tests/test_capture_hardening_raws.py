"""Plenoptic raw readers against untrusted input: LFP containers (frame metadata, tables of
contents, packing) and PNG / float raws that declare a huge image or hold non-finite values.

Every bad file must give one :class:`InputError` naming the file and the problem, before
anything is decoded or allocated for a declared size, never a traceback and never a hang.
"""

from __future__ import annotations

import json
import resource
import struct
import time
import zlib

import numpy as np
import pytest
from helpers_capture_hardening import PROPERTY, one_line_error
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lfsynth.capture import lfp
from lfsynth.capture.lytro import read_raw
from lfsynth.capture.raytrix import read_raytrix_image, write_calibration
from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.simulation.raytrix import calibration_for

LFM, LFC = b"\x89LFM\r\n\x1a\n", b"\x89LFC\r\n\x1a\n"


# ----- LFP containers -------------------------------------------------------------------------
def _frame_meta(width=4, height=4, bits=12, black=0, white=4095) -> dict:
    return {
        "image": {
            "width": width,
            "height": height,
            "rawDetails": {
                "pixelPacking": {"bitsPerPixel": bits},
                "pixelFormat": {"black": black, "white": white},
            },
        }
    }


def _write_lfp(path, meta, raw: bytes | None = None):
    """An LFP with ``meta`` as frame metadata (a dict, or the raw JSON text as bytes)."""
    raw = (
        lfp.pack_raw(np.arange(16, dtype=np.uint16).reshape(4, 4) * 200, 12) if raw is None else raw
    )
    if isinstance(meta, dict):
        return lfp.write_lfp(path, raw, meta)
    return _container(path, [(LFM, meta), (LFC, raw)], toc_names=("metadataRef", "imageRef"))


def _container(path, sections, toc=None, toc_names=()):
    """An LFP of ``sections`` [(magic, data)], the first preceded by a table of contents that
    names them by ``toc_names`` (or the raw ``toc`` bytes)."""
    refs = [lfp.reference_of(data) for _, data in sections]
    if toc is None:
        toc = json.dumps(
            {"picture": {"frameArray": [{"frame": dict(zip(toc_names, refs))}]}}
        ).encode()
    blob = (
        lfp.FILE_MAGIC
        + b"\x00\x00\x00\x01\x00\x00\x00\x00"
        + lfp.section_bytes(LFM, toc, lfp.reference_of(toc))
    )
    for (magic, data), ref in zip(sections, refs):
        blob += lfp.section_bytes(magic, data, ref)
    path.write_bytes(blob)
    return str(path)


@pytest.mark.parametrize(
    "change, problem",
    [
        ({"width": "abc"}, "width is 'abc' (an integer expected)"),
        ({"width": -240}, "both must be positive integers"),
        ({"height": 0}, "both must be positive integers"),
        ({"width": 4.5}, "width is 4.5 (an integer expected)"),
        ({"width": True}, "width is True (an integer expected)"),
        ({"height": [4]}, "height is [4] (an integer expected)"),
        ({"width": 2**20, "height": 2**20}, "more than the limit"),
        ({"width": 10**400}, "an integer expected"),
        ({"bits": "12"}, "bitsPerPixel is '12'"),
        ({"bits": 14}, "unknown pixel packing"),
        ({"black": "abc"}, "black level is 'abc'"),
        ({"white": float("nan")}, "white level is nan"),
        ({"white": float("inf")}, "white level is inf"),
        ({"black": {"r": 0, "b": "x"}}, "black level is"),
        ({"black": {}}, "black level is {}"),
        ({"white": [4095]}, "white level is [4095]"),
    ],
)
def test_bad_frame_metadata_is_an_input_error(tmp_path, change, problem):
    path = _write_lfp(tmp_path / "bad.lfp", _frame_meta(**change))
    with pytest.raises(InputError) as info:
        read_raw(path, bayer="none")
    assert (
        info.value.path == path
        and problem in info.value.problem
        and len(info.value.problem.splitlines()) == 1
    )


def test_integer_valued_floats_and_dict_levels_are_read(tmp_path):
    path = _write_lfp(
        tmp_path / "ok.lfp",
        _frame_meta(
            width=4.0,
            height=4.0,
            bits=12.0,
            black={"r": 100, "gr": 100.0, "gb": 100, "b": 100},
            white={"r": 3100},
        ),
    )
    raw = read_raw(path, bayer="none")
    assert raw.image.shape == (4, 4)
    assert np.allclose(raw.image * 3000 + 100, np.maximum(np.arange(16).reshape(4, 4) * 200, 100))


def test_bad_frame_metadata_is_one_cli_line(tmp_path, capsys):
    path = _write_lfp(tmp_path / "abc.lfp", _frame_meta(width="abc"))
    one_line_error(
        ["capture", "lytro", path, "--white", path, "-o", str(tmp_path / "o.h5")],
        capsys,
        path,
        "width is 'abc'",
    )


@pytest.mark.parametrize("where", ["toc", "meta"])
def test_deeply_nested_json_sections_are_refused(tmp_path, where):
    deep = b"[" * 100_000 + b"]" * 100_000
    if where == "toc":
        path = _container(tmp_path / "deep.lfp", [(LFM, b"{}")], toc=deep)
    else:
        path = _write_lfp(tmp_path / "deep.lfp", deep)
    with pytest.raises(InputError, match="nested deeper than 64 levels") as info:
        read_raw(path)
    assert info.value.path == path


@pytest.mark.parametrize(
    "toc, problem",
    [
        (b"\xff\xfe", "not UTF-8"),
        (b"{'a': 1}", "not valid JSON"),
        (b"[1, 2]", "JSON of type list, expected dict"),
        (json.dumps({"imageRef": ["x"], "metadataRef": "y"}).encode(), "names a section by a list"),
        (
            json.dumps({"imageRef": {"a": 1}, "metadataRef": "y"}).encode(),
            "names a section by a dict",
        ),
        (
            json.dumps({"imageRef": "sha1-00", "metadataRef": "sha1-00"}).encode(),
            "which the file does not contain",
        ),
    ],
)
def test_bad_tables_of_contents(tmp_path, toc, problem):
    path = _container(tmp_path / "toc.lfp", [(LFM, b"{}")], toc=toc)
    with pytest.raises(InputError, match=problem):
        read_raw(path)


def test_all_frame_metadata_is_checked_before_unpacking(tmp_path):
    path = _write_lfp(tmp_path / "short.lfp", _frame_meta(black="abc"), raw=b"")
    with pytest.raises(InputError, match="black level is 'abc'"):
        read_raw(path)


def test_frame_metadata_of_another_json_type_is_refused(tmp_path):
    path = _write_lfp(tmp_path / "list.lfp", b"[1, 2, 3]")
    with pytest.raises(InputError, match="JSON of type list, expected dict"):
        read_raw(path)


def test_find_key_is_iterative_and_depth_bounded():
    deep: dict = {}
    node = deep
    for _ in range(100_000):  # far beyond the interpreter's recursion limit
        node["next"] = {}
        node = node["next"]
    node["width"] = 7
    assert lfp.find_key(deep, "width") is None  # below MAX_NESTING: not searched
    assert lfp.find_key(deep, "width", max_depth=200_000) == 7
    doc = {"a": [{"width": None}, {"b": {"width": 3}}], "width2": 1, "c": {"width": 4}}
    assert lfp.find_key(doc, "width") == 3  # depth first, in document order, skipping nulls
    assert lfp.find_key({"width": 0, "x": {"width": 5}}, "width") == 0
    assert lfp.find_key([1, "width", None], "width") is None


def test_lfp_files_beyond_the_size_bound_are_refused_unread(tmp_path, monkeypatch):
    path = _write_lfp(tmp_path / "big.lfp", _frame_meta())
    monkeypatch.setattr(limits, "MAX_PIXELS", 16)
    monkeypatch.setattr(lfp, "METADATA_BYTES", 100)
    with pytest.raises(
        InputError, match=r"LFP file of .* is larger than the .* such a file may hold"
    ):
        lfp.read_lfp(path)


def test_unpack_raw_checks_the_size_before_allocating():
    with pytest.raises(InputError, match="both must be positive integers"):
        lfp.unpack_raw(b"\x00" * 12, -4, -2, 12)  # -4 x -2 = 8 pixels, not an image
    with pytest.raises(InputError, match="more than the limit"):
        lfp.unpack_raw(b"\x00" * 12, 2**20, 2**20, 12)
    with pytest.raises(InputError, match=r"a 12-bit 4x6 px \(height x width\) image needs 36"):
        lfp.unpack_raw(b"\x00" * 12, 6, 4, 12)


@PROPERTY
@given(st.sampled_from([10, 12]), st.integers(1, 6), st.integers(1, 6), st.data())
def test_pack_unpack_round_trips(bits, height, quarter_width, data):
    width = 4 * quarter_width
    values = data.draw(hnp.arrays(np.uint16, (height, width), elements=st.integers(0, 2**bits - 1)))
    packed = lfp.pack_raw(values, bits)
    assert len(packed) == height * width * bits // 8
    assert np.array_equal(lfp.unpack_raw(packed, width, height, bits), values)


@PROPERTY
@given(
    st.binary(max_size=64),
    st.integers(-5, 20),
    st.integers(-5, 20),
    st.sampled_from([8, 10, 12, 16]),
)
def test_unpack_raw_returns_the_image_or_an_input_error(data, width, height, bits):
    try:
        out = lfp.unpack_raw(data, width, height, bits)
    except InputError as exc:
        assert len(exc.problem.splitlines()) == 1
    else:
        assert out.shape == (height, width) and out.dtype == np.uint16


SECTION = st.tuples(
    st.sampled_from([LFM, LFC, b"\x89LFX\r\n\x1a\n", b"\x00" * 8]),
    st.one_of(st.integers(0, 64), st.integers(0, 2**32 - 1)),
    st.binary(max_size=90),
    st.binary(max_size=64),
).map(lambda s: s[0] + b"\x00" * 4 + struct.pack(">I", s[1]) + s[2] + s[3])
HEADER = st.integers(0, 40).map(
    lambda n: lfp.FILE_MAGIC + b"\x00\x00\x00\x01" + struct.pack(">I", n)
)


@PROPERTY
@given(
    st.one_of(
        st.binary(max_size=300),
        st.tuples(HEADER, st.lists(SECTION, max_size=4)).map(lambda t: t[0] + b"".join(t[1])),
    )
)
def test_arbitrary_bytes_parse_or_raise_input_error(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp("fuzz") / "x.lfp"
    path.write_bytes(blob)
    try:
        doc = lfp.read_lfp(str(path))
    except InputError as exc:
        assert exc.path == str(path) and len(exc.problem.splitlines()) == 1
    else:
        assert isinstance(doc.toc, dict)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats() | st.text(max_size=6),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)
FRAME_KEYS = ("width", "height", "bitsPerPixel", "black", "white", "upperLeftPixel")


@PROPERTY
@given(
    st.fixed_dictionaries({}, optional={k: JSON | st.integers(-8, 8) for k in FRAME_KEYS}),
    st.binary(max_size=40),
)
def test_arbitrary_frame_metadata_reads_or_raises_input_error(tmp_path_factory, meta, raw):
    path = _write_lfp(tmp_path_factory.mktemp("fuzz") / "x.lfp", {"image": meta}, raw=raw)
    try:
        out = read_raw(path)
    except InputError as exc:
        assert exc.path == path and len(exc.problem.splitlines()) == 1
    else:
        assert out.image.dtype == np.float32 and np.isfinite(out.image).all()


# ----- PNG raws that declare a huge image -----------------------------------------------------
def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data))
        + kind
        + data
        + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def _bomb_png(path, height=30000, width=30000):
    """A PNG of a few dozen bytes whose IHDR (correct CRC) declares ``height × width`` grey
    pixels."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", zlib.compress(b"\x00" * 64))
        + _png_chunk(b"IEND", b"")
    )
    return str(path)


@pytest.mark.parametrize("reader", [read_raytrix_image, read_raw], ids=["raytrix", "lytro"])
def test_png_raws_declaring_huge_images_are_refused_before_decoding(tmp_path, reader):
    path = _bomb_png(tmp_path / "bomb.png")
    assert (tmp_path / "bomb.png").stat().st_size < 100
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    with pytest.raises(
        InputError, match=r"30000x30000 px \(height x width\) is 900 MP, more than the limit"
    ) as info:
        reader(path)
    assert time.perf_counter() - start < 0.5 and info.value.path == path
    assert (
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak < 100 * 1024
    )  # KiB: nothing near 900 MB decoded


def test_png_bombs_are_one_cli_line(tmp_path, capsys):
    bomb = _bomb_png(tmp_path / "bomb.png")
    calib = write_calibration(
        tmp_path / "calib.xml", calibration_for(20.0, 0.25, np.random.default_rng(0))
    )
    one_line_error(
        ["capture", "raytrix", bomb, "--calib", calib, "-o", str(tmp_path / "o.h5")],
        capsys,
        bomb,
        "more than the limit",
    )
    one_line_error(
        ["capture", "lytro", bomb, "--white", bomb, "-o", str(tmp_path / "o.h5")],
        capsys,
        bomb,
        "more than the limit",
    )


def test_float_raws_with_non_finite_values_are_refused(tmp_path):
    import cv2

    image = np.full((8, 8), 0.5, np.float32)
    image[3, 3] = np.nan
    path = str(tmp_path / "nan.tif")
    assert cv2.imwrite(path, image)
    for reader in (read_raytrix_image, read_raw):
        with pytest.raises(InputError, match="non-finite values"):
            reader(path)
