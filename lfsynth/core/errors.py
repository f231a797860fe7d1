"""Errors that reach the user as one line, and how sizes are written in them.

:class:`InputError` is bad input: a file or folder that cannot be used, with the path and the
problem. The CLI prints ``lfsynth: error: <path>: <problem>`` and exits 2, without a traceback.
Image sizes are always written height first (:func:`size_text`), as ``--resolution`` takes them.
"""

from __future__ import annotations

import os


class InputError(Exception):
    """Bad input: ``path`` cannot be used because of ``problem`` (one line, no traceback)."""

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def size_text(height: int, width: int) -> str:
    """An image size as every lfsynth message writes it: ``"48x64 px (height x width)"``, the
    order of ``--resolution`` and of array shapes ``[Y, X]``."""
    return f"{int(height)}x{int(width)} px (height x width)"


def shown(value, size: int = 40) -> str:
    """A value as a message shows it: its ``repr`` (bytes decoded, arrays as lists) on one line,
    cut to ``size`` characters."""
    import numpy as np

    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    elif isinstance(value, np.ndarray):
        value = value.tolist()
    text = repr(value).replace("\n", "\\n")
    return text if len(text) <= size else text[: size - 3] + "..."
