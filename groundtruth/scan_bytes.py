"""A scan file read within bounds: its head, its size, its text lines chunk by chunk against a
line pattern, and the counts it declares against the limit and the bytes that hold them.

The shared part of the format checks of :mod:`.scanheaders`.
"""

from __future__ import annotations

import os
import re

from lfsynth.core import limits
from lfsynth.core.errors import InputError

#: Longest PLY or PCD header read (bytes).
MAX_HEADER_BYTES = 65536
#: Longest line of a text scan (bytes); longer lines are refused, so a chunk stays bounded.
MAX_LINE_BYTES = 65536
#: Bytes read at a time when the lines of a text scan are checked.
CHUNK_BYTES = 1 << 22

# One number as C's strtod/sscanf read it (nan and inf too: the reader refuses them later,
# naming them as non-finite coordinates).
# Atomic and possessive, so a long run of digits cannot make the line patterns backtrack.
NUMBER = rb"(?>[-+]?(?:\d++(?:\.\d*+)?+|\.\d++)(?:[eE][-+]?\d++)?+|[-+]?(?i:nan|inf(?:inity)?))"
NUMBERS = rb"[ \t]*+" + NUMBER + rb"(?:[ \t]++" + NUMBER + rb")*+[ \t]*+"
BLANK = rb"[ \t]*+"
COMMENT = rb"[ \t]*+#.*"
_ANY_LINE = re.compile(rb"^[ \t]*\S", re.M)


# ----- text lines --------------------------------------------------------------------------
class LinePattern:
    """A pattern every line of a text part must match: ``good`` (bytes regex of one line without
    its line end) and ``what`` a line should be, for messages (``"3 numbers (x y z)"``)."""

    def __init__(self, good: bytes, what: str):
        self.what = what
        self.whole = re.compile(rb"(?:(?:" + good + rb")\r?\n)*+(?:(?:" + good + rb")\r?)?+")
        self.bad = re.compile(rb"^(?!(?:" + good + rb")\r?$).*$", re.M)

    def check(self, path: str, chunk: bytes, line_no: int) -> None:
        """InputError naming the first line of ``chunk`` (whose first line is ``line_no``)
        that does not match."""
        if self.whole.fullmatch(chunk):
            return
        found = self.bad.search(chunk)
        if found:
            number = line_no + chunk.count(b"\n", 0, found.start())
            raise InputError(
                path, f"line {number} is not {self.what}: {line_excerpt(found.group())}"
            )


def scan_lines(
    path: str,
    offset: int,
    pattern: LinePattern,
    count: re.Pattern | None = None,
    first_line: int = 1,
) -> int:
    """Check that every line of ``path`` from byte ``offset`` on matches ``pattern``, chunk by
    chunk; returns how many lines ``count`` (a MULTILINE regex) matches, or without it how
    many lines are not blank.

    Raises:
        InputError: the first line that does not match (its number and start), or a line
            longer than :data:`MAX_LINE_BYTES`.
    """
    lines, line_no = 0, first_line
    for chunk in line_chunks(path, offset, first_line):
        pattern.check(path, chunk, line_no)
        lines += nonblank_lines(chunk) if count is None else len(count.findall(chunk))
        line_no += chunk.count(b"\n")
    return lines


_BLANK_LINE = re.compile(rb"(?:^|\n)[ \t\r]*(?:\n|$)")


def nonblank_lines(chunk: bytes) -> int:
    """Lines of ``chunk`` that hold something other than spaces."""
    if _BLANK_LINE.search(chunk):
        return len(_ANY_LINE.findall(chunk))
    return chunk.count(b"\n") + (not chunk.endswith(b"\n"))


