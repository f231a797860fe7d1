"""The skeleton of every command that writes a light field.

``lfsynth render``, ``import``, ``capture gantry|lytro|raytrix`` and ``groundtruth register``
all run the same way::

    job = LightFieldJob(out, inputs=[raw, white], overwrite=overwrite, command="capture lytro")
    ...                                    # settings checked, inputs read (job.timed("decode"))
    with job.writer(camera, linear_dtype=np.float16) as writer:   # OUT.lock held, OUT.partial
        for v, h in writer.pending():
            writer.write_view(v, h, image, linear=linear)
        writer.write_extra("capture/weight", weights)              # declared in lfsynth.core.schema
    job.provenance["calibration"] = report                          # before the block ends

1. :class:`LightFieldJob` checks the output policy (:mod:`lfsynth.core.outputs`) at once, before any
   expensive work: an existing output without ``overwrite``, an output that is one of the
   inputs, a folder where the file goes.
2. :meth:`LightFieldJob.writer` opens a :class:`~lfsynth.core.writer.LightFieldWriter`, which takes
   the output's lock and writes ``OUT.partial``, resuming an interrupted run of the same job.
3. When the ``with`` block completes, the writer records ``/meta/provenance``: the job's
   ``provenance`` plus a ``job`` entry (command, inputs, lfsynth version, start and end, the
   ``timings_s`` gathered with :meth:`LightFieldJob.timed`); then renames the file into place.
   An exception leaves ``OUT.partial`` for a later resume and releases the lock. A write that
   fails (a full disk …) raises :class:`~lfsynth.core.outputs.WriteFailed` at once, one line naming
   the output, and keeps ``OUT.partial`` only when it reads back and the job does not
   overwrite (:mod:`lfsynth.core.writer`).
"""

from __future__ import annotations

import datetime as _dt
import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

from lfsynth.core.outputs import check_output


class LightFieldJob:
    """One run of a command that writes the light field ``out`` (see the module docstring).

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

    def writer(self, camera, **options):
        """A :class:`~lfsynth.core.writer.LightFieldWriter` of ``out`` for this job (``options`` as
        for the writer, without ``overwrite``)."""
        from lfsynth.core.writer import LightFieldWriter

        return LightFieldWriter(self.out, camera, job=self, **options)

    def record(self) -> dict:
        """The ``job`` entry of ``/meta/provenance``."""
        from lfsynth.core import __version__

        finished = _dt.datetime.now(_dt.UTC)
        return {
            "command": self.command,
            "inputs": self.inputs,
            "lfsynth": __version__,
            "started": self.started.isoformat(timespec="seconds"),
            "finished": finished.isoformat(timespec="seconds"),
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
        }
