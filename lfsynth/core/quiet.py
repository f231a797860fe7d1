"""Keeping the chatter of native libraries off the user's terminal.

libpng (through OpenCV), RPly (through Open3D), Open3D itself and Dr.Jit print warnings straight
to the process's stderr, below Python, so they cannot be caught as Python warnings. Code that
calls them runs inside :func:`native_chatter`, which points file descriptor 2 at ``/dev/null``
for the duration (unless :data:`VERBOSE`, set by ``lfsynth --verbose``). Problems are still
reported: as the library's return value or exception, which lfsynth turns into one line.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: Let native libraries print (``lfsynth --verbose``).
VERBOSE = False

_lock = threading.RLock()
_depth = 0
_saved_fd: int | None = None


@contextmanager
def native_chatter() -> Iterator[None]:
    """Silence what native code writes to stderr inside the block (nothing when VERBOSE).

    Nested and threaded use is safe: stderr is redirected while any block is active.
    """
    global _depth, _saved_fd
    if VERBOSE:
        yield
        return
    with _lock:
        if _depth == 0:
            try:
                sys.stderr.flush()
            except (OSError, ValueError):
                pass
            try:
                _saved_fd = os.dup(2)
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, 2)
                os.close(null)
            except OSError:
                _saved_fd = None
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0 and _saved_fd is not None:
                os.dup2(_saved_fd, 2)
                os.close(_saved_fd)
                _saved_fd = None