def line_chunks(path: str, offset: int, first_line: int):
    """The bytes of ``path`` from ``offset`` in pieces that end at a line end (the last piece
    at the end of the file), each at most about :data:`CHUNK_BYTES` + :data:`MAX_LINE_BYTES`."""
    line_no = first_line
    with open_binary(path) as fh:
        fh.seek(offset)
        rest = b""
        while True:
            block = fh.read(CHUNK_BYTES)
            if not block:
                break
            data = rest + block
            cut = data.rfind(b"\n") + 1
            rest = data[cut:]
            if len(rest) > MAX_LINE_BYTES:
                number = line_no + data.count(b"\n", 0, cut)
                raise InputError(
                    path,
                    f"line {number} is longer than {MAX_LINE_BYTES} bytes (a text scan expected)",
                )
            if cut:
                line_no += data.count(b"\n", 0, cut)
                yield data[:cut]
        if rest:
            yield rest


def line_excerpt(line: bytes, size: int = 40) -> str:
    """A line for a message: printable, one line, at most ``size`` characters."""
    text = line.rstrip(b"\r").decode("latin-1")
    return repr(text[:size] + ("..." if len(text) > size else ""))


def _unreadable(path: str, exc: OSError) -> InputError:
    """The InputError of a scan file the system cannot read."""
    return InputError(path, f"cannot read the file ({exc.strerror or exc})")


def open_binary(path: str):
    """``path`` opened for reading bytes (InputError when it cannot be)."""
    try:
        return open(path, "rb")
    except OSError as exc:
        raise _unreadable(path, exc) from None


def file_size(path: str) -> int:
    """The size of ``path`` in bytes (InputError when it cannot be read)."""
    try:
        return os.path.getsize(path)
    except OSError as exc:
        raise _unreadable(path, exc) from None


def file_head(path: str, size: int) -> bytes:
    """The first ``size`` bytes of ``path`` (fewer when it is shorter)."""
    with open_binary(path) as fh:
        try:
            return fh.read(size)
        except OSError as exc:
            raise _unreadable(path, exc) from None


def header_line_end(head: bytes, offset: int) -> int:
    """Where the header line starting at ``offset`` ends (its newline, or the end of a file
    shorter than :data:`MAX_HEADER_BYTES`); -1 past the header limit or the end of the file."""
    end = head.find(b"\n", offset)
    if end < 0 and offset < len(head) <= MAX_HEADER_BYTES:
        end = len(head)
    return end if end < MAX_HEADER_BYTES else -1


def header_count(path: str, text: str, what: str) -> int:
    """A non-negative decimal integer from a header, or InputError naming ``what``."""
    if not re.fullmatch(r"\+?\d{1,30}", text):
        raise InputError(path, f"{what} {text[:20]!r} is not a non-negative integer")
    return int(text)


def check_points(path: str, points: int, what: str = "points") -> None:
    """InputError when a declared number of points exceeds
    :data:`lfsynth.core.limits.MAX_SCAN_POINTS`."""
    if points > limits.MAX_SCAN_POINTS:
        raise InputError(
            path, f"declares {points} {what}, more than the limit of {limits.MAX_SCAN_POINTS}"
        )


def columns_pattern(columns: int, exact: bool = False) -> bytes:
    """Pattern of a line of at least (``exact``: exactly) ``columns`` numbers."""
    repeat = str(columns - 1).encode() + (b"" if exact else b",")
    return rb"[ \t]*+" + NUMBER + rb"(?:[ \t]++" + NUMBER + rb"){" + repeat + rb"}+[ \t]*+"


def check_fits(
    path: str, records: int, record_bits: int, have_bytes: int, what: str, where: str
) -> None:
    """InputError when ``records`` records (points) of at least ``record_bits`` bits each cannot
    fit in the ``have_bytes`` bytes of ``where`` (e.g. "file", "file's cartesianX data"):
    a count a file declares is bounded by what the file holds before anything is allocated."""
    if records * record_bits > 8 * have_bytes:
        raise InputError(
            path,
            f"{what} declares {records} points, more than the {where} "
            f"({limits.byte_text(have_bytes)}) can hold "
            f"at {record_bits} bits or more each",
        )
