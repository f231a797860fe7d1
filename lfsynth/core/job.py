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

The job's state (output policy, provenance, timings) is a
:class:`~lfsynth.core.provenance.JobRecord`, the part the writer needs; this module adds
:meth:`LightFieldJob.writer` on top of the writer.
"""

from __future__ import annotations

from lfsynth.core.provenance import JobRecord
from lfsynth.core.writer import LightFieldWriter

__all__ = ["LightFieldJob"]


class LightFieldJob(JobRecord):
    """One run of a command that writes the light field ``out`` (see the module docstring); its
    arguments, output policy, provenance and timings are those of
    :class:`~lfsynth.core.provenance.JobRecord`."""

    def writer(self, camera, **options) -> LightFieldWriter:
        """A :class:`~lfsynth.core.writer.LightFieldWriter` of ``out`` for this job (``options`` as
        for the writer, without ``overwrite``)."""
        return LightFieldWriter(self.out, camera, job=self, **options)
