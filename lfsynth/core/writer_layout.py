"""The datasets a :class:`~lfsynth.core.writer.LightFieldWriter` declares, checks and creates.

A :class:`WriterLayout` is what the writer's arguments declare (GT per view and reference-only,
extra depth layers, render datasets, colour channels, linear radiance, compression), checked
once. :meth:`WriterLayout.document` is the root attribute ``writer_layout``: a partial file is
resumed only when it was written with the same document. :meth:`WriterLayout.create` writes the
empty skeleton of a new file: root attributes, ``/camera``, the pixel datasets chunked one image
per chunk and filled with NaN (floats) or 0, and ``/meta``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import h5py
import numpy as np

from lfsynth.core import schema
from lfsynth.core.camera import CameraGrid
from lfsynth.core.provenance import json_default, library_versions
from lfsynth.core.schema import Coverage

__all__ = ["WriterLayout"]


@dataclass(frozen=True)
class WriterLayout:
    """The checked declaration of a writer (arguments as for
    :class:`~lfsynth.core.writer.LightFieldWriter`; build it with :meth:`declare`)."""

    camera: CameraGrid
    gt_names: list[str]
    reference_names: list[str]
    layers: list[int]
    reference_layers: list[int]
    layer_names: tuple[str, ...]
    render_names: tuple[str, ...]
    reference_view: tuple[int, int]
    channels: int
    linear_dtype: np.dtype | None
    compression: int

    @classmethod
    def declare(
        cls,
        camera: CameraGrid,
        gt,
        reference_gt,
        layers,
        reference_layers,
        layer_extras,
        reference_view,
        render_datasets,
        channels,
        linear_dtype,
        compression,
    ) -> WriterLayout:
        """Check the declaration (the writer's arguments of the same names, in its order);
        ValueError names what is unknown or contradictory."""
        gt_names = _gt_list(gt)
        reference_names = _gt_list(reference_gt)
        both = set(gt_names) & set(reference_names)
        if both:
            raise ValueError(
                f"GT dataset(s) {sorted(both)} declared both per view and reference-only"
            )
        if channels not in (1, 3, 4):
            raise ValueError(f"channels must be 1, 3 or 4, got {channels}")
        layers = sorted(int(k) for k in layers)
        reference_layers = sorted(int(k) for k in reference_layers)
        if any(k < 1 for k in layers + reference_layers):
            raise ValueError("extra depth layers are numbered from 1")
        if set(layers) & set(reference_layers):
            raise ValueError("a depth layer is either per view or reference-only, not both")
        layer_extras = tuple(layer_extras)
        _check_known("layer", layer_extras, schema.LAYER_EXTRAS, f"{schema.LAYER_EXTRAS}")
        render_names = tuple(render_datasets)
        known = ", ".join(schema.RENDER_DATASETS)
        _check_known("render", render_names, schema.RENDER_DATASETS, known)
        return cls(
            camera=camera,
            gt_names=gt_names,
            reference_names=reference_names,
            layers=layers,
            reference_layers=reference_layers,
            layer_names=schema.LAYER_NAMES + layer_extras,
            render_names=render_names,
            reference_view=(
                tuple(reference_view) if reference_view is not None else camera.center_view
            ),
            channels=channels,
            linear_dtype=None if linear_dtype is None else np.dtype(linear_dtype),
            compression=int(compression),
        )

    def document(self, fingerprint: Mapping | None) -> str:
        """The root attribute ``writer_layout``: this declaration and the job's ``fingerprint``."""
        doc = {
            "camera": {k: np.asarray(v).tolist() for k, v in self.camera.to_attrs().items()},
            "gt": self.gt_names,
            "reference_gt": self.reference_names,
            "layers": self.layers,
            "reference_layers": self.reference_layers,
            "layer_datasets": list(self.layer_names),
            "render_datasets": list(self.render_names),
            "reference_view": list(self.reference_view),
            "channels": self.channels,
            "linear": None if self.linear_dtype is None else self.linear_dtype.name,
            "job": json.loads(json.dumps(fingerprint or {}, sort_keys=True, default=json_default)),
        }
        return json.dumps(doc, sort_keys=True)

    # ----- the skeleton of a new file -----------------------------------------------------------
    def create(
        self,
        f: h5py.File,
        document: str,
        root: tuple[str, str, str],
        meta: Mapping[str, Mapping],
        label_names: Mapping[int, str] | None,
        material_classes: Iterable[str],
    ) -> None:
        """Write the root attributes (``source``, ``scene``, ``category`` = ``root``,
        ``writer_layout`` = ``document``), ``/camera``, every declared dataset (empty) and
        ``/meta`` into the new file ``f``; flush it."""
        cam = self.camera
        source, scene, category = root
        f.attrs.update(
            {
                "lfsynth_format": schema.FORMAT_VERSION,
                "convention": schema.CONVENTION,
                "source": source,
                "scene": scene,
                "category": category,
                "created": "",
                "versions": json.dumps(library_versions(), sort_keys=True),
                "complete": False,
                "writer_layout": document,
            }
        )
        group = f.create_group("camera")
        group.attrs.update(cam.to_attrs())
        group.create_dataset("K", data=cam.Ks())
        group.create_dataset("world_from_camera", data=cam.world_from_cameras())
        grid_images = (*cam.grid, *cam.resolution)
        self._pixels(f, "views", (*grid_images, self.channels), np.uint8, image_ndim=3)
        if self.linear_dtype is not None:
            self._pixels(f, "views_linear", (*grid_images, 3), self.linear_dtype, image_ndim=3)
        f.create_dataset("view_complete", data=np.zeros(cam.grid, dtype=bool))
        if self.gt_names or self.reference_names or self.layers or self.reference_layers:
            self._create_gt(f.create_group("gt"), label_names, material_classes)
        if self.render_names:
            self._create_render(f.create_group("render"))
        meta_group = f.create_group("meta")
        for name, doc in meta.items():
            meta_group.create_dataset(name, data=json.dumps(doc, default=json_default))
        f.flush()

    def _create_gt(
        self,
        gt: h5py.Group,
        label_names: Mapping[int, str] | None,
        material_classes: Iterable[str],
    ) -> None:
        gt.attrs["reference_view"] = np.array(self.reference_view, dtype=np.int64)
        gt.attrs["reference_written"] = not (self.reference_names or self.reference_layers)
        for names, coverage in (
            (self.gt_names, Coverage.ALL),
            (self.reference_names, Coverage.REFERENCE),
        ):
            for name in names:
                ds = self._gt_dataset(gt, name, coverage)
                if name == "labels":
                    ds.attrs["names"] = json.dumps(
                        {str(k): str(n) for k, n in (label_names or {}).items()}, sort_keys=True
                    )
                if name == "material":
                    ds.attrs["classes"] = json.dumps(list(material_classes))
        for ks, coverage in (
            (self.layers, Coverage.ALL),
            (self.reference_layers, Coverage.REFERENCE),
        ):
            for k in ks:
                layer = gt.create_group(f"layers/{k}")
                for name in self.layer_names:
                    self._gt_dataset(layer, name, coverage)

    def _create_render(self, render: h5py.Group) -> None:
        for name in self.render_names:
            dtype, kind, _ = schema.RENDER_DATASETS[name]
            if kind == "image":
                self._pixels(render, name, (*self.camera.grid, *self.camera.resolution), dtype)
            else:
                render.create_dataset(
                    name,
                    shape=self.camera.grid,
                    dtype=dtype,
                    fillvalue=np.nan if dtype.kind == "f" else 0,
                )

    def _gt_dataset(self, group: h5py.Group, name: str, coverage: Coverage) -> h5py.Dataset:
        dtype, tail = schema.GT_SPECS[name]
        lead = self.camera.grid if coverage == Coverage.ALL else ()
        ds = self._pixels(
            group, name, (*lead, *self.camera.resolution, *tail), dtype, image_ndim=2 + len(tail)
        )
        ds.attrs["coverage"] = str(coverage)
        return ds

    def _pixels(
        self, group: h5py.Group, name: str, shape: tuple, dtype, image_ndim: int = 2
    ) -> h5py.Dataset:
        """A dataset chunked one image (the last ``image_ndim`` axes) per chunk, gzip-compressed.

        Float datasets are filled with NaN, so pixels never written read as "no value".
        """
        dtype = np.dtype(dtype)
        chunks = (1,) * (len(shape) - image_ndim) + tuple(shape[-image_ndim:])
        kwargs = {}
        if self.compression > 0:
            kwargs = {
                "compression": "gzip",
                "compression_opts": self.compression,
                "shuffle": dtype.itemsize > 1,
            }
        fill = np.nan if dtype.kind == "f" else 0
        return group.create_dataset(
            name, shape=shape, dtype=dtype, chunks=chunks, fillvalue=fill, **kwargs
        )


def _check_known(kind: str, names: Iterable[str], known: Iterable[str], listed: str) -> None:
    """ValueError naming the ``kind`` datasets among ``names`` that are not ``known``."""
    unknown = set(names) - set(known)
    if unknown:
        raise ValueError(f"unknown {kind} dataset(s) {sorted(unknown)}; known: {listed}")


def _gt_list(names: Iterable[str]) -> list[str]:
    """Declared GT names, with disparity and valid added beside depth; unknown names raise."""
    names = list(dict.fromkeys(names))
    if "depth" in names:
        names += [n for n in ("disparity", "valid") if n not in names]
    unknown = [n for n in names if n not in schema.GT_SPECS or n in schema.LAYER_EXTRAS]
    if unknown:
        known = [n for n in schema.GT_SPECS if n not in schema.LAYER_EXTRAS]
        raise ValueError(f"unknown ground-truth dataset(s): {unknown}; known: {known}")
    return names
