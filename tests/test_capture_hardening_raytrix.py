"""The Raytrix calibration XML reader against untrusted input: non-finite and out-of-range
fields, lens types, size bounds, external entities, entity expansion and deep nesting.

Every bad file must give one :class:`InputError` naming the file and the problem, before
anything is decoded or allocated for a declared size, never a traceback and never a hang.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import replace

import numpy as np
import pytest
from helpers_capture_hardening import PROPERTY, one_line_error
from hypothesis import given
from hypothesis import strategies as st

from lfsynth.capture import raytrix_calibration
from lfsynth.capture.raytrix import RaytrixCalibration, read_calibration, write_calibration
from lfsynth.core.errors import InputError
from lfsynth.core.images import write_image
from lfsynth.simulation.raytrix import calibration_for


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
    # a function as replacement: the value is literal text (a generated backslash is no group
    # reference)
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
    one_line_error(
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
    levels = "".join(f'<!ENTITY l{i} "{("&l" + str(i - 1) + ";") * 10}">' for i in range(1, 10))
    laughs = tmp_path / "laughs.xml"
    laughs.write_text(
        '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY l0 '
        f'"lol">{levels}]><r><diameter>&l9;</diameter></r>'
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
