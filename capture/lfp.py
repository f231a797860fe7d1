"""Lytro LFP/LFR containers and packed raw sensor data.

Container (the published layout of Lytro files): an 8-byte magic ``89 4C 46 50 0D 0A 1A 0A``
("\\x89LFP\\r\\n\\x1a\\n"), a 4-byte version and a 4-byte big-endian length (0); then sections,
each an 8-byte magic (``\\x89LFM…`` metadata / table of contents, ``\\x89LFC…`` content), a 4-byte
version, a 4-byte big-endian data length, an 80-byte reference (``sha1-`` + 40 hex digits, NUL
padded), the data and NUL padding. The first section is the JSON table of contents; it names the
raw image and its frame metadata by reference (``imageRef``, ``metadataRef``), which is how the
raw is found here — never by its size.

Raw packing: 12 bit (Lytro F01: 2 pixels in 3 bytes, big-endian: ``12 34 56`` → 0x123, 0x456)
and 10 bit (Illum: 4 pixels in 5 bytes, the four high bytes then one byte of their low bits,
pixel ``k`` in bits ``2k..2k+1``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import struct
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError, shown, size_text
from lfsynth.core.jsontext import parse_json

FILE_MAGIC = b"\x89LFP\r\n\x1a\n"
SECTION_MAGICS = {b"\x89LFM\r\n\x1a\n": "LFM", b"\x89LFC\r\n\x1a\n": "LFC"}
REFERENCE_BYTES = 80
#: Bytes an LFP file may hold beyond its raw frame (metadata, thumbnails, depth maps).
METADATA_BYTES = 64 * 2**20
#: Pixel packings known (bits per pixel): 12-bit F01, 10-bit Illum.
PACKINGS = (12, 10)


class LfpLayout(StrEnum):
    """How a camera arranges an LFP container: the F01's ``.lfp`` or the Illum's ``.lfr``."""

    F01 = "f01"
    ILLUM = "illum"


#: Pixels per group and the bytes they pack into, by bits per pixel.
GROUPS = {12: (2, 3), 10: (4, 5)}


def max_file_bytes() -> int:
    """The largest LFP file read: a raw of :data:`lfsynth.core.limits.MAX_PIXELS` 16-bit pixels plus
    :data:`METADATA_BYTES` (bytes; follows ``--max-pixels``)."""
    return 2 * limits.MAX_PIXELS + METADATA_BYTES


@dataclass
class LFPFile:
    """A parsed container: ``sections`` maps each reference (``sha1-…``) to ``(kind, bytes)``;
    ``toc`` is the table of contents (JSON), ``path`` the file."""

    path: str
    toc: dict
    sections: dict = field(default_factory=dict)

    def json(self, reference: str) -> dict:
        """The JSON object in section ``reference`` (nesting bounded by
        :mod:`lfsynth.core.jsontext`)."""
        kind, data = self._get(reference)
        return parse_json(data, self.path, where=f"section {shown(reference)}")

    def _get(self, reference) -> tuple[str, bytes]:
        if not isinstance(reference, str):
            raise InputError(
                self.path,
                f"the table of contents names a section by a {type(reference).__name__} (a "
                "sha1-... reference string expected)",
            )
        if reference not in self.sections:
            raise InputError(
                self.path,
                f"the table of contents names {shown(reference)}, which the file does not contain "
                "(truncated?)",
            )
        return self.sections[reference]

    def raw_frame(self) -> tuple[bytes, dict]:
        """The raw sensor bytes and the frame metadata the table of contents points to."""
        image_ref = find_key(self.toc, "imageRef")
        meta_ref = find_key(self.toc, "metadataRef")
        if image_ref is None or meta_ref is None:
            raise InputError(
                self.path,
                "the table of contents names no raw frame (imageRef/metadataRef): not a raw LFP",
            )
        return self._get(image_ref)[1], self.json(meta_ref)


def find_key(doc, key: str, max_depth: int | None = None):
    """The first non-null value of ``key`` anywhere in a JSON document (depth first, a dict's own
    keys before its children), or None.

    Iterative; containers nested deeper than ``max_depth`` levels (default
    :data:`lfsynth.core.limits.MAX_NESTING`) are not searched.
    """
    max_depth = limits.MAX_NESTING if max_depth is None else max_depth
    stack = [(doc, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            if node.get(key) is not None:
                return node[key]
            children = list(node.values())
        elif isinstance(node, list):
            children = node
        else:
            continue
        if depth < max_depth:
            stack.extend(
                (child, depth + 1)
                for child in reversed(children)
                if isinstance(child, (dict, list))
            )
    return None


def read_lfp(path: str | os.PathLike) -> LFPFile:
    """Parse an LFP/LFR container (all sections are read; raw frames are a few tens of MB).

    Raises:
        InputError: missing file, one larger than :func:`max_file_bytes`, wrong magic, a
            truncated or malformed section, a table of contents that is not a JSON object.
    """
    path = os.fspath(path)
    data = _read_bounded(path)
    if data[:8] != FILE_MAGIC:
        raise InputError(
            path, f"not an LFP file (magic {data[:8].hex(' ')}, expected {FILE_MAGIC.hex(' ')})"
        )
    if len(data) < 16:
        raise InputError(path, "truncated LFP header")
    (header_length,) = struct.unpack(">I", data[12:16])
    pos = 16 + header_length
    sections, order = {}, []
    while pos < len(data):
        if data[pos : pos + 1] == b"\x00":  # padding between sections
            nxt = data.find(b"\x89LF", pos)
            if nxt < 0:
                break
            pos = nxt
            continue
        magic = data[pos : pos + 8]
        if magic not in SECTION_MAGICS:
            raise InputError(path, f"unknown section magic {magic.hex(' ')} at byte {pos}")
        if pos + 16 + REFERENCE_BYTES > len(data):
            raise InputError(path, f"truncated section header at byte {pos}")
        (length,) = struct.unpack(">I", data[pos + 12 : pos + 16])
        reference = (
            data[pos + 16 : pos + 16 + REFERENCE_BYTES].rstrip(b"\x00").decode("ascii", "replace")
        )
        start = pos + 16 + REFERENCE_BYTES
        if start + length > len(data):
            raise InputError(
                path,
                f"truncated: section {shown(reference)} needs {length} bytes, {len(data) - start} "
                "remain",
            )
        sections[reference] = (SECTION_MAGICS[magic], data[start : start + length])
        order.append(reference)
        pos = start + length
    if not order:
        raise InputError(path, "the LFP file holds no sections (truncated?)")
    # the table of contents is the metadata (LFM) section: first in F01 files, last in Illum files
    tables = [ref for ref in order if sections[ref][0] == "LFM"]
    if not tables:
        raise InputError(path, "the LFP file holds no table of contents (no LFM section)")
    toc = parse_json(sections[tables[0]][1], path, where="the table of contents (the LFM section)")
    return LFPFile(path, toc, sections)


def _read_bounded(path: str) -> bytes:
    """The whole file, after checking its size against :func:`max_file_bytes`."""
    return limits.read_bounded(
        path,
        max_file_bytes(),
        "LFP file",
        " (a raw of the pixel limit; raise it with --max-pixels)",
    )


def frame_layout(meta: dict, path: str) -> tuple[int, int, int]:
    """``(height, width, bits)`` of the raw frame from its metadata (``width``, ``height``,
    ``bitsPerPixel`` anywhere in it), checked: integers (int or integer-valued float), a size
    within :data:`lfsynth.core.limits.MAX_PIXELS`, a known packing.

    Raises:
        InputError: a missing or bad value.
    """
    values = {}
    for name in ("height", "width", "bitsPerPixel"):
        value = find_key(meta, name)
        if value is None:
            raise InputError(
                path,
                f"frame metadata lacks {name} (image width, height and pixelPacking.bitsPerPixel "
                "expected)",
            )
        if not _integral(value):
            raise InputError(path, f"frame metadata {name} is {shown(value)} (an integer expected)")
        values[name] = int(value)
    limits.check_pixels(path, values["height"], values["width"], what="raw frame")
    if values["bitsPerPixel"] not in PACKINGS:
        raise InputError(
            path,
            f"unknown pixel packing: {values['bitsPerPixel']} bits per pixel (12-bit F01 and "
            "10-bit Illum raws are known)",
        )
    return values["height"], values["width"], values["bitsPerPixel"]


def frame_level(meta: dict, name: str, default: float, path: str) -> float:
    """The ``black`` or ``white`` level of the frame metadata (a number, or a dict of numbers per
    Bayer channel, averaged), ``default`` where absent.

    Raises:
        InputError: a level that is not a finite number or a non-empty dict of them.
    """
    found = find_key(meta, name)
    if found is None:
        return float(default)
    values = list(found.values()) if isinstance(found, dict) else [found]
    if not values or not all(finite_number(v) for v in values):
        raise InputError(
            path,
            f"frame metadata {name} level is {shown(found)} (a finite number, or a dict of them "
            "per channel, expected)",
        )
    return float(np.mean([float(v) for v in values]))


def finite_number(value) -> bool:
    """A JSON number (not a bool) that is finite as a float (an int of at most 2**53)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, int):
        return abs(value) <= 2**53
    return isinstance(value, float) and math.isfinite(value)


