"""An E57 file (ASTM E2807) before libE57Format reads it: its header, its XML section (streamed,
bounded nesting, no DOCTYPE) and each scan's declared records against its binary section.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from xml.parsers import expat

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.groundtruth.scan_bytes import (
    check_fits,
    header_count,
    open_binary,
)

#: An E57 file is pages of 1024 bytes, each 1020 bytes of data and a CRC-32C; offsets in the
#: file are physical (counting the CRCs), lengths logical (not counting them).
E57_PAGE_BYTES = 1024
E57_PAGE_DATA = 1020
E57_NAMESPACE = "http://www.astm.org/COMMIT/E57/2010-e57-v1.0"
#: Logical bytes of the XML section fed to the nesting check at a time.
E57_XML_CHUNK = 1 << 20
#: Most packets of one scan's binary section walked (a 300 M-point scan in packets of 64 kB,
#: the most a packet holds, needs about 100 000).
E57_MAX_PACKETS = 1 << 22
_E57_PACKET = struct.Struct("<BBH")  # packet type, flags, logical length - 1
#: The path of a scan's points in the XML section (elements of the E57 namespace).
E57_POINTS_PATH = ("e57Root", "data3D", "vectorChild", "points")


@dataclass(frozen=True)
class E57Points:
    """One ``data3D`` scan's points as the XML section declares them: ``records`` (its
    ``recordCount``) and ``offset``, the physical byte of its binary section (``fileOffset``)."""

    records: int
    offset: int


class _E57Reader:
    """Logical bytes of an E57 file (its pages without their CRCs), read in blocks of
    :data:`E57_XML_CHUNK` so that walking small packets costs no system call each."""

    def __init__(self, path: str, fh):
        self.path, self.fh = path, fh
        size = os.fstat(fh.fileno()).st_size
        self.logical_size = size // E57_PAGE_BYTES * E57_PAGE_DATA + min(
            size % E57_PAGE_BYTES, E57_PAGE_DATA
        )
        self.block_at, self.block = 0, b""

    def logical(self, physical: int, what: str) -> int:
        """The logical offset of the physical byte ``physical`` (InputError on a CRC or past the
        end)."""
        if physical < 0 or physical % E57_PAGE_BYTES >= E57_PAGE_DATA:
            raise InputError(
                self.path,
                f"E57 {what} offset {physical} points into a page checksum (corrupt file)",
            )
        at = physical // E57_PAGE_BYTES * E57_PAGE_DATA + physical % E57_PAGE_BYTES
        if at > self.logical_size:
            raise InputError(
                self.path, f"E57 {what} offset {physical} lies past the end of the file"
            )
        return at

    def read(self, at: int, size: int, what: str) -> bytes:
        """``size`` logical bytes from logical offset ``at`` (InputError when the file ends
        first)."""
        if at + size > self.logical_size:
            raise InputError(self.path, f"E57 {what} runs past the end of the file (truncated)")
        if not (self.block_at <= at and at + size <= self.block_at + len(self.block)):
            self.block_at, self.block = (
                at,
                self._load(at, max(size, min(E57_XML_CHUNK, self.logical_size - at))),
            )
        return self.block[at - self.block_at : at - self.block_at + size]

    def _load(self, at: int, size: int) -> bytes:
        """``size`` logical bytes from ``at``: the pages holding them, read at once, less their
        CRCs."""
        page, inside = divmod(at, E57_PAGE_DATA)
        self.fh.seek(page * E57_PAGE_BYTES)
        raw = self.fh.read(-(-(inside + size) // E57_PAGE_DATA) * E57_PAGE_BYTES)
        data = b"".join(raw[i : i + E57_PAGE_DATA] for i in range(0, len(raw), E57_PAGE_BYTES))[
            inside : inside + size
        ]
        if len(data) < size:
            raise InputError(self.path, "E57 file ends early (truncated while being read)")
        return data


def check_e57_xml(path: str) -> list[E57Points]:
    """lfsynth's own pass over an E57 file before libE57Format parses it: the 48-byte header
    (signature, page size, file length, an XML section inside the file) and the XML section,
    streamed through expat: no DOCTYPE (E57 XML has none, so no entities), elements nested at
    most :data:`lfsynth.core.limits.MAX_NESTING` deep (deeper, libE57Format's parser hangs). Returns
    the points each ``data3D`` scan declares, in file order.

    Raises:
        InputError: not an E57 file, a header or XML section the file cannot hold, XML that is
            not well-formed, too deep or carries a DOCTYPE, a malformed ``recordCount`` or
            ``fileOffset``.
    """
    with open_binary(path) as fh:
        reader = _E57Reader(path, fh)
        xml_at, xml_size = _e57_header(path, reader)
        return _E57Xml(path).parse(reader, xml_at, xml_size)


def _e57_header(path: str, reader: _E57Reader) -> tuple[int, int]:
    """(logical offset, logical length) of the XML section the E57 header declares."""
    head = reader.fh.read(48)
    if len(head) < 48 or head[:8] != b"ASTM-E57":
        raise InputError(path, "not an E57 file (no ASTM-E57 header)")
    _, major, _, length, xml_offset, xml_size, page = struct.unpack("<8sIIQQQQ", head)
    size = os.fstat(reader.fh.fileno()).st_size
    if page != E57_PAGE_BYTES or major != 1 or length != size:
        raise InputError(
            path,
            f"not a readable E57 file (header: version {major}, page size {page}, length {length} "
            f"of a {size}-byte file; "
            f"version 1, pages of {E57_PAGE_BYTES} bytes and the file's length expected)",
        )
    xml_at = reader.logical(xml_offset, "XML section")
    if xml_at + xml_size > reader.logical_size:
        raise InputError(
            path, f"E57 XML section of {xml_size} bytes runs past the end of the file (truncated)"
        )
    return xml_at, xml_size


class _Refused(Exception):
    """A problem found by an expat handler: stops the parse at once."""


class _E57Xml:
    """The streaming pass of :func:`check_e57_xml`: the element path, the points found."""

    def __init__(self, path: str):
        self.path, self.stack, self.points = path, [], []

    def parse(self, reader: _E57Reader, at: int, size: int) -> list[E57Points]:

        parser = expat.ParserCreate(namespace_separator=" ")
        parser.StartElementHandler, parser.EndElementHandler = self.start, self.end
        parser.StartDoctypeDeclHandler = self.doctype
        try:
            for offset in range(at, at + size, E57_XML_CHUNK):
                parser.Parse(
                    reader.read(offset, min(E57_XML_CHUNK, at + size - offset), "XML section"),
                    False,
                )
            parser.Parse(b"", True)
        except _Refused as exc:
            raise InputError(self.path, str(exc)) from None
        except expat.ExpatError as exc:
            raise InputError(
                self.path,
                f"E57 XML section is not well-formed XML (line {exc.lineno}: "
                f"{expat.ErrorString(exc.code)})",
            ) from None
        return self.points

    def start(self, name: str, attrs: dict) -> None:
        uri, _, local = name.rpartition(" ")
        self.stack.append(local if uri == E57_NAMESPACE else name)
        if len(self.stack) > limits.MAX_NESTING:
            raise _Refused(
                f"E57 XML section nests elements deeper than {limits.MAX_NESTING} levels"
            )
        if tuple(self.stack) == E57_POINTS_PATH and attrs.get("type") == "CompressedVector":
            where = f"E57 scan {len(self.points)}'s points"
            self.points.append(
                E57Points(
                    header_count(self.path, attrs.get("recordCount", ""), f"{where} recordCount"),
                    header_count(self.path, attrs.get("fileOffset", ""), f"{where} fileOffset"),
                )
            )

    def end(self, name: str) -> None:
        self.stack.pop()

    def doctype(self, *args) -> None:
        raise _Refused("E57 XML section has a DOCTYPE declaration (E57 XML has none)")


def check_e57_records(
    path: str, points: E57Points, fields: list[tuple[str, int]], what: str
) -> None:
    """The records a scan declares against the bytes of its binary section, before any is read:
    each field's bytestream, summed over the section's data packets, must hold ``records ×
    bits`` of that field (``fields``: (name, least bits per record) in prototype order, which
    is the order of the bytestreams; a constant integer takes 0 bits).

    Raises:
        InputError: a count the section cannot hold (:func:`check_fits`), a record of no bits
            (every point would be the same), a corrupt section header or data packet.
    """
    if points.records and not any(bits for _, bits in fields):
        raise InputError(
            path,
            f"{what} declares {points.records} points whose fields take no bits (every point "
            "would be the same)",
        )
    with open_binary(path) as fh:
        reader = _E57Reader(path, fh)
        start = reader.logical(points.offset, f"{what} binary section")
        kind, length, data = struct.unpack(
            "<B7xQQ", reader.read(start, 24, f"{what} binary section header")
        )
        if kind != 1 or length < 32 or start + length > reader.logical_size:
            raise InputError(
                path,
                f"{what}'s binary section (type {kind}, {length} bytes) is not a compressed "
                "vector inside the file (corrupt or truncated)",
            )
        check_fits(
            path,
            points.records,
            sum(bits for _, bits in fields),
            length,
            what,
            "file's binary section",
        )
        need = [-(-points.records * bits // 8) for _, bits in fields]
        have = _e57_stream_bytes(
            path, reader, reader.logical(data, f"{what} data"), start + length, need, what
        )
    for (name, bits), count in zip(fields, have):
        check_fits(path, points.records, bits, count, what, f"file's {name} data")


def _e57_stream_bytes(
    path: str, reader: _E57Reader, at: int, end: int, need: list[int], what: str
) -> list[int]:
    """Bytes per bytestream in the data packets from logical ``at`` to ``end``, walked until
    every stream holds its ``need`` (or the section ends); index and empty packets skipped, at
    most :data:`E57_MAX_PACKETS` packets walked."""
    have = [0] * len(need)
    short = sum(n > 0 for n in need)  # streams still short of what they need
    for _ in range(E57_MAX_PACKETS):
        if at >= end or not short:
            return have
        kind, _, size = _E57_PACKET.unpack(reader.read(at, 4, f"{what} data packet"))
        size += 1
        if kind not in (0, 1, 2) or size < 4 or at + size > end:
            raise InputError(
                path,
                f"{what} has a corrupt data packet at logical byte {at} (type {kind}, {size} "
                f"bytes in a section ending at {end})",
            )
        if kind == 1:
            lengths = _e57_packet_streams(path, reader, at, size, len(need), what)
            have = [h + n for h, n in zip(have, lengths)]
            short = sum(h < n for h, n in zip(have, need))
        at += size
    if at < end and short:
        raise InputError(
            path,
            f"{what}'s binary section has more than {E57_MAX_PACKETS} packets (E57 packets hold "
            "up to 64 kB each)",
        )
    return have


def _e57_packet_streams(
    path: str, reader: _E57Reader, at: int, size: int, streams: int, what: str
) -> tuple[int, ...]:
    """The bytestream lengths a data packet of ``size`` bytes at logical ``at`` declares (one per
    field, all inside the packet)."""
    count = struct.unpack("<H", reader.read(at + 4, 2, f"{what} data packet"))[0]
    lengths = struct.unpack(f"<{count}H", reader.read(at + 6, 2 * count, f"{what} data packet"))
    if count != streams or 6 + 2 * count + sum(lengths) > size:
        raise InputError(
            path,
            f"{what} has a corrupt data packet at logical byte {at} ({count} bytestreams of "
            f"{sum(lengths)} bytes "
            f"in {size} bytes; {streams} fields declared)",
        )
    return lengths
