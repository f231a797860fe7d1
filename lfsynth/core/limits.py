"""Bounds on what a file may declare before lfsynth allocates memory or time for it.

Every reader checks a declared size (a grid, an image's width and height, a point count, a JSON
nesting depth) against these bounds *before* it decodes or allocates, so a small malicious or
corrupt file cannot make lfsynth allocate gigabytes or loop for hours. The bounds are generous
for real data (a Lytro Illum raw is 40 MP, a Raytrix R42 raw 42 MP, the largest archive grids
17×17 views) and can be raised:

* ``LFSYNTH_MAX_PIXELS`` (environment) or ``lfsynth --max-pixels N``: the largest image, raw or
  view, in pixels (default 2**28 = 268 MP).
* ``LFSYNTH_MAX_VIEWS`` or ``lfsynth --max-views N``: the most views of one light field
  (default 4096, a 64×64 grid).
* ``LFSYNTH_MAX_TOTAL_PIXELS`` or ``lfsynth --max-total-pixels N``: the most pixels of all the
  images one input declares together, e.g. every view of a folder (default 2**30 = 1.07 GP).
* ``LFSYNTH_READ_TIMEOUT_S`` or ``lfsynth --read-timeout S``: how long the structure of an
  untrusted HDF5 file may take to read (default 60 s; see :mod:`lfsynth.core.hdf5`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

from lfsynth.core.errors import InputError

#: Largest image (raw, view, mask) in pixels: ``Y * X``.
MAX_PIXELS = int(os.environ.get("LFSYNTH_MAX_PIXELS", 2**28))
#: Most views of one light field: ``V * H``.
MAX_VIEWS = int(os.environ.get("LFSYNTH_MAX_VIEWS", 4096))
#: Most colour channels of an image.
MAX_CHANNELS = 4
#: Deepest nesting of a JSON or XML document lfsynth parses (LFP metadata, picks, /meta).
MAX_NESTING = 64
#: Most objects (groups, datasets, links) in an HDF5 file lfsynth reads.
MAX_HDF5_OBJECTS = 10_000
#: Seconds the structure of an untrusted HDF5 file may take to read.
READ_TIMEOUT_S = float(os.environ.get("LFSYNTH_READ_TIMEOUT_S", 60.0))
#: Most points of a scan (a 300 M-point terrestrial scan is about 7 GB in float64).
MAX_SCAN_POINTS = 300_000_000
#: Largest magnitude of a scan coordinate, in the file's units (a million kilometres in metres):
#: far below float64's 1.8e308, so that products and sums of squares of coordinates cannot
#: overflow.
MAX_SCAN_COORDINATE = 1e12
#: Most pixels of all images one input declares together (every view of a folder, every frame
#: of a capture): ``Σ Y * X``, never less than :data:`MAX_PIXELS` (default 2**30 = 1.07 GP,
#: 3.2 GB as 8-bit RGB; a 17×17 Stanford grid of 1400×1024 views is 0.41 GP).
MAX_TOTAL_PIXELS = int(os.environ.get("LFSYNTH_MAX_TOTAL_PIXELS", 2**30))
#: Deepest nesting of groups in an HDF5 file lfsynth reads (lfsynth writes four levels).
MAX_HDF5_DEPTH = 32


_DEFAULTS = (MAX_PIXELS, MAX_VIEWS, READ_TIMEOUT_S, MAX_TOTAL_PIXELS)


def configure(
    max_pixels: int | None = None,
    max_views: int | None = None,
    read_timeout_s: float | None = None,
    max_total_pixels: int | None = None,
) -> None:
    """Set the bounds for this process (the CLI's ``--max-pixels``, ``--max-views``,
    ``--read-timeout``, ``--max-total-pixels``); None restores a bound's default (from the
    environment or built in)."""
    global MAX_PIXELS, MAX_VIEWS, READ_TIMEOUT_S, MAX_TOTAL_PIXELS
    MAX_PIXELS = int(max_pixels) if max_pixels is not None else _DEFAULTS[0]
    MAX_VIEWS = int(max_views) if max_views is not None else _DEFAULTS[1]
    READ_TIMEOUT_S = float(read_timeout_s) if read_timeout_s is not None else _DEFAULTS[2]
    MAX_TOTAL_PIXELS = int(max_total_pixels) if max_total_pixels is not None else _DEFAULTS[3]


def check_grid(path: str | os.PathLike, rows: int, cols: int, what: str = "grid") -> None:
    """InputError unless ``rows × cols`` views are positive integers within :data:`MAX_VIEWS`."""
    _check_product(
        path,
        rows,
        cols,
        MAX_VIEWS,
        f"{what} {rows}x{cols} (rows x columns): both must be positive integers",
        lambda: (
            f"{what} {rows}x{cols} (rows x columns) is {rows * cols} views, more than the limit "
            f"of {MAX_VIEWS} (raise it with --max-views)"
        ),
    )


def check_pixels(path: str | os.PathLike, height: int, width: int, what: str = "image") -> None:
    """InputError unless a ``height × width`` image is positive and within :data:`MAX_PIXELS`."""
    _check_product(
        path,
        height,
        width,
        MAX_PIXELS,
        f"{what} size {height}x{width} (height x width): both must be positive integers",
        lambda: (
            f"{what} of {height}x{width} px (height x width) is {height * width / 1e6:.0f} MP, "
            f"more than the limit of {MAX_PIXELS / 1e6:.0f} MP (raise it with --max-pixels)"
        ),
    )


def _check_product(path, a, b, limit: int, malformed: str, too_many: Callable[[], str]) -> None:
    """InputError ``malformed`` unless ``a`` and ``b`` are positive integers, ``too_many()``
    when ``a * b`` exceeds ``limit``."""
    if not (_is_int(a) and _is_int(b)) or a < 1 or b < 1:
        raise InputError(path, malformed)
    if a * b > limit:
        raise InputError(path, too_many())


def check_total_pixels(
    path: str | os.PathLike, total: int, count: int, what: str = "images"
) -> None:
    """InputError when ``count`` images of ``total`` pixels together (``Σ Y * X``, from their
    headers, before any is decoded) exceed :data:`MAX_TOTAL_PIXELS` (never below
    :data:`MAX_PIXELS`)."""
    most = max(MAX_TOTAL_PIXELS, MAX_PIXELS)
    if total > most:
        raise InputError(
            path,
            f"{count} {what} of {total / 1e6:.0f} MP together are more than the limit of "
            f"{most / 1e6:.0f} MP for one input (raise it with --max-total-pixels)",
        )


def max_chunk_bytes() -> int:
    """Largest chunk of an HDF5 dataset lfsynth reads, in bytes before compression: one image at
    :data:`MAX_PIXELS` of :data:`MAX_CHANNELS` float32 channels (lfsynth writes one view per
    chunk; 4.3 GB at the default bound, 17 MB at ``--max-pixels 1048576``)."""
    return MAX_PIXELS * MAX_CHANNELS * 4


def check_memory(path: str | os.PathLike, nbytes: float, what: str) -> None:
    """InputError when ``what`` needs more than the memory this machine has available."""
    available = available_memory()
    if available is not None and nbytes > available:
        raise InputError(
            path,
            f"{what} needs {nbytes / 1e9:.1f} GB of memory, {available / 1e9:.1f} GB are available",
        )


def available_memory() -> int | None:
    """Bytes of memory available to this process: ``MemAvailable`` of /proc/meminfo, capped by
    ``RLIMIT_AS``; None where neither is known."""
    limits = []
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limits.append(int(line.split()[1]) * 1024)
                    break
    except OSError:
        pass
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            limits.append(int(soft))
    except (ImportError, ValueError, OSError):
        pass
    return min(limits) if limits else None


def _is_int(value) -> bool:
    try:
        return float(value).is_integer() and math.isfinite(float(value))
    except (TypeError, ValueError, OverflowError):
        return False


def read_bounded(path: str | os.PathLike, most: int, what: str = "file", hint: str = "") -> bytes:
    """The whole of a file that may hold at most ``most`` bytes; its size is checked before it
    is read.

    Raises:
        InputError: naming ``path``: missing, unreadable, or larger than ``most`` (``what`` names
            the kind of file in the message, e.g. "rig manifest"; ``hint`` is appended to it).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, f"{what} not found")
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            data = fh.read(most + 1) if size <= most else b""
    except OSError as exc:
        raise InputError(path, f"cannot read the {what} ({exc.strerror or exc})") from None
    if size > most or len(data) > most:
        raise InputError(
            path,
            f"{what} of {byte_text(max(size, len(data)))} is larger than the "
            f"{byte_text(most)} such a file may hold{hint}",
        )
    return data


def byte_text(count: int) -> str:
    """A byte count for a message: ``"512 bytes"``, ``"4.2 kB"``, ``"64.0 MB"``, ``"1.3 GB"``."""
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= size:
            return f"{count / size:.1f} {unit}"
    return f"{int(count)} bytes"
