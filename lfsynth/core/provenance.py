"""What a light field records about how it was made: the job behind it and the library versions.

:class:`JobRecord` is the part of a :class:`~lfsynth.core.job.LightFieldJob` that a
:class:`~lfsynth.core.writer.LightFieldWriter` needs: the output policy, the provenance gathered
while the job runs, its timings, and the ``job`` entry of ``/meta/provenance``. The writer
imports this module, never :mod:`lfsynth.core.job` (which imports the writer).
"""

from __future__ import annotations

import datetime as _dt
import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

import h5py
import numpy as np

from lfsynth.core import __version__
from lfsynth.core.outputs import check_output

__all__ = ["JobRecord", "json_default", "library_versions"]


class JobRecord:
    """The output policy, provenance and timings of one run that writes the light field ``out``.

    Args:
        out: the output ``.h5``.
        inputs: files and folders the command reads (the output may not be one of them).
        overwrite: replace an existing output.
        command: what runs, e.g. ``"import hci2016"`` (recorded in the provenance).

    Raises:
        InputError: the output may not be written (:func:`lfsynth.core.outputs.check_output`).
    """

    def __init__(
        self,
        out: str | os.PathLike,
        *,
        inputs: Iterable[str | os.PathLike | None] = (),
        overwrite: bool = False,
        command: str = "",
    ):
        self.inputs = [os.path.abspath(os.fspath(p)) for p in inputs if p is not None]
        self.overwrite = overwrite
        self.command = command
        self.out = check_output(out, inputs=self.inputs, overwrite=overwrite)
        self.provenance: dict = {}
        self.timings: dict[str, float] = {}
        self.started = _dt.datetime.now(_dt.UTC)

    def check(self) -> str:
        """Check the output policy again (the writer does, once it holds the lock)."""
        return check_output(self.out, inputs=self.inputs, overwrite=self.overwrite)

    @contextmanager
    def timed(self, name: str) -> Iterator[None]:
        """Add the seconds the block takes to ``timings[name + "_s"]``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            key = f"{name}_s"
            self.timings[key] = self.timings.get(key, 0.0) + time.perf_counter() - t0

    def record(self) -> dict:
        """The ``job`` entry of ``/meta/provenance``."""
        finished = _dt.datetime.now(_dt.UTC)
        return {
            "command": self.command,
            "inputs": self.inputs,
            "lfsynth": __version__,
            "started": self.started.isoformat(timespec="seconds"),
            "finished": finished.isoformat(timespec="seconds"),
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
        }


def library_versions() -> dict[str, str]:
    """Versions of lfsynth and the libraries that shape its files (root attribute ``versions``)."""
    return {
        "lfsynth": __version__,
        "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version,
        "numpy": np.__version__,
    }


def json_default(value):
    """``default=`` of :func:`json.dumps` for the documents a light field stores: arrays as lists,
    NumPy scalars as numbers, non-finite floats as text."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
