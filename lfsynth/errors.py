"""Errors that reach the user as one line.

:class:`InputError` is bad input: a file or folder that cannot be used, with the path and the
problem. The CLI prints ``lfsynth: error: <path>: <problem>`` and exits 2, without a traceback.
"""
from __future__ import annotations

import os


class InputError(Exception):
    """Bad input: ``path`` cannot be used because of ``problem`` (one line, no traceback)."""

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
