"""Keeping Blender's own progress lines off the terminal.

Blender and Cycles print their progress to the process's stdout below Python (C level), so they
cannot be redirected as ``sys.stdout``: :func:`silenced_stdout` points file descriptor 1 at
``/dev/null`` for the duration. Shared by the Blender backend, its device probe and the .blend
reader, so that none of them imports another for it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def silenced_stdout() -> Iterator[None]:
    """Silence Blender's own progress lines on stdout (C level) for the duration."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
