"""Plenoptic and gantry capture readers against untrusted input: LFP containers, Raytrix
calibration XML, PNG raws, rig manifests, calibration JSON and board specs.

Every bad file must give one :class:`InputError` naming the file and the problem, before
anything is decoded or allocated for a declared size, never a traceback and never a hang.
"""

from __future__ import annotations

import json
import math
import resource
import struct
import time
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lfsynth.capture import lfp
from lfsynth.capture.calibrate import Calibration, parse_board
from lfsynth.capture.lytro import read_raw
from lfsynth.capture.raytrix import (
    RaytrixCalibration,
    read_calibration,
    read_raytrix_image,
    write_calibration,
)
from lfsynth.capture.rig import Rig, load_rig
from lfsynth.cli.main import main
from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.core.images import write_image
from lfsynth.simulation.raytrix import calibration_for

PROPERTY = settings(
    max_examples=50,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
LFM, LFC = b"\x89LFM\r\n\x1a\n", b"\x89LFC\r\n\x1a\n"


def _one_line_error(argv, capsys, named: str, problem: str) -> str:
    """Run the CLI; assert exit 2 and one ``lfsynth: error:`` line naming ``named`` and ``problem``."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and err[0].startswith("lfsynth: error:")
        and named in err[0]
        and problem in err[0]
    ), err
    return err[0]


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
    _one_line_error(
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
    """A PNG of a few dozen bytes whose IHDR (correct CRC) declares ``height × width`` grey pixels."""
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
    _one_line_error(
        ["capture", "raytrix", bomb, "--calib", calib, "-o", str(tmp_path / "o.h5")],
        capsys,
        bomb,
        "more than the limit",
    )
    _one_line_error(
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


# ----- Raytrix calibration XML ----------------------------------------------------------------
@pytest.fixture
def calib_xml(tmp_path):
    """The text of a valid three-type calibration XML."""
    path = write_calibration(
        tmp_path / "good.xml", calibration_for(20.0, 0.25, np.random.default_rng(0))
    )
    with open(path, encoding="utf-8") as fh:
        return fh.read()


def _replace_field(text: str, field: str, value: str, count: int = 1) -> str:
    """``text`` with the first ``count`` ``<field>…</field>`` holding ``value``."""
    import re

    # a function as replacement: the value is literal text (a generated backslash is no group reference)
    return re.sub(
        rf"<{field}(\s[^>]*)?>[^<]*</{field}>",
        lambda m: f"<{field}{m.group(1) or ''}>{value}</{field}>",
        text,
        count=count,
    )


@pytest.mark.parametrize(
    "field, value, problem",
    [
        ("diameter", "nan", "<diameter> is 'nan' (a finite number expected)"),
        ("diameter", "inf", "<diameter> is 'inf'"),
        ("rotation", "-Infinity", "<rotation> is '-Infinity'"),
        ("x", "1e999", "<offset/x> is '1e999'"),
        ("diameter", "twenty", "<diameter> is not a number: 'twenty'"),
        (
            "diameter",
            "1e308",
            "<diameter> 1e+308 px is too large (one micro-image would exceed the pixel limit",
        ),
        ("min", "nan", "<lens_type/depth_range/min> is 'nan'"),
    ],
)
def test_non_finite_numbers_are_refused_naming_the_field(
    tmp_path, calib_xml, field, value, problem
):
    bad = tmp_path / "bad.xml"
    bad.write_text(_replace_field(calib_xml, field, value))
    with pytest.raises(InputError) as info:
        read_calibration(bad)
    assert info.value.path == str(bad) and problem in info.value.problem


def test_nan_diameter_is_blamed_on_the_calibration_not_the_raw(tmp_path, calib_xml, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text(_replace_field(calib_xml, "diameter", "nan"))
    raw = tmp_path / "raw.png"
    write_image(raw, np.zeros((64, 64, 3), np.uint8))
    _one_line_error(
        ["capture", "raytrix", str(raw), "--calib", str(bad), "-o", str(tmp_path / "o.h5")],
        capsys,
        "bad.xml",
        "<diameter> is 'nan'",
    )


def _lens_type_xml(
    calib_xml: str, offset_x: str = "0.0", low: str = "1.8", high: str = "3.0"
) -> str:
    start = calib_xml.index("<lens_type")
    end = calib_xml.index("</lens_type>", start)
    node = _replace_field(
        _replace_field(_replace_field(calib_xml[start:end], "x", offset_x), "min", low), "max", high
    )
    return calib_xml[:start] + node + calib_xml[end:]


@pytest.mark.parametrize(
    "offset_x, low, high, problem",
    [
        ("0.5", "1.8", "3.0", "<lens_type/offset/x> is 0.5 (an integer lattice index expected)"),
        ("0.0", "0", "3.0", "depth_range> is 0..3"),
        ("0.0", "-1", "3.0", "depth_range> is -1..3"),
        ("0.0", "3.0", "3.0", "depth_range> is 3..3"),
        ("0.0", "4.0", "3.0", "virtual depths 0 < min < max expected"),
        ("0.0", "1e-320", "3.0", "virtual depths 0 < min < max expected"),
    ],
)
def test_lens_type_offsets_and_depth_ranges(tmp_path, calib_xml, offset_x, low, high, problem):
    bad = tmp_path / "bad.xml"
    bad.write_text(_lens_type_xml(calib_xml, offset_x, low, high))
    with pytest.raises(InputError) as info:
        read_calibration(bad)
    assert problem in info.value.problem, info.value.problem


def test_integer_valued_lens_offsets_are_read(tmp_path, calib_xml):
    good = tmp_path / "good2.xml"
    good.write_text(_lens_type_xml(calib_xml, "0", "1.8", "3.0"))
    assert read_calibration(good).types[0].offset == (0, 0)


def test_calibration_xml_beyond_the_size_bound_is_refused(tmp_path, calib_xml, monkeypatch):
    from lfsynth.capture import raytrix_calibration

    path = tmp_path / "big.xml"
    path.write_text(calib_xml)
    monkeypatch.setattr(raytrix_calibration, "MAX_XML_BYTES", 100)
    with pytest.raises(InputError, match="is larger than the .* such a file may hold"):
        read_calibration(path)


def test_external_entities_are_not_expanded(tmp_path, calib_xml):
    secret = tmp_path / "diameter.txt"
    secret.write_text("20.0")
    for target in (secret.as_uri(), "file:///etc/passwd"):
        doctype = f'<!DOCTYPE RayCalibData [<!ENTITY x SYSTEM "{target}">]>\n'
        body = _replace_field(calib_xml, "diameter", "&x;")
        bad = tmp_path / "external.xml"
        bad.write_text(body.replace("<RayCalibData", doctype + "<RayCalibData", 1))
        with pytest.raises(InputError, match="not an XML file") as info:
            read_calibration(bad)
        assert "root:" not in info.value.problem


def test_entity_expansion_and_deep_nesting_are_refused_quickly(tmp_path):
    levels = "".join(f'<!ENTITY l{i} "{("&l%d;" % (i - 1)) * 10}">' for i in range(1, 10))
    laughs = tmp_path / "laughs.xml"
    laughs.write_text(
        f'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY l0 "lol">{levels}]><r><diameter>&l9;</diameter></r>'
    )
    deep = tmp_path / "deep.xml"
    deep.write_text("<r>" + "<a>" * 100_000 + "</a>" * 100_000 + "</r>")
    start = time.perf_counter()
    with pytest.raises(InputError, match="not an XML file"):
        read_calibration(laughs)
    with pytest.raises(InputError, match="XML nested deeper than 64 levels"):
        read_calibration(deep)
    assert time.perf_counter() - start < 2.0


def test_too_many_lens_types_and_too_short_bases_are_refused(tmp_path, calib_xml):
    start, end = (
        calib_xml.index("<lens_type"),
        calib_xml.rindex("</lens_type>") + len("</lens_type>"),
    )
    many = tmp_path / "many.xml"
    many.write_text(calib_xml[:end] + calib_xml[start:end] + calib_xml[end:])
    with pytest.raises(InputError, match="6 <lens_type> entries"):
        read_calibration(many)
    from dataclasses import replace

    short = replace(
        calibration_for(20.0, 0.0, np.random.default_rng(0)),
        base_x=(0.05, 0.0),
        base_y=(0.025, 0.05 * math.sqrt(3) / 2),
    )
    with pytest.raises(InputError, match="too short"):
        read_calibration(write_calibration(tmp_path / "short.xml", short))


XML_TEXT = st.one_of(
    st.text(max_size=12),
    st.sampled_from(
        ["nan", "inf", "-0", "1e308", "1e-320", "3", "0.5", "&x;", "<a>", "]]>", "\x00"]
    ),
    st.floats().map(repr),
    st.integers(-10, 10).map(str),
)


@PROPERTY
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["diameter", "rotation", "x", "y", "min", "max"]),
            XML_TEXT,
            st.integers(1, 4),
        ),
        max_size=4,
    )
)
def test_mutated_calibration_xml_reads_or_raises_input_error(tmp_path_factory, calib_xml, edits):
    text = calib_xml
    for field, value, count in edits:
        text = _replace_field(text, field, value, count)
    path = tmp_path_factory.mktemp("fuzz") / "c.xml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        calib = read_calibration(path)
    except InputError as exc:
        assert exc.path == str(path) and len(exc.problem.splitlines()) == 1
    else:
        numbers = (
            calib.diameter_px,
            calib.rotation_rad,
            *calib.offset_xy,
            *calib.base_x,
            *calib.base_y,
        )
        assert isinstance(calib, RaytrixCalibration) and all(math.isfinite(v) for v in numbers)
        assert all(
            0 < t.depth_min < t.depth_max and all(isinstance(a, int) for a in t.offset)
            for t in calib.types
        )


@PROPERTY
@given(
    st.one_of(
        st.binary(max_size=200),
        st.text(max_size=200).map(
            lambda t: ("<RayCalibData>" + t).encode("utf-8", "surrogatepass")
        ),
    )
)
def test_arbitrary_xml_text_raises_only_input_error(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp("fuzz") / "c.xml"
    path.write_bytes(blob)
    with pytest.raises(InputError):
        read_calibration(path)


# ----- rig manifests ----------------------------------------------------------------------------
def _manifest(
    tmp_path,
    grid: str = "rows = 1\ncols = 2\nstep_mm = [10, 10]",
    images: str = 'pattern = "v{index}.png"',
    extra: str = "",
    write=True,
):
    if write:
        for i in range(2):
            write_image(tmp_path / f"v{i}.png", np.zeros((4, 4, 3), np.uint8))
    path = tmp_path / "rig.toml"
    path.write_text(f"[grid]\n{grid}\n\n[images]\n{images}\n{extra}")
    return path


@pytest.mark.parametrize(
    "grid, problem",
    [
        (
            'rows = "2"\ncols = 2\nstep_mm = [10, 10]',
            "[grid] rows is '2' (a positive integer expected)",
        ),
        ("rows = true\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is True"),
        ("rows = 1.5\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is 1.5"),
        ("rows = -1\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is -1"),
        ("rows = nan\ncols = 2\nstep_mm = [10, 10]", "[grid] rows is nan"),
        ("cols = 2\nstep_mm = [10, 10]", "[grid] rows is None"),
        (
            "rows = 1\ncols = 2\nstep_mm = [-10, 10]",
            "step_mm is [-10, 10] (two finite positive numbers, mm, expected)",
        ),
        ("rows = 1\ncols = 2\nstep_mm = [nan, 10]", "step_mm is [nan, 10]"),
        ("rows = 1\ncols = 2\nstep_mm = [inf, 10]", "step_mm is [inf, 10]"),
        ('rows = 1\ncols = 2\nstep_mm = "10,10"', "step_mm is '10,10'"),
        ('rows = 1\ncols = 2\nstep_mm = ["10", 10]', "step_mm is ['10', 10]"),
        ("rows = 1\ncols = 2\nstep_mm = [10, 10, 10]", "step_mm is [10, 10, 10]"),
        ("rows = 1\ncols = 2\nstep_mm = [10, 10]\norder = 3", "unknown order 3"),
        (
            "rows = 100000\ncols = 100000\nstep_mm = [10, 10]",
            "10000000000 views, more than the limit of",
        ),
    ],
)
def test_bad_grids_name_the_manifest(tmp_path, grid, problem):
    path = _manifest(tmp_path, grid)
    start = time.perf_counter()
    with pytest.raises(InputError) as info:
        load_rig(path)
    assert info.value.path == str(path) and problem in info.value.problem, info.value.problem
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize(
    "images, extra, problem",
    [
        ('pattern = "v{index:>1000000000}.png"', "", "bad file pattern"),
        ('pattern = "v{index.__class__}.png"', "", "bad file pattern"),
        ('pattern = "v{index[0]}.png"', "", "bad file pattern"),
        ('pattern = "v{index!r}.png"', "", "bad file pattern"),
        ('pattern = "v{name}.png"', "", "bad file pattern"),
        ('pattern = "v{index.png"', "", "bad file pattern"),
        ("pattern = 5", "", "pattern is 5 (a file name template string expected)"),
        ('files = "v0.png"', "", "files must be a list of file names"),
        ('files = ["v0.png", 1]', "", "files must be a list of file names"),
        ('files = ["v0.png"]', "", "1 image files listed for a 1x2 grid"),
        ('files = ["v0.png", "v\\u0000.png"]', "", "is not a usable path"),
        (
            'pattern = "v{index}.png"\npositions_mm = [[0, 0], [1]]',
            "",
            "positions_mm must be 2 pairs",
        ),
        (
            'pattern = "v{index}.png"\npositions_mm = [[0, 0], ["a", 1]]',
            "",
            "positions_mm must be 2 pairs of numbers",
        ),
        ('pattern = "v{index}.png"\npositions_mm = [[0, 0], [nan, 1]]', "", "non-finite"),
        ('pattern = "v{index}.png"', '[rectify]\nfocus_m = "far"', "focus_m is 'far'"),
        ('pattern = "v{index}.png"', "[rectify]\nfocus_m = nan", "focus_m is nan"),
        (
            'pattern = "v{index}.png"',
            "[rectify]\nstage_from_camera = [[1, 0, 0], [0, 1], [0, 0, 1]]",
            "3x3 rotation",
        ),
        (
            'pattern = "v{index}.png"',
            '[rectify]\nstage_from_camera = [[1, 0, "x"], [0, 1, 0], [0, 0, 1]]',
            "3x3 rotation",
        ),
        ('pattern = "v{index}.png"', "[calibration]\nfile = 3", "[calibration] file is 3"),
        (
            'pattern = "v{index}.png"',
            '[stage_board]\nviews = [[0, 0.5, "v0.png"]]',
            "[stage_board] views must be",
        ),
        (
            'pattern = "v{index}.png"',
            '[stage_board]\nviews = "v0.png"',
            "[stage_board] views must be",
        ),
    ],
)
def test_bad_image_entries_name_the_manifest(tmp_path, images, extra, problem):
    path = _manifest(tmp_path, images=images, extra=extra)
    with pytest.raises(InputError) as info:
        load_rig(path)
    assert info.value.path == str(path) and problem in info.value.problem, info.value.problem


def test_non_tables_and_deep_toml_are_refused(tmp_path):
    path = _manifest(tmp_path)
    path.write_text('images = "pattern"\n[grid]\nrows = 1\ncols = 2\nstep_mm = [10, 10]\n')
    with pytest.raises(
        InputError, match=r"images = 'pattern' is not a table \(\[images\] expected\)"
    ):
        load_rig(path)
    path.write_text(
        'calibration = 3\n[grid]\nrows = 1\ncols = 2\nstep_mm = [10, 10]\n[images]\npattern = "v{index}.png"\n'
    )
    with pytest.raises(InputError, match=r"calibration = 3 is not a table"):
        load_rig(path)
    path.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(InputError, match="nested deeper than 64 levels"):
        load_rig(path)
    path.write_bytes(b"[grid]\nrows = 1 # \xff\n")
    with pytest.raises(InputError, match="malformed TOML"):
        load_rig(path)


def test_huge_manifests_and_patterns_are_refused(tmp_path, monkeypatch):
    from lfsynth.capture import rig

    path = _manifest(
        tmp_path,
        "rows = 64\ncols = 64\nstep_mm = [10, 10]",
        images=f'pattern = "{"v" * 100_000}{{index}}.png"',
    )
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"pattern of 100011 characters is too long"):
        load_rig(path)  # 4096 names of 100 kB each: 400 MB, were they built
    assert time.perf_counter() - start < 1.0
    monkeypatch.setattr(rig, "MAX_MANIFEST_BYTES", 50)
    with pytest.raises(InputError, match="rig manifest of .* is larger than"):
        load_rig(path)


def test_missing_images_are_named(tmp_path):
    path = _manifest(tmp_path, images='files = ["v0.png", "gone.png"]')
    with pytest.raises(InputError, match="image missing") as info:
        load_rig(path)
    assert info.value.path == str(tmp_path / "gone.png")


def test_the_grid_is_bounded_before_file_names_are_built(tmp_path, monkeypatch):
    from lfsynth.capture import rig

    built = []
    monkeypatch.setattr(rig, "grid_position", lambda *args: built.append(args) or (0, 0))
    path = _manifest(tmp_path, "rows = 5000\ncols = 5000\nstep_mm = [10, 10]", write=False)
    with pytest.raises(InputError, match="more than the limit"):
        load_rig(path)
    assert not built


TOML_VALUE = st.one_of(
    st.integers(-5, 5),
    st.floats(),
    st.booleans(),
    st.text(max_size=4),
    st.lists(st.floats(-50, 50) | st.integers(-3, 30), max_size=3),
)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(value) if isinstance(value, str) else str(value)


@PROPERTY
@given(
    TOML_VALUE,
    TOML_VALUE,
    TOML_VALUE,
    st.sampled_from(
        ['"v{index}.png"', '"v{row}{col}.png"', '"v{index:03d}.png"', '"{index:>9999}"', "4"]
    ),
)
def test_arbitrary_manifest_values_load_or_raise_input_error(
    tmp_path_factory, rows, cols, step, pattern
):
    folder = tmp_path_factory.mktemp("rig")
    write_image(folder / "v0.png", np.zeros((2, 2, 3), np.uint8))
    path = folder / "rig.toml"
    path.write_text(
        f"[grid]\nrows = {_toml(rows)}\ncols = {_toml(cols)}\nstep_mm = {_toml(step)}\n\n[images]\npattern = {pattern}\n"
    )
    try:
        rig = load_rig(path)
    except InputError as exc:
        assert len(exc.problem.splitlines()) == 1
    else:
        assert isinstance(rig, Rig) and rig.rows * rig.cols == len(rig.files)


# ----- calibration JSON and board specs ---------------------------------------------------------
def _calibration_doc(**change) -> dict:
    doc = {
        "K": [[20.0, 0, 7.5], [0, 20.0, 5.5], [0, 0, 1]],
        "dist": [0.0] * 5,
        "image_size": [16, 12],
        "rms": 0.1,
        "std_intrinsics": [0.0] * 9,
        "images": 5,
        "board": "chessboard:9x6:25",
    }
    doc.update(change)
    return doc


def test_calibration_round_trips(tmp_path):
    calib = Calibration(**{**_calibration_doc(), "image_size": (16, 12)})
    assert Calibration.load(calib.save(str(tmp_path / "c.json"))) == calib


@pytest.mark.parametrize(
    "text, problem",
    [
        (
            json.dumps(_calibration_doc(K=[[1, 0, 0], [0, 1, 0]])),
            "K is not a 3x3 matrix of finite numbers",
        ),
        (
            json.dumps(_calibration_doc(K=[[float("nan"), 0, 0], [0, 1, 0], [0, 0, 1]])),
            "K is not a 3x3 matrix of finite numbers",
        ),
        (
            json.dumps(_calibration_doc(K=[["20", 0, 0], [0, 1, 0], [0, 0, 1]])),
            "K is not a 3x3 matrix of finite numbers",
        ),
        (
            json.dumps(_calibration_doc(K=[[-20, 0, 0], [0, 20, 0], [0, 0, 1]])),
            "focal lengths -20, 20 px (positive expected)",
        ),
        (json.dumps(_calibration_doc(K="eye")), "K is not a 3x3 matrix"),
        (
            json.dumps(_calibration_doc(dist=[0.0, float("inf"), 0, 0, 0])),
            "dist is not 4, 5, 8, 12, 14 finite numbers",
        ),
        (json.dumps(_calibration_doc(dist=[0.0, 0.0, 0.0])), "dist is not"),
        (
            json.dumps(_calibration_doc(image_size=[0, 12])),
            "image_size is not two positive integers",
        ),
        (
            json.dumps(_calibration_doc(image_size=[16.5, 12])),
            "image_size is not two positive integers",
        ),
        (
            json.dumps(_calibration_doc(image_size=["16", 12])),
            "image_size is not two positive integers",
        ),
        (
            json.dumps(_calibration_doc(image_size=[16, 12, 3])),
            "image_size is not two positive integers",
        ),
        (json.dumps(_calibration_doc(rms="low")), "rms is 'low'"),
        (json.dumps(_calibration_doc(images=-1)), "images is -1"),
        (json.dumps(_calibration_doc(board=None)), "board is not a board spec string"),
        (json.dumps(_calibration_doc(extra=1)), "unknown extra"),
        (json.dumps({k: v for k, v in _calibration_doc().items() if k != "K"}), "missing K"),
        ("[" * 100_000 + "]" * 100_000, "nested deeper than 64 levels"),
        ("[1, 2]", "JSON of type list, expected dict"),
        ("{not json", "is not valid JSON"),
        ("\udcff", "not UTF-8"),
    ],
)
def test_bad_calibration_files_name_the_file(tmp_path, text, problem):
    path = tmp_path / "c.json"
    path.write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(InputError) as info:
        Calibration.load(str(path))
    assert info.value.path == str(path) and problem in info.value.problem, info.value.problem


def test_calibration_files_beyond_the_size_bound_and_missing_ones(tmp_path, monkeypatch, capsys):
    from lfsynth.capture import calibrate

    path = tmp_path / "c.json"
    path.write_text(json.dumps(_calibration_doc()))
    monkeypatch.setattr(calibrate, "MAX_CALIBRATION_BYTES", 50)
    with pytest.raises(InputError, match="is larger than the .* such a file may hold"):
        Calibration.load(str(path))
    with pytest.raises(InputError, match="calibration file not found"):
        Calibration.load(str(tmp_path / "none.json"))
    rig = _manifest(tmp_path)
    _one_line_error(
        ["capture", "gantry", str(rig), "--calibration", str(path), "-o", str(tmp_path / "o.h5")],
        capsys,
        str(path),
        "such a file may hold",
    )


@pytest.mark.parametrize(
    "spec, problem",
    [
        (
            "charuco:7x5:40:50:DICT_5X5_100",
            "marker of 50 mm is not smaller than its square of 40 mm",
        ),
        ("charuco:7x5:40:30:CharucoBoard", "unknown ArUco dictionary 'CharucoBoard'"),
        ("charuco:7x5:40:30:DICT_NOPE", "unknown ArUco dictionary"),
        ("charuco:100x100:40:30:DICT_4X4_50", "needs 5000 markers, DICT_4X4_50 has 50"),
        ("charuco:7x5:nan:30:DICT_5X5_100", "board size 'nan' mm is not a finite positive length"),
        ("chessboard:9x6:-25", "board size '-25' mm"),
        ("chessboard:0x6:25", "board of 0x6 (columns x rows): each side must be 2 to 200"),
        ("chessboard:100000x6:25", "each side must be"),
        ("chessboard:-9x6:25", "board spec must be"),
        ("chessboard:9x6", "board spec must be"),
        ("chessboard:9x6:25:1", "board spec must be"),
        ("", "board spec must be"),
    ],
)
def test_bad_board_specs(spec, problem):
    with pytest.raises(InputError) as info:
        parse_board(spec)
    assert problem in info.value.problem, info.value.problem


def test_good_board_specs():
    assert parse_board("chessboard:9x6:25") == ("chessboard", ((9, 6), 0.025))
    kind, board = parse_board("charuco:7x5:40:30:DICT_5X5_100")
    assert kind == "charuco" and tuple(board.getChessboardSize()) == (7, 5)