def _integral(value) -> bool:
    """A JSON number (not a bool) with an integer value."""
    return finite_number(value) and float(value).is_integer()


def reference_of(data: bytes) -> str:
    """The ``sha1-…`` reference of a section's data."""
    return "sha1-" + hashlib.sha1(data).hexdigest()


def section_bytes(kind: bytes, data: bytes, reference: str) -> bytes:
    """One section: magic ``kind``, version 0, big-endian length, reference, data, NUL padding
    to 16 bytes."""
    head = (
        kind
        + b"\x00\x00\x00\x00"
        + struct.pack(">I", len(data))
        + reference.encode("ascii").ljust(REFERENCE_BYTES, b"\x00")
    )
    pad = (-len(data)) % 16
    return head + data + b"\x00" * pad


#: Content sections an Illum ``.lfr`` holds (imageio's reader walks exactly this many; F01 files
#: hold 3).
ILLUM_CONTENT_SECTIONS = 11


def _thumbnail(thumbnail: np.ndarray | None) -> tuple[bytes, dict]:
    """The JPEG of an Illum file's thumbnail (uint8 [h, w, 3] RGB; mid-grey 64×64 when None)
    and its table-of-contents entry."""
    import cv2

    image = (
        np.full((64, 64, 3), 128, np.uint8)
        if thumbnail is None
        else np.asarray(thumbnail, np.uint8)
    )
    ok, jpeg = cv2.imencode(".jpg", np.ascontiguousarray(image[..., ::-1]))
    data = jpeg.tobytes()
    entry = {
        "imageRef": reference_of(data),
        "width": int(image.shape[1]),
        "height": int(image.shape[0]),
        "representation": "jpeg",
    }
    return data, entry


