"""PFM (portable float map) reader and writer.

Format: a text header ``Pf`` (1 channel) or ``PF`` (3 channels), then ``width height``, then a
scale whose sign gives the byte order (negative = little-endian) and whose absolute value is
the unit of the samples (the Netpbm definition; the HCI benchmark toolkit multiplies by it, as
:func:`read_pfm` does — OpenCV divides), each on its own line, with ``#`` comment lines allowed
before each; then float32 samples, rows stored bottom-to-top. Arrays here are top-to-bottom,
float32 [Y, X] or [Y, X, 3]; :func:`write_pfm` writes a scale of ±1.
"""

from __future__ import annotations

import math
import os

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError

#: Comment lines read between header lines, at most, and their longest (bytes).
MAX_COMMENT_LINES = 64
MAX_COMMENT_BYTES = 1024


def pfm_header(path: str | os.PathLike) -> tuple[int, int, int, float, int]:
    """``(Y, X, C, scale, data_offset)`` a PFM file declares, read from its first bytes (nothing
    decoded); the file's size is checked against them.

    Raises:
        InputError: missing or unreadable file, a bad header, or a size that does not match it.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_COMMENT_LINES * (MAX_COMMENT_BYTES + 1) + 3 * 65)
            size = os.fstat(fh.fileno()).st_size
    except OSError as exc:
        raise InputError(path, exc.strerror or "cannot read file") from None
    fields, pos, comments = [], 0, 0
    while len(fields) < 3:
        end = data.find(b"\n", pos)
        line = data[pos:end].strip() if end >= 0 else b""
        if (
            end >= 0
            and line.startswith(b"#")
            and comments < MAX_COMMENT_LINES
            and end - pos <= MAX_COMMENT_BYTES
        ):
            comments += 1  # a comment line before a header line: skipped, as the HCI toolkit reads
        elif end < 0 or end - pos > 64:
            raise InputError(
                path, "not a PFM file (header lines 'Pf|PF', 'width height', 'scale' missing)"
            )
        else:
            fields.append(line)
        pos = end + 1
    magic, dims, scale_text = fields
    if magic not in (b"Pf", b"PF"):
        raise InputError(path, f"not a PFM file (magic {magic[:8]!r}, expected b'Pf' or b'PF')")
    try:
        width, height = (int(t) for t in dims.split())
        scale = float(scale_text)
    except ValueError:
        raise InputError(
            path, f"bad PFM header (size {dims[:32]!r}, scale {scale_text[:32]!r})"
        ) from None
    if width <= 0 or height <= 0 or scale == 0 or not math.isfinite(scale):
        raise InputError(path, f"bad PFM header (size {width}x{height}, scale {scale})")
    channels = 3 if magic == b"PF" else 1
    expected = width * height * channels * 4
    if size - pos != expected:
        raise InputError(
            path,
            f"PFM data is {size - pos} bytes, expected {expected} for "
            f"{width}x{height}x{channels} float32",
        )
    return height, width, channels, scale, pos


def read_pfm(path: str | os.PathLike) -> np.ndarray:
    """Read a PFM file: float32 [Y, X] (``Pf``) or [Y, X, 3] (``PF``), top row first, the
    samples times the header's |scale|. The declared size is checked (:func:`pfm_header`,
    ``lfsynth.core.limits``) before the samples are read."""
    path = os.fspath(path)
    height, width, channels, scale, pos = pfm_header(path)
    limits.check_pixels(path, height, width)
    try:
        with open(path, "rb") as fh:
            fh.seek(pos)
            data = fh.read(width * height * channels * 4)
    except OSError as exc:
        raise InputError(path, exc.strerror or "cannot read file") from None
    if len(data) != width * height * channels * 4:
        raise InputError(path, "PFM data changed while it was read")
    dtype = "<f4" if scale < 0 else ">f4"
    image = np.frombuffer(data, dtype=dtype).astype(np.float32)
    if abs(scale) != 1.0:  # the samples are in units of |scale|
        with np.errstate(over="ignore", invalid="ignore"):
            image *= np.float32(abs(scale))
    image = image.reshape((height, width, channels) if channels == 3 else (height, width))
    return np.ascontiguousarray(image[::-1])


def write_pfm(path: str | os.PathLike, image: np.ndarray, little_endian: bool = True) -> None:
    """Write float [Y, X] or [Y, X, 3] (top row first) as PFM, little-endian by default."""
    image = np.asarray(image, dtype=np.float32)
    if image.ndim == 3 and image.shape[2] == 3:
        magic = b"PF"
    elif image.ndim == 2:
        magic = b"Pf"
    else:
        raise ValueError(f"PFM holds [Y, X] or [Y, X, 3] images, got shape {image.shape}")
    height, width = image.shape[:2]
    scale = b"-1" if little_endian else b"1"
    samples = image[::-1].astype("<f4" if little_endian else ">f4")
    with open(path, "wb") as fh:
        fh.write(magic + b"\n" + f"{width} {height}".encode() + b"\n" + scale + b"\n")
        fh.write(samples.tobytes())
