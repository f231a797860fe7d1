"""Fuzz cases of kinds "lfp", "xml" and "png/tiff": Lytro LFP containers, Raytrix calibration XML
and raw images, read by ``capture lytro`` and ``capture raytrix``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from helpers_fuzz import Case, bad_pngs, bit_flips, truncations, write

from lfsynth.capture.lfp import FILE_MAGIC, reference_of, section_bytes


def bad_lfps(raw_path: Path) -> list[tuple[str, bytes]]:
    """``(name, bytes)``: the LFP file at ``raw_path`` truncated and bit-flipped, and small LFP
    containers with bad metadata, tables of contents and sections."""
    data = raw_path.read_bytes()
    cases = truncations(data)[:10] + bit_flips(data, range(6), span=2048, count=12)
    return cases + _bad_lfp_metadata() + _bad_lfp_containers(data)


def lfp_container(toc: bytes, meta: dict | bytes, raw: bytes = b"\x00" * 1000) -> bytes:
    """An LFP file of a table of contents (``META``, ``RAW``: the references of the other two
    sections), metadata and a raw image."""
    meta_bytes = meta if isinstance(meta, bytes) else json.dumps(meta).encode()
    refs = {"meta": reference_of(meta_bytes), "raw": reference_of(raw)}
    toc = toc.replace(b"META", refs["meta"].encode()).replace(b"RAW", refs["raw"].encode())
    blob = FILE_MAGIC + b"\x00\x00\x00\x01" + b"\x00\x00\x00\x00"
    blob += section_bytes(b"\x89LFM\r\n\x1a\n", toc, reference_of(toc))
    blob += section_bytes(b"\x89LFM\r\n\x1a\n", meta_bytes, refs["meta"])
    blob += section_bytes(b"\x89LFC\r\n\x1a\n", raw, refs["raw"])
    return blob


TOC = b'{"picture": {"frameArray": [{"frame": {"metadataRef": "META", "imageRef": "RAW"}}]}}'


def lfp_meta(**image) -> dict:
    """LFP metadata of a 40 x 25 px 12-bit image, ``image`` entries replaced."""
    base = {
        "width": 40,
        "height": 25,
        "rawDetails": {
            "pixelPacking": {"bitsPerPixel": 12},
            "pixelFormat": {"black": 0, "white": 4095},
        },
    }
    base.update(image)
    return {"image": base}


def _bad_lfp_metadata() -> list[tuple[str, bytes]]:
    """Containers whose metadata declares a bad size, bit depth or level."""
    return [
        ("width abc", lfp_container(TOC, lfp_meta(width="abc"))),
        ("width -240", lfp_container(TOC, lfp_meta(width=-240))),
        ("width 0", lfp_container(TOC, lfp_meta(width=0))),
        ("width 2.5", lfp_container(TOC, lfp_meta(width=2.5))),
        ("width true", lfp_container(TOC, lfp_meta(width=True))),
        ("width 1e9 height 1e9", lfp_container(TOC, lfp_meta(width=10**9, height=10**9))),
        ("width a list", lfp_container(TOC, lfp_meta(width=[40]))),
        (
            "bits 14",
            lfp_container(TOC, lfp_meta(rawDetails={"pixelPacking": {"bitsPerPixel": 14}})),
        ),
        (
            "bits abc",
            lfp_container(TOC, lfp_meta(rawDetails={"pixelPacking": {"bitsPerPixel": "abc"}})),
        ),
        (
            "black level text",
            lfp_container(
                TOC,
                lfp_meta(
                    rawDetails={
                        "pixelPacking": {"bitsPerPixel": 12},
                        "pixelFormat": {"black": "low", "white": 4095},
                    }
                ),
            ),
        ),
        (
            "white level nan",
            lfp_container(
                TOC,
                lfp_meta(
                    rawDetails={
                        "pixelPacking": {"bitsPerPixel": 12},
                        "pixelFormat": {"black": 0, "white": float("nan")},
                    }
                ),
            ),
        ),
        ("raw too short", lfp_container(TOC, lfp_meta(width=4000, height=4000))),
    ]


def _bad_lfp_containers(data: bytes) -> list[tuple[str, bytes]]:
    """Containers with a bad table of contents, bad sections or a bad magic (``data``: a valid
    LFP file)."""
    return [
        ("TOC 100000 deep", lfp_container(b"[" * 100000 + b"]" * 100000, lfp_meta())),
        ("metadata 100000 deep", lfp_container(TOC, b"[" * 100000 + b"]" * 100000)),
        ("TOC not JSON", lfp_container(b"{not json", lfp_meta())),
        ("TOC a list", lfp_container(b"[1, 2, 3]", lfp_meta())),
        ("TOC without imageRef", lfp_container(b'{"picture": {}}', lfp_meta())),
        (
            "TOC names missing section",
            lfp_container(
                b'{"picture": {"frameArray": [{"frame": {"metadataRef": "sha1-0", '
                b'"imageRef": "RAW"}}]}}',
                lfp_meta(),
            ),
        ),
        ("metadata not UTF-8", lfp_container(TOC, b"\xff\xfe\x00")),
        (
            "section length 4 GB",
            FILE_MAGIC
            + b"\x00\x00\x00\x01\x00\x00\x00\x00"
            + b"\x89LFM\r\n\x1a\n"
            + b"\x00" * 4
            + b"\xff\xff\xff\xff"
            + b"sha1-x".ljust(80, b"\x00")
            + b"{}",
        ),
        ("header length huge", FILE_MAGIC + b"\x00\x00\x00\x01\xff\xff\xff\xff"),
        (
            "unknown section magic",
            FILE_MAGIC + b"\x00\x00\x00\x01\x00\x00\x00\x00" + b"\x89XYZ\r\n\x1a\n" + b"\x00" * 100,
        ),
        ("wrong magic", b"\x89LFX\r\n\x1a\n" + data[8:]),
        ("empty", b""),
    ]


def bad_xmls(valid: str) -> list[tuple[str, bytes]]:
    def sub(old, new):
        return valid.replace(old, new, 1).encode()

    diameter = re.search(r"<diameter[^>]*>[^<]*</diameter>", valid).group(0)
    cases = [
        ("diameter nan", sub(diameter, "<diameter>nan</diameter>")),
        ("diameter inf", sub(diameter, "<diameter>inf</diameter>")),
        ("diameter -16", sub(diameter, "<diameter>-16</diameter>")),
        ("diameter 1e308", sub(diameter, "<diameter>1e308</diameter>")),
        ("diameter text", sub(diameter, "<diameter>sixteen</diameter>")),
        ("diameter missing", sub(diameter, "")),
        (
            "rotation nan",
            re.sub(
                r"<rotation[^>]*>[^<]*</rotation>", "<rotation>nan</rotation>", valid, count=1
            ).encode(),
        ),
        ("no lens types", re.sub(r"<lens_type.*?</lens_type>", "", valid, flags=re.S).encode()),
        (
            "depth range inverted",
            re.sub(r"<min[^>]*>[^<]*</min>", "<min>9</min>", valid, count=1).encode(),
        ),
        (
            "depth range nan",
            re.sub(r"<max[^>]*>[^<]*</max>", "<max>nan</max>", valid, count=1).encode(),
        ),
        (
            "parallel bases",
            re.sub(
                r"(<lens_base_y[^>]*>\s*<x>)[^<]*(</x>\s*<y>)[^<]*(</y>)",
                r"\g<1>1.0\g<2>0.0\g<3>",
                valid,
                count=1,
            ).encode(),
        ),
        (
            "billion laughs",
            b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa"><!ENTITY b '
            b'"&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
            b'<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d '
            b'"&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;"><!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">'
            b'<!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;"><!ENTITY g '
            b'"&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;">]><RayCalibData><diameter>&g;</diameter></RayCalibData>',
        ),
        (
            "external entity",
            b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><RayCalibData><diameter>&x;</diameter></RayCalibData>',
        ),
        ("10000 deep", b"<RayCalibData>" + b"<a>" * 10000 + b"</a>" * 10000 + b"</RayCalibData>"),
        ("not XML", b"diameter = 16\n"),
        ("truncated", valid.encode()[: len(valid) // 2]),
        ("empty", b""),
        ("binary", bytes(range(256)) * 4),
        (
            "20 MB",
            valid.encode().replace(
                b"</RayCalibData>", b"<pad>" + b"x" * (20 << 20) + b"</pad></RayCalibData>"
            ),
        ),
    ]
    return cases


def cases(root: Path, base: dict) -> list[Case]:
    cases = []
    out_dir = root / "plen_out"
    out_dir.mkdir(parents=True, exist_ok=True)
    for i, (name, data) in enumerate(bad_lfps(base["lfp_raw"])):
        path = write(root / "lfp" / f"{i:02d}.lfp", data)
        out = out_dir / f"lytro_{i:02d}.h5"
        cases.append(
            Case(
                "lfp",
                f"{name} / capture lytro",
                ["capture", "lytro", str(path), "--white", str(base["lfp_white"]), "-o", str(out)],
                [str(path), str(base["lfp_white"])],
                [str(out)],
                must_fail=not name.startswith("xor"),
            )
        )
    for i, (name, data) in enumerate(bad_lfps(base["lfp_white"])[-12:]):
        path = write(root / "lfp" / f"w{i:02d}.lfp", data)
        out = out_dir / f"lytro_w{i:02d}.h5"
        cases.append(
            Case(
                "lfp",
                f"white {name} / capture lytro",
                ["capture", "lytro", str(base["lfp_raw"]), "--white", str(path), "-o", str(out)],
                [str(path), str(base["lfp_raw"])],
                [str(out)],
                must_fail=True,
            )
        )
    valid = base["xml"].read_text()
    for i, (name, data) in enumerate(bad_xmls(valid)):
        path = write(root / "xml" / f"{i:02d}.xml", data)
        out = out_dir / f"raytrix_{i:02d}.h5"
        cases.append(
            Case(
                "xml",
                f"{name} / capture raytrix",
                [
                    "capture",
                    "raytrix",
                    str(base["raytrix_raw"]),
                    "--calib",
                    str(path),
                    "-o",
                    str(out),
                ],
                [str(path), str(base["raytrix_raw"])],
                [str(out)],
                must_fail=True,
            )
        )
    png = base["raytrix_raw"].read_bytes()
    for i, (name, data) in enumerate(bad_pngs(png)[10:]):
        path = write(root / "rawpng" / f"{i:02d}.png", data)
        out = out_dir / f"raytrix_png_{i:02d}.h5"
        cases.append(
            Case(
                "png/tiff",
                f"{name} / capture raytrix",
                ["capture", "raytrix", str(path), "--calib", str(base["xml"]), "-o", str(out)],
                [str(path), str(base["xml"])],
                [str(out)],
                must_fail=not name.startswith("xor"),
            )
        )
        out = out_dir / f"lytro_png_{i:02d}.h5"
        cases.append(
            Case(
                "png/tiff",
                f"{name} / capture lytro",
                ["capture", "lytro", str(path), "--white", str(path), "-o", str(out)],
                [str(path)],
                [str(out)],
                must_fail=True,
            )
        )
    return cases
