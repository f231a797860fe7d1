"""Fuzz cases of the second hardening pass, kind "scan counts": scanner exports that declare
more than they hold or hold geometry no scan has.

- E57 files declaring more points than their binary section holds (50 M and 120 M in a few
  kB, 10 and 1 more than written), XML nested 200 000 levels deep, a DOCTYPE, a zero or
  scaled rotation quaternion, an infinite coordinate;
- PTS with NaN, inf and 1e308 coordinates;
- PTX with a sheared or scaled matrix, registered axes that are not orthonormal, and two
  stations whose headers disagree with their matrices.

The E57 files are written by pye57 and then edited here (:func:`e57_edited`), their page
checksums recomputed, so that libE57Format reads them as far as their edit allows.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from helpers_fuzz import Case, write

from lfsynth.groundtruth.scan_formats import write_e57
from lfsynth.groundtruth.scans import Scan

#: E57 pages: 1020 bytes of data and a CRC-32C (big-endian) of them.
PAGE, DATA = 1024, 1020


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_CRC = _crc_table()


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli) of ``data``, the checksum of an E57 page."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc = _CRC[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def e57_edited(src: Path, dst: Path, xml_edit=None, data_edit=None) -> Path:
    """Write ``dst``: the E57 file ``src`` with its XML section replaced by ``xml_edit(xml)``
    (bytes -> bytes; the new section is appended and the header pointed at it) and its logical
    bytes (pages without checksums) changed in place by ``data_edit(bytearray)``; every page's
    checksum recomputed."""
    raw = Path(src).read_bytes()
    logical = bytearray(b"".join(raw[i : i + DATA] for i in range(0, len(raw), PAGE)))
    _, _, _, _, xml_offset, xml_size, _ = struct.unpack("<8sIIQQQQ", logical[:48])
    at = xml_offset // PAGE * DATA + xml_offset % PAGE
    if data_edit is not None:
        data_edit(logical)
    if xml_edit is not None:
        new = xml_edit(bytes(logical[at : at + xml_size]))
        start = len(logical)
        logical += new + bytes(-(len(logical) + len(new)) % DATA)
        struct.pack_into("<QQ", logical, 24, start // DATA * PAGE, len(new))
    struct.pack_into("<Q", logical, 16, len(logical) // DATA * PAGE)
    pages = [bytes(logical[i : i + DATA]) for i in range(0, len(logical), DATA)]
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    Path(dst).write_bytes(b"".join(p + struct.pack(">I", crc32c(p)) for p in pages))
    return Path(dst)


def first_coordinate(logical: bytearray) -> int:
    """Logical offset of the first cartesianX value of the first scan of a pye57-written E57
    (its points' section starts at physical byte 48, right after the header)."""
    data = struct.unpack_from("<Q", logical, 48 + 16)[0]
    at = data // PAGE * DATA + data % PAGE
    streams = struct.unpack_from("<H", logical, at + 4)[0]
    return at + 6 + 2 * streams


def write_plain_e57(path: Path, points: int = 500, seed: int = 0) -> Path:
    """A one-scan E57 of ``points`` single-precision points of a plane 2 m in front of the
    corpus's camera (what its plates light field sees), with intensity, pose identity."""
    rng = np.random.default_rng(seed)
    xyz = np.column_stack(
        [rng.uniform(-0.3, 0.3, points), rng.uniform(-0.2, 0.2, points), np.full(points, 2.0)]
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_e57(
        str(path),
        [
            Scan(
                xyz,
                intensity=rng.uniform(0, 1, points).astype(np.float32),
                origin=np.zeros(3),
                station="s0",
            )
        ],
    )
    return path


def bad_e57s(root: Path) -> list[tuple[str, Path]]:
    """``(name, path)`` of E57 files, every one wrong by construction."""
    plain = write_plain_e57(root / "plain.e57")
    count = b'recordCount="500"'

    def inf_x(logical: bytearray) -> None:
        logical[first_coordinate(logical) : first_coordinate(logical) + 4] = struct.pack(
            "<f", np.inf
        )

    deep = b'<d type="Structure">' * 200_000 + b"</d>" * 200_000
    edits = [
        ("declares 50 M points", lambda x: x.replace(count, b'recordCount="50000000"'), None),
        ("declares 120 M points", lambda x: x.replace(count, b'recordCount="120000000"'), None),
        ("declares 10 more points", lambda x: x.replace(count, b'recordCount="510"'), None),
        ("declares 1 more point", lambda x: x.replace(count, b'recordCount="501"'), None),
        ("XML nested 200000 deep", lambda x: x.replace(b"</e57Root>", deep + b"</e57Root>"), None),
        (
            "XML with a DOCTYPE",
            lambda x: x.replace(
                b"<e57Root", b'<!DOCTYPE e57Root [<!ENTITY a "aaaaaaaa">]>\n<e57Root', 1
            ),
            None,
        ),
        (
            "zero quaternion",
            lambda x: x.replace(b'<w type="Float">1</w>', b'<w type="Float">0</w>'),
            None,
        ),
        (
            "quaternion of norm 2",
            lambda x: x.replace(b'<w type="Float">1</w>', b'<w type="Float">2</w>'),
            None,
        ),
        ("infinite coordinate", None, inf_x),
    ]
    return [
        (name, e57_edited(plain, root / f"{i:02d}.e57", xml, data))
        for i, (name, xml, data) in enumerate(edits)
    ]


def ptx_text(
    matrix_lines: str,
    axes: str = "1 0 0\n0 1 0\n0 0 1\n",
    position: str = "0 0 0\n",
    points: int = 200,
    seed: int = 1,
) -> str:
    """One PTX station of ``points`` points 2 m in front of the camera."""
    rng = np.random.default_rng(seed)
    rows = "".join(
        f"{x:.5f} {y:.5f} 2.00000 0.5\n"
        for x, y in zip(rng.uniform(-0.3, 0.3, points), rng.uniform(-0.2, 0.2, points))
    )
    return f"{points}\n1\n{position}{axes}{matrix_lines}{rows}"


IDENTITY = "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n"


def bad_texts() -> list[tuple[str, str, bytes]]:
    """``(name, suffix, bytes)`` of PTS and PTX files, every one wrong by construction."""
    rng = np.random.default_rng(2)
    rows = [
        f"{x:.5f} {y:.5f} 2.00000 0 128 128 128"
        for x, y in zip(rng.uniform(-0.3, 0.3, 300), rng.uniform(-0.2, 0.2, 300))
    ]

    def pts(bad: str) -> bytes:
        return ("300\n" + "\n".join(rows[:150] + [bad] + rows[151:]) + "\n").encode()

    c, s = np.cos(0.3), np.sin(0.3)
    return [
        ("PTS NaN coordinate", ".pts", pts("nan 0.1 2.0 0 128 128 128")),
        ("PTS inf coordinate", ".pts", pts("0.1 -inf 2.0 0 128 128 128")),
        ("PTS 1e308 coordinate", ".pts", pts("0.1 0.1 1e308 0 128 128 128")),
        ("PTS NaN intensity", ".pts", pts("0.1 0.1 2.0 nan 128 128 128")),
        (
            "PTX sheared matrix (det 1)",
            ".ptx",
            ptx_text("1 0 0 0\n0.5 1 0 0\n0 0 1 0\n0 0 0 1\n").encode(),
        ),
        (
            "PTX matrix scaled 1.5 (uniform)",
            ".ptx",
            ptx_text(
                "1.5 0 0 0\n0 1.5 0 0\n0 0 1.5 0\n0 0 0 1\n", "1.5 0 0\n0 1.5 0\n0 0 1.5\n"
            ).encode(),
        ),
        (
            "PTX mirror matrix",
            ".ptx",
            ptx_text("1 0 0 0\n0 1 0 0\n0 0 -1 0\n0 0 0 1\n", "1 0 0\n0 1 0\n0 0 -1\n").encode(),
        ),
        (
            "PTX header axes not orthonormal",
            ".ptx",
            ptx_text(IDENTITY, "1 0 0\n1 1 0\n0 0 1\n").encode(),
        ),
        ("PTX header axes zero", ".ptx", ptx_text(IDENTITY, "0 0 0\n0 0 0\n0 0 0\n").encode()),
        ("PTX header position 1e308", ".ptx", ptx_text(IDENTITY, position="1e308 0 0\n").encode()),
        (
            "PTX two stations, headers disagree with their matrices",
            ".ptx",
            (
                ptx_text(IDENTITY)
                + ptx_text(IDENTITY, f"{c:.6f} {s:.6f} 0\n{-s:.6f} {c:.6f} 0\n0 0 1\n", seed=3)
            ).encode(),
        ),
    ]


def cases(root: Path, base: dict) -> list[Case]:
    """The cases of this class, their inputs written under ``root`` (``base``: the corpus's
    small valid inputs, :func:`helpers_fuzz.base_inputs`)."""
    root.mkdir(parents=True, exist_ok=True)
    out = root / "out"
    out.mkdir()
    files = bad_e57s(root / "e57") + [
        (name, write(root / "text" / f"{i:02d}{suffix}", data))
        for i, (name, suffix, data) in enumerate(bad_texts())
    ]
    cases = []
    for i, (name, path) in enumerate(files):
        picks = out / f"picks_{i:02d}.csv"
        cases.append(
            Case(
                "scan counts",
                f"{name} / groundtruth pick",
                ["groundtruth", "pick", str(base["h5"]), "--scan", str(path), "-o", str(picks)],
                [str(path), str(base["h5"])],
                [str(picks), str(out / f"picks_{i:02d}_overlay.png")],
                must_fail=True,
            )
        )
    chosen = {
        name: path
        for name, path in files
        if name
        in (
            "declares 10 more points",
            "PTS NaN coordinate",
            "PTX sheared matrix (det 1)",
            "zero quaternion",
        )
    }
    for j, (name, path) in enumerate(chosen.items()):
        report = out / f"evaluate_{j}.json"
        cases.append(
            Case(
                "scan counts",
                f"{name} / groundtruth evaluate",
                [
                    "groundtruth",
                    "evaluate",
                    str(base["h5"]),
                    "--points",
                    str(path),
                    "-o",
                    str(report),
                ],
                [str(path), str(base["h5"])],
                [str(report), str(out / f"evaluate_{j}.png")],
                must_fail=True,
            )
        )
    for j, name in enumerate(("PTS 1e308 coordinate", "PTX header axes not orthonormal")):
        registered = out / f"registered_{j}.h5"
        cases.append(
            Case(
                "scan counts",
                f"{name} / groundtruth register",
                [
                    "groundtruth",
                    "register",
                    str(base["h5"]),
                    "--scan",
                    str(dict(files)[name]),
                    "--points",
                    str(base["picks"]),
                    "-o",
                    str(registered),
                ],
                [str(dict(files)[name]), str(base["h5"]), str(base["picks"])],
                [str(registered), str(out / f"registered_{j}_gt.png")],
                must_fail=True,
            )
        )
    return cases