def write_lfp(
    path: str | os.PathLike,
    raw: bytes,
    metadata: dict,
    private: dict | None = None,
    layout: str = "f01",
    thumbnail: np.ndarray | None = None,
) -> str:
    """Write a raw LFP container as the cameras do: the table of contents as the one metadata
    (``LFM``) section, then frame metadata, private metadata and raw as content (``LFC``) sections.

    ``layout`` is each camera's arrangement: ``"f01"`` (``.lfp``: the table of contents first, the
    frame under ``picture/frameArray``, three content sections) or ``"illum"`` (``.lfr``: eleven
    content sections first, the table of contents last, the frame under ``frames``, a JPEG
    ``thumbnail`` (uint8 [h, w, 3] RGB; mid-grey 64×64 when None) under ``thumbnails``; the seven
    sections lfsynth has no data for hold a small JSON object each). An F01 table of contents is
    padded with spaces so that 5 NUL bytes follow it, as imageio's reader of camera files
    expects."""
    if layout not in tuple(LfpLayout):
        raise ValueError(f"unknown LFP layout {layout!r} (f01 or illum)")
    meta_bytes = json.dumps(metadata, indent=1).encode("utf-8")
    private_bytes = json.dumps(private or {}).encode("utf-8")
    refs = {
        name: reference_of(b)
        for name, b in (("meta", meta_bytes), ("private", private_bytes), ("raw", raw))
    }
    frame = {
        "frame": {
            "metadataRef": refs["meta"],
            "privateMetadataRef": refs["private"],
            "imageRef": refs["raw"],
        }
    }
    contents = [meta_bytes, private_bytes, raw]
    if layout == LfpLayout.F01:
        toc = {"picture": {"frameArray": [frame]}, "version": 1}
    else:
        jpeg, entry = _thumbnail(thumbnail)
        contents.append(jpeg)
        toc = {"frames": [frame], "thumbnails": [entry], "version": 1}
    toc_bytes = json.dumps(toc).encode("utf-8")
    if layout == LfpLayout.F01:
        toc_bytes += b" " * ((11 - len(toc_bytes)) % 16)
    if layout == LfpLayout.ILLUM:
        contents += [
            json.dumps({"section": i}).encode("utf-8")
            for i in range(ILLUM_CONTENT_SECTIONS - len(contents))
        ]
    table = section_bytes(b"\x89LFM\r\n\x1a\n", toc_bytes, reference_of(toc_bytes))
    content = b"".join(
        section_bytes(b"\x89LFC\r\n\x1a\n", data, reference_of(data)) for data in contents
    )
    blob = (
        FILE_MAGIC
        + b"\x00\x00\x00\x01"
        + b"\x00\x00\x00\x00"
        + (table + content if layout == LfpLayout.F01 else content + table)
    )
    path = os.fspath(path)
    tmp = path + ".partial"
    with open(tmp, "wb") as fh:
        fh.write(blob)
    os.replace(tmp, path)
    return path


