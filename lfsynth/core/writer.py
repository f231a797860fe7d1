"""Atomic, resumable writer of lfsynth HDF5 light fields (format spec: docs/format.md).

The writer fills ``OUT.h5.partial`` view by view and records each finished view in
``/view_complete``, flushing after every view. Only when every view (and any reference-view
ground truth) is written does :meth:`LightFieldWriter.finalize` mark the file complete, fsync it
and rename it to ``OUT.h5``. A writer killed mid-way therefore leaves only the ``.partial`` file,
which never opens as a complete light field; running the same job again reopens it and skips
the views already written. A write that fails (a full disk, a quota, a file size limit) stops the
writer at once (:class:`~lfsynth.core.outputs.WriteFailed`, one line naming the output): the
``.partial`` file is kept when it still opens with the views written so far (the next run
resumes it) and removed otherwise; HDF5 writes go through
:class:`~lfsynth.core.h5write.GuardedFile`, so the library never sees the failure and closes the
file cleanly::

    with LightFieldWriter("out.h5", camera, gt=("depth", "normals")) as w:
        for v, h in w.pending():
            w.write_view(v, h, image, depth=depth, normals=normals)
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import os
import warnings
from collections.abc import Iterable, Mapping
from contextlib import contextmanager

import h5py
import numpy as np

from lfsynth.core import regions, schema
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError
from lfsynth.core.h5write import GuardedFile, close_h5
from lfsynth.core.hdf5 import check_in_child
from lfsynth.core.outputs import (
    NO_ROOM,
    OutputLock,
    WriteFailed,
    partial_path,
    removed_outcome,
    write_reason,
)
from lfsynth.core.provenance import JobRecord, json_default, library_versions
from lfsynth.core.schema import Coverage
from lfsynth.core.writer_layout import WriterLayout

__all__ = ["LightFieldWriter", "library_versions", "partial_path"]


def _step(method):
    """A method of :class:`LightFieldWriter` that touches the file: refused once a write has
    failed, and ended by a write that fails in it (:meth:`LightFieldWriter._writing`)."""

    @functools.wraps(method)
    def run(self, *args, **kwargs):
        with self._writing():
            return method(self, *args, **kwargs)

    return run


class LightFieldWriter:
    """Write a light field view by view, atomically and resumably.

    Args:
        path: final file name (``.h5``); the work happens in ``path + ".partial"``.
        camera: the camera grid of the light field.
        gt: names of the layer-0 GT datasets stored for every view, written with each view
            (keys of :data:`schema.GT_SPECS`). ``disparity`` and ``valid`` come with ``depth``.
        reference_gt: names of layer-0 GT datasets stored for the reference view only, written
            once with :meth:`write_reference_gt` (real captures: GT of the centre view).
        layers: extra depth layers stored for every view (e.g. ``(1,)``): depth, disparity, valid.
        layer_extras: optional datasets of every extra layer (:data:`schema.LAYER_EXTRAS`, e.g.
            ``("disparity_vertical",)``), given with each view's layer data.
        reference_layers: extra depth layers stored for the reference view only.
        reference_view: the view that reference-only GT belongs to; default the centre view.
        render_datasets: image-quality datasets ``/render/<name>`` written with every view
            (names of :data:`schema.RENDER_DATASETS`: ``spp``, ``noise_p99`` …).
        channels: colour channels of ``/views`` (1, 3 or 4).
        linear_dtype: ``np.float16`` or ``np.float32`` to store ``/views_linear``; None for none.
        source, scene, category: root attributes.
        meta: JSON-serialisable documents for ``/meta/<name>`` (scene, render, provenance).
        label_names: ``{label: name}`` for ``/gt/labels``.
        material_classes: class names for ``/gt/material``.
        compression: gzip level 0-9 for all pixel datasets (0 = none).
        overwrite: replace an existing complete file (and any partial one); the old file stays
            until the new one is complete.
        fingerprint: JSON-serialisable settings of the job (scene, renderer, samples …) that must
            match for a partial file to be resumed; views of other settings are never mixed.
        job: the :class:`~lfsynth.core.job.LightFieldJob` this writer belongs to (its inputs, output
            policy, provenance and timings: a :class:`~lfsynth.core.provenance.JobRecord`);
            default a job of ``path`` alone.

    Raises:
        InputError: the output policy refuses ``path`` (it exists and ``overwrite`` is False, it
            is an input of the job, it is a folder …), another process is writing it, or it
            cannot be created. :class:`~lfsynth.core.outputs.WriteFailed` (an InputError) from this
            or any later method: a write failed (see the module docstring); the writer is then
            closed, its lock released, and every later call raises the same error.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        camera: CameraGrid,
        *,
        gt: Iterable[str] = (),
        reference_gt: Iterable[str] = (),
        layers: Iterable[int] = (),
        reference_layers: Iterable[int] = (),
        layer_extras: Iterable[str] = (),
        reference_view: tuple[int, int] | None = None,
        render_datasets: Iterable[str] = (),
        channels: int = 3,
        linear_dtype=None,
        source: str = "lfsynth",
        scene: str = "",
        category: str = "",
        meta: Mapping[str, Mapping] | None = None,
        label_names: Mapping[int, str] | None = None,
        material_classes: Iterable[str] = schema.MATERIAL_CLASSES,
        compression: int = schema.GZIP_LEVEL,
        overwrite: bool = False,
        fingerprint: Mapping | None = None,
        job: JobRecord | None = None,
    ):
        self.job = job if job is not None else JobRecord(path, overwrite=overwrite)
        self.path = self.job.out
        self.partial = partial_path(self.path)
        self.camera = camera
        self.spec = WriterLayout.declare(
            camera, gt, reference_gt, layers, reference_layers, layer_extras, reference_view,
            render_datasets, channels, linear_dtype, compression,
        )  # fmt: skip
        self.layout = self.spec.document(fingerprint)
        meta = dict(meta or {})
        if "provenance" in meta:
            self.job.provenance.update(meta.pop("provenance"))
        self.file: h5py.File | None = None
        self._guard: GuardedFile | None = None
        self._failure: tuple[str, str] | None = None  # (reason, outcome) once a write failed
        self.lock = OutputLock(self.path).acquire()
        try:
            self._start((source, scene, category), meta, label_names, material_classes)
        except BaseException:
            if self._guard is not None:
                close_h5(self.file, self._guard)
            self.lock.release()
            raise

    @property
    def reference_view(self) -> tuple[int, int]:
        """The view that reference-only GT belongs to."""
        return self.spec.reference_view

    # ----- set-up -----------------------------------------------------------------------------
    def _start(self, *skeleton) -> None:
        """Holding the lock: check the output policy again, then resume ``OUT.partial`` or create
        it (``skeleton``: the arguments of :meth:`WriterLayout.create` after the document)."""
        self.job.check()  # again, now that no other writer can create the output
        if self.job.overwrite and os.path.lexists(self.partial):
            os.remove(self.partial)
        try:
            with self._writing():
                self.file = self._resume() or self._create(*skeleton)
        except OSError as exc:
            raise InputError(
                self.partial,
                f"cannot write the light field ({exc.strerror or str(exc).splitlines()[0]})",
            ) from None

    def _open(self, mode: str) -> h5py.File:
        """``OUT.partial`` as an h5py file written through a :class:`GuardedFile` (``"w"``: a
        new file, ``"r+"``: the existing one)."""
        self._guard = GuardedFile(self.partial, mode)
        try:
            self.file = h5py.File(self._guard, mode)
        except BaseException:
            self._guard.close()
            raise
        return self.file

    def _resume(self) -> h5py.File | None:
        if not os.path.exists(self.partial):
            return None
        try:
            check_in_child(self.partial)  # a partial left by a crash mid-write may be corrupt
            f = self._open("r+")
        except (InputError, OSError):
            warnings.warn(
                f"{self.partial}: unreadable partial file (killed during a write?); starting over"
            )
            os.remove(self.partial)
            return None
        same = f.attrs.get("writer_layout") == self.layout
        if same and "view_complete" in f:
            return f
        close_h5(f, self._guard)
        warnings.warn(
            f"{self.partial}: partial file was written with other settings; starting over"
        )
        os.remove(self.partial)
        return None

    def _create(self, *skeleton) -> h5py.File:
        f = self._open("w")
        self.spec.create(f, self.layout, *skeleton)
        return f

    # ----- failed writes ----------------------------------------------------------------------
    @contextmanager
    def _writing(self):
        """Run a step that writes or reads the file: refused after a failed write; a write that
        fails in it ends the writer (:meth:`_fail`), whatever else the step raised after it."""
        self._check_failed()
        try:
            yield
        except Exception:
            self._check_writes()
            raise
        self._check_writes()

    def _check_writes(self) -> None:
        """End the writer (:meth:`_fail`) when a write has failed and it is not ended yet."""
        if self._failure is None and self._guard is not None and self._guard.error is not None:
            self._fail(self._guard.error)

    def _check_failed(self) -> None:
        if self._failure is not None:
            raise WriteFailed(self.path, *self._failure)

    def _fail(self, error: BaseException) -> None:
        """After a failed write: close the file (nothing more reaches the disk), keep the
        ``.partial`` file when the same command resumes it (it reads back, and the job is not
        one with ``overwrite``, which starts afresh), else remove it; release the lock; raise."""
        close_h5(self.file, self._guard)
        kept = (
            0 if self.job.overwrite else self._resumable_views()
        )  # --overwrite starts afresh: nothing to resume
        if kept:
            total = self.camera.V * self.camera.H
            again = (
                "once there is room"
                if getattr(error, "errno", None) in NO_ROOM
                else "once the problem is fixed"
            )
            outcome = (
                f"the {kept} of {total} views written so far are kept in {self.partial}; "
                f"run the same command again {again}: it resumes them"
            )
        else:
            try:
                os.remove(self.partial)
            except FileNotFoundError:
                pass
            outcome = removed_outcome(self.path)
        self.lock.release()
        self._failure = (write_reason(error), outcome)
        raise WriteFailed(self.path, *self._failure) from None

    def _resumable_views(self) -> int:
        """How many views the ``.partial`` file on disk holds, checked readable, when it is a
        file that the next run of this job resumes; 0 when it is not (or holds none)."""
        if not os.path.isfile(self.partial):
            return 0
        try:
            check_in_child(
                self.partial
            )  # what a failed flush left may be corrupt: a crash stays there
            with h5py.File(self.partial, "r") as f:
                if f.attrs.get("writer_layout") != self.layout:
                    return 0
                done = np.asarray(f["view_complete"][()], dtype=bool)
                if done.shape != tuple(self.camera.grid):
                    return 0
                per_view = []
                f.visititems(
                    lambda name, obj: (
                        per_view.append(obj)
                        if isinstance(obj, h5py.Dataset)
                        and obj.shape[:2] == done.shape
                        and obj.ndim > 2
                        else None
                    )
                )
                for v, h in zip(*np.nonzero(done)):
                    for ds in per_view:
                        ds[v, h]  # noqa: B018 - every chunk of a finished view must read back
                return int(done.sum())
        except Exception:  # noqa: BLE001 - whatever a partly written file makes the library raise
            return 0

    # ----- progress ---------------------------------------------------------------------------
    @_step
    def is_done(self, v: int, h: int) -> bool:
        """True when view ``(v, h)`` is already written (also in an earlier, interrupted run)."""
        return bool(self.file["view_complete"][v, h])

    @_step
    def pending(self) -> list[tuple[int, int]]:
        """Views still to write, in row-major order."""
        done = self.file["view_complete"][()]
        return [(v, h) for v, h in self.camera.views() if not done[v, h]]

    @property
    @_step
    def reference_pending(self) -> bool:
        """True while reference-view GT is declared but not yet written."""
        return "gt" in self.file and not bool(self.file["gt"].attrs["reference_written"])

    # ----- writing ----------------------------------------------------------------------------
    @_step
    def write_view(
        self,
        v: int,
        h: int,
        image,
        *,
        linear=None,
        layers: Mapping[int, Mapping] | None = None,
        render: Mapping | None = None,
        **gt,
    ) -> None:
        """Write view ``(v, h)`` and its per-view GT, then mark the view complete.

        Args:
            image: uint8 [Y, X, C] sRGB (C = ``channels``; [Y, X] allowed for C = 1).
            linear: float [Y, X, 3] linear radiance when ``linear_dtype`` was given.
            layers: ``{k: {"depth": ..., "valid": ..., "disparity": ...}}`` for the extra depth
                layers (``disparity`` and ``valid`` are derived from ``depth`` when missing), with
                the declared ``layer_extras``.
            render: the declared ``render_datasets`` of this view: a number each, or a [Y, X]
                array for the per-pixel ones.
            **gt: layer-0 GT arrays named as in :data:`schema.GT_SPECS` ([Y, X], normals [Y, X, 3]).
                Missing ``disparity``/``valid`` are derived from ``depth``.
        """
        image = np.asarray(image)
        if image.ndim == 2:
            image = image[..., None]
        expected = (*self.camera.resolution, self.spec.channels)
        if image.shape != expected or image.dtype != np.uint8:
            raise ValueError(
                f"view ({v}, {h}): image is {image.dtype} {image.shape}, expected uint8 {expected}"
            )
        self.file["views"][v, h] = image
        if linear is not None:
            if self.spec.linear_dtype is None:
                raise ValueError(
                    "linear radiance given but the writer was made without linear_dtype"
                )
            self.file["views_linear"][v, h] = np.asarray(linear, dtype=self.spec.linear_dtype)
        self._write_gt((v, h), self.spec.gt_names, self.spec.layers, gt, layers or {})
        render = dict(render or {})
        missing = [name for name in self.spec.render_names if name not in render]
        if missing or set(render) - set(self.spec.render_names):
            raise ValueError(
                f"view ({v}, {h}): render datasets {sorted(render)}, "
                f"declared {list(self.spec.render_names)}"
            )
        for name in self.spec.render_names:
            self.file["render"][name][v, h] = render[name]
        self.file.flush()
        self.file["view_complete"][v, h] = True
        self.file.flush()

    @_step
    def replace_images(
        self, v: int, h: int, image, *, linear=None, render: Mapping | None = None
    ) -> None:
        """Replace the image of the written view ``(v, h)`` (and its linear radiance and the
        given ``/render`` datasets), for a pass over all views once they are rendered. The view
        counts as not written from now until :meth:`mark_written`, so that a job interrupted in
        between renders it again rather than resume a half-replaced view.

        Args:
            image: uint8 [Y, X, C] sRGB, as for :meth:`write_view`.
            linear: float [Y, X, 3] linear radiance when the writer has ``linear_dtype``.
            render: some of the declared ``render_datasets``: a number, or a [Y, X] array each.
        """
        image = np.asarray(image)
        expected = (*self.camera.resolution, self.spec.channels)
        if image.shape != expected or image.dtype != np.uint8:
            raise ValueError(
                f"view ({v}, {h}): image is {image.dtype} {image.shape}, expected uint8 {expected}"
            )
        unknown = set(render or {}) - set(self.spec.render_names)
        if unknown:
            raise ValueError(f"view ({v}, {h}): render datasets {sorted(unknown)} not declared")
        self.file["view_complete"][v, h] = False
        self.file.flush()
        self.file["views"][v, h] = image
        if linear is not None and self.spec.linear_dtype is not None:
            self.file["views_linear"][v, h] = np.asarray(linear, dtype=self.spec.linear_dtype)
        for name, value in (render or {}).items():
            self.file["render"][name][v, h] = value
        self.file.flush()

    @_step
    def mark_written(self, views) -> None:
        """Count ``views`` (``(v, h)`` pairs) as written again after :meth:`replace_images`."""
        complete = self.file["view_complete"][()]
        for v, h in views:
            complete[v, h] = True
        self.file["view_complete"][...] = complete
        self.file.flush()

    @_step
    def read_linear(self, v: int, h: int) -> np.ndarray | None:
        """float32 [Y, X, 3] the linear radiance written for view ``(v, h)``, None without."""
        if "views_linear" not in self.file:
            return None
        return self.file["views_linear"][v, h].astype(np.float32)

    @_step
    def read_render(self, name: str, v: int, h: int):
        """The ``/render/<name>`` value or [Y, X] map written for view ``(v, h)``."""
        return self.file["render"][name][v, h]

    @_step
    def write_reference_gt(self, layers: Mapping[int, Mapping] | None = None, **gt) -> None:
        """Write the reference-only GT (``reference_gt``, ``reference_layers``), [Y, X] arrays."""
        if not (self.spec.reference_names or self.spec.reference_layers):
            raise ValueError("no reference-only GT was declared (reference_gt=, reference_layers=)")
        self._write_gt((), self.spec.reference_names, self.spec.reference_layers, gt, layers or {})
        self.file.flush()
        self.file["gt"].attrs["reference_written"] = True
        self.file.flush()

    def _write_gt(
        self,
        index: tuple,
        names: list[str],
        layer_ids: list[int],
        gt: Mapping,
        layers: Mapping[int, Mapping],
    ) -> None:
        v, h = index if index else self.spec.reference_view
        gt = dict(gt)
        unknown = set(gt) - set(names)
        if unknown:
            raise ValueError(
                f"view ({v}, {h}): GT dataset(s) {sorted(unknown)} not declared for this coverage"
            )
        missing = [
            n for n in names if n not in gt and not (n in ("disparity", "valid") and "depth" in gt)
        ]
        if missing:
            raise ValueError(f"view ({v}, {h}): GT dataset(s) {missing} not given")
        if "depth" in gt:
            gt = self._complete_depth(gt)
        for name in names:
            self._put(self.file["gt"][name], index, gt[name], name)
        if set(layers) != set(layer_ids):
            raise ValueError(
                f"view ({v}, {h}): layers {sorted(layers)} given, {layer_ids} declared"
            )
        for k, data in layers.items():
            data = self._complete_depth(dict(data))
            group = self.file["gt/layers"][str(k)]
            missing = [name for name in self.spec.layer_names if name not in data]
            if missing:
                raise ValueError(f"view ({v}, {h}): layer {k} dataset(s) {missing} not given")
            for name in self.spec.layer_names:
                self._put(group[name], index, data[name], f"layer {k} {name}")

    def _complete_depth(self, gt: dict) -> dict:
        depth = np.asarray(gt["depth"], dtype=np.float32)
        gt["depth"] = depth
        if "disparity" not in gt:
            gt["disparity"] = self.camera.disparity_from_depth(depth).astype(np.float32)
        if "valid" not in gt:
            gt["valid"] = np.isfinite(depth)
        return gt

    def _put(self, ds: h5py.Dataset, index: tuple, data, name: str) -> None:
        data = np.asarray(data)
        shape = ds.shape[len(index) :]
        if data.shape != shape:
            raise ValueError(f"GT {name}: shape {data.shape}, expected {shape}")
        ds[index] = data.astype(ds.dtype, copy=False)

    @_step
    def write_extra(self, name: str, data) -> None:
        """Write (or replace) an extra dataset declared in :data:`schema.EXTRA_DATASETS`, e.g.
        ``capture/weight``; its dtype and number of axes are checked against the declaration."""
        if name not in schema.EXTRA_DATASETS:
            raise ValueError(
                f"unknown extra dataset {name!r}; declared: {', '.join(schema.EXTRA_DATASETS)}"
            )
        spec = schema.EXTRA_DATASETS[name]
        data = np.asarray(data).astype(spec.dtype, copy=False)
        if data.ndim != spec.ndim:
            raise ValueError(f"{name}: {data.ndim} axes, declared {spec.ndim} ({spec.doc})")
        if spec.per_view and data.shape[:2] != self.camera.grid:
            raise ValueError(
                f"{name}: leading axes {data.shape[:2]}, expected the grid {self.camera.grid}"
            )
        if name in self.file:
            del self.file[name]
        kwargs = {}
        if spec.per_view:
            kwargs["chunks"] = (1, 1, *data.shape[2:])
        if self.spec.compression > 0 and data.size:
            kwargs.update(compression="gzip", compression_opts=self.spec.compression)
        self.file.create_dataset(name, data=data, **kwargs)
        self.file.flush()

    @_step
    def write_benchmark(self, data) -> None:
        """Write (or replace) ``/benchmark``: the high-resolution GT and region masks of a
        :class:`lfsynth.core.regions.RegionData`, compressed like the views."""
        regions.write(self.file, data, self.spec.compression)
        self.file.flush()

    @_step
    def read_gt(self, name: str, v: int, h: int) -> np.ndarray:
        """Layer-0 GT ``name`` of view ``(v, h)`` as written so far (a dataset covering every
        view, or the reference view's)."""
        ds = self.file["gt"][name]
        return ds[v, h] if ds.attrs.get("coverage") == Coverage.ALL else ds[()]

    @_step
    def read_view(self, v: int, h: int) -> np.ndarray:
        """View ``(v, h)`` as written so far (uint8 [Y, X, C]); e.g. views of an earlier,
        interrupted run that a job needs again."""
        return self.file["views"][v, h]

    @_step
    def set_meta(self, name: str, doc: Mapping) -> None:
        """Write or replace the JSON document ``/meta/<name>``; ``provenance`` replaces the
        job's provenance, which is written when the file is finalized."""
        if name == "provenance":
            self.job.provenance = dict(doc)
            return
        group = self.file["meta"]
        if name in group:
            del group[name]
        group.create_dataset(name, data=json.dumps(doc, default=json_default))

    # ----- completion -------------------------------------------------------------------------
    def finalize(self) -> str:
        """Mark the file complete, fsync it and rename it to its final name; returns that name.

        Raises ValueError when views or reference GT are still missing; WriteFailed when a
        write, the fsync or the rename fails (see :meth:`_fail`).
        """
        with self._writing():
            pending = self.pending()
            if pending:
                raise ValueError(
                    f"{self.partial}: {len(pending)} view(s) not written yet, e.g. {pending[0]}"
                )
            if self.reference_pending:
                raise ValueError(f"{self.partial}: reference-view ground truth not written yet")
            group = self.file["meta"]
            if "provenance" in group:
                del group["provenance"]
            group.create_dataset(
                "provenance",
                data=json.dumps(
                    {**self.job.provenance, "job": self.job.record()}, default=json_default
                ),
            )
            self.file.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            self.file.attrs["complete"] = True
            self.file.flush()
            self.file.close()
            self._guard.sync()  # a write the file system accepted but cannot store fails here
        close_h5(None, self._guard)
        self._check_writes()
        try:
            os.replace(self.partial, self.path)
        except OSError as exc:
            self._fail(exc)
        try:
            directory = os.open(os.path.dirname(os.path.abspath(self.path)), os.O_RDONLY)
            try:
                os.fsync(directory)  # make the rename itself durable
            finally:
                os.close(directory)
        except OSError:
            pass  # the file is complete and in place; only the rename's durability is unsure
        self.lock.release()
        return self.path

    def close(self) -> None:
        """Close without finalizing: the ``.partial`` file stays for a later resume (unless a
        write failed while closing and it can no longer be resumed)."""
        if self._failure is not None:
            return
        close_h5(self.file, self._guard)
        try:
            self._check_writes()
        except WriteFailed:
            return  # the caller is handling another exception: keep that one
        self.lock.release()

    def discard(self) -> None:
        """Close and remove the ``.partial`` file (the job met bad input: nothing to resume)."""
        if self._failure is not None:
            return
        close_h5(self.file, self._guard)
        try:
            os.remove(self.partial)
        except FileNotFoundError:
            pass
        self.lock.release()

    def __enter__(self) -> LightFieldWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Finalize on success; on bad input (InputError) discard the partial file; on anything
        else (an interruption, a crash) keep it for a resume. After a failed write there is
        nothing left to do (see :meth:`_fail`)."""
        if self._failure is not None:
            return
        if exc_type is None:
            self.finalize()
        elif issubclass(exc_type, InputError):
            self.discard()
        else:
            self.close()