# ----- packed raw pixels -----------------------------------------------------------------
def unpack_raw(data: bytes, width: int, height: int, bits: int, path: str = "raw") -> np.ndarray:
    """uint16 [height, width] sensor values from packed ``bits``-bit data (12 or 10).

    The size is checked (positive integers within :data:`lfsynth.core.limits.MAX_PIXELS`) before
    anything is allocated.

    Raises:
        InputError: a bad size, unknown packing, or too few bytes for the image.
    """
    limits.check_pixels(path, height, width, what="raw frame")
    width, height = int(width), int(height)
    n = width * height
    if bits not in PACKINGS:
        raise InputError(
            path,
            f"unknown pixel packing: {bits} bits per pixel (12-bit F01 and 10-bit Illum raws are "
            "known)",
        )
    pixels, nbytes = GROUPS[bits]
    if n % pixels:
        raise InputError(
            path,
            f"a {size_text(height, width)} image has {n} pixels: {bits}-bit packing needs a "
            f"multiple of {pixels}",
        )
    need = n * nbytes // pixels
    if len(data) < need:
        raise InputError(
            path,
            f"raw holds {len(data)} bytes, a {bits}-bit {size_text(height, width)} image needs "
            f"{need}",
        )
    b = np.frombuffer(data, np.uint8, need).reshape(-1, nbytes).astype(np.uint16)
    out = np.empty((len(b), pixels), np.uint16)
    if bits == 12:
        out[:, 0] = (b[:, 0] << 4) | (b[:, 1] >> 4)
        out[:, 1] = ((b[:, 1] & 0x0F) << 8) | b[:, 2]
    else:
        for k in range(4):
            out[:, k] = (b[:, k] << 2) | ((b[:, 4] >> (2 * k)) & 0x03)
    return out.reshape(height, width)


def pack_raw(values: np.ndarray, bits: int) -> bytes:
    """Packed bytes of a uint16 [H, W] image (inverse of :func:`unpack_raw`).

    Raises ValueError for values above ``2**bits - 1`` or a pixel count the packing cannot hold."""
    v = np.asarray(values, np.uint16).ravel()
    if bits in (12, 10) and (
        v.size % (2 if bits == 12 else 4) or (v.size and int(v.max()) >= 2**bits)
    ):
        raise ValueError(
            f"{bits}-bit packing needs values below {2**bits} and a pixel count divisible by "
            f"{2 if bits == 12 else 4}"
        )
    if bits == 12:
        p = v.reshape(-1, 2)
        out = np.empty((len(p), 3), np.uint8)
        out[:, 0] = p[:, 0] >> 4
        out[:, 1] = ((p[:, 0] & 0x0F) << 4) | (p[:, 1] >> 8)
        out[:, 2] = p[:, 1] & 0xFF
    elif bits == 10:
        p = v.reshape(-1, 4)
        out = np.empty((len(p), 5), np.uint8)
        out[:, :4] = p >> 2
        out[:, 4] = (
            (p[:, 0] & 3) | ((p[:, 1] & 3) << 2) | ((p[:, 2] & 3) << 4) | ((p[:, 3] & 3) << 6)
        )
    else:
        raise ValueError(f"unknown packing {bits}")
    return out.tobytes()
