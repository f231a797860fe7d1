"""Lazy reader of lfsynth HDF5 light fields (format spec: docs/format.md).

Opening a file reads attributes and the small camera datasets only; pixel data is read on
demand, one view (one HDF5 chunk) at a time::

    with lfsynth.open("scene.h5") as lf:
        centre = lf.center                 # uint8 [Y, X, C]
        epi = lf.epi_h(y=256)              # uint8 [H, X, C], centre view row
        disparity = lf.gt("disparity")     # float32 [Y, X], centre view
"""
from __future__ import annotations

import json
import os
from functools import cached_property

import h5py
import numpy as np

from . import schema
from .camera import CameraGrid
from .errors import InputError


def open_h5(path: str | os.PathLike, mode: str = "r") -> h5py.File:
    """Open an HDF5 file, turning every failure into one-line :class:`InputError`."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(path, "no such file")
    if os.path.isdir(path):
        raise InputError(path, "is a folder, expected an HDF5 file")
    try:
        if not h5py.is_hdf5(path):
            raise InputError(path, "not an HDF5 file")
        return h5py.File(path, mode)
    except InputError:
        raise
    except OSError as exc:
        text = str(exc)
        if "truncated" in text.lower():
            raise InputError(path, "truncated HDF5 file (incomplete copy or interrupted write)") from None
        raise InputError(path, f"cannot open HDF5 file ({text.splitlines()[0]})") from None


def read_json_dataset(group: h5py.Group, name: str) -> dict:
    """Parse a scalar JSON string dataset; an absent dataset gives ``{}``."""
    if name not in group:
        return {}
    raw = group[name][()]
    return json.loads(raw.decode() if isinstance(raw, bytes) else raw)


class LightField:
    """An opened lfsynth light field. Use :func:`lfsynth.open` or ``LightField(path)``.

    Raises :class:`InputError` when the file is not HDF5, truncated, not an lfsynth file, written
    by an interrupted writer, or lacks the attributes needed to describe its cameras.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self.file = open_h5(self.path)
        try:
            self._check_core()
        except Exception:
            self.file.close()
            raise

    def _check_core(self) -> None:
        f, path = self.file, self.path
        if "lfsynth_format" not in f.attrs:
            raise InputError(path, "not an lfsynth light field (root attribute 'lfsynth_format' missing)")
        version = int(f.attrs["lfsynth_format"])
        if version != schema.FORMAT_VERSION:
            raise InputError(path, f"lfsynth format version {version} is not supported (this is version {schema.FORMAT_VERSION})")
        if not bool(f.attrs.get("complete", False)):
            done = f["view_complete"][()] if "view_complete" in f else None
            count = "" if done is None else f" ({int(done.sum())} of {done.size} views written)"
            raise InputError(path, f"incomplete light field: its writer was interrupted{count}; re-run it to resume")
        if "camera" not in f:
            raise InputError(path, "group /camera missing")
        missing = [a for a in schema.CAMERA_ATTRS if a not in f["camera"].attrs]
        if missing:
            raise InputError(path, f"/camera attribute(s) missing: {', '.join(missing)}")
        try:
            self.camera = CameraGrid.from_attrs(f["camera"].attrs)
        except (ValueError, TypeError) as exc:
            raise InputError(path, f"/camera attributes are invalid: {exc}") from None
        if "views" not in f:
            raise InputError(path, "dataset /views missing")
        views = f["views"]
        expected = (*self.camera.grid, *self.camera.resolution)
        if views.ndim != 5 or views.shape[:4] != expected:
            raise InputError(path, f"/views has shape {views.shape}, expected {expected + ('C',)} from /camera")
        if views.dtype != np.uint8:
            raise InputError(path, f"/views has dtype {views.dtype}, expected uint8")

    # ----- context manager --------------------------------------------------------------------
    def close(self) -> None:
        """Close the underlying HDF5 file."""
        self.file.close()

    def __enter__(self) -> "LightField":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        v, h, y, x, c = self.shape
        return f"<LightField {self.path!r} {v}x{h} views of {x}x{y}x{c}, scene {self.scene!r}>"

    # ----- metadata ---------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int, int, int, int]:
        """``(V, H, Y, X, C)``."""
        return tuple(self.file["views"].shape)

    @property
    def attrs(self) -> dict:
        """Root attributes as plain Python values."""
        return {k: _plain(v) for k, v in self.file.attrs.items()}

    @property
    def scene(self) -> str:
        return str(self.file.attrs.get("scene", ""))

    @property
    def category(self) -> str:
        return str(self.file.attrs.get("category", ""))

    @property
    def source(self) -> str:
        return str(self.file.attrs.get("source", ""))

    def meta(self, name: str) -> dict:
        """The JSON document ``/meta/<name>`` (scene, render or provenance); ``{}`` when absent."""
        return read_json_dataset(self.file["meta"], name) if "meta" in self.file else {}

    # ----- views ------------------------------------------------------------------------------
    def view(self, v: int, h: int) -> np.ndarray:
        """View ``(v, h)``: uint8 [Y, X, C] sRGB."""
        self._check_view(v, h)
        return self.file["views"][v, h]

    @property
    def center(self) -> np.ndarray:
        """The centre view (``camera.center_view``): uint8 [Y, X, C]."""
        return self.view(*self.camera.center_view)

    def views(self) -> np.ndarray:
        """All views: uint8 [V, H, Y, X, C] (reads the whole light field)."""
        return self.file["views"][()]

    def view_linear(self, v: int, h: int) -> np.ndarray | None:
        """Linear radiance of view ``(v, h)`` (float [Y, X, 3]) or None when not stored."""
        self._check_view(v, h)
        return self.file["views_linear"][v, h] if "views_linear" in self.file else None

    def epi_h(self, y: int, v: int | None = None) -> np.ndarray:
        """Horizontal EPI: image row ``y`` of the views in grid row ``v`` (default: centre row).

        Returns uint8 [H, X, C]; EPI row ``h`` is view ``(v, h)``.
        """
        v = self.camera.center_view[0] if v is None else v
        self._check_view(v, 0)
        if not 0 <= y < self.camera.height:
            raise IndexError(f"image row {y} outside 0..{self.camera.height - 1}")
        return self.file["views"][v, :, y]

    def epi_v(self, x: int, h: int | None = None) -> np.ndarray:
        """Vertical EPI: image column ``x`` of the views in grid column ``h`` (default: centre).

        Returns uint8 [V, Y, C]; EPI row ``v`` is view ``(v, h)``.
        """
        h = self.camera.center_view[1] if h is None else h
        self._check_view(0, h)
        if not 0 <= x < self.camera.width:
            raise IndexError(f"image column {x} outside 0..{self.camera.width - 1}")
        return self.file["views"][:, h, :, x]

    def _check_view(self, v: int, h: int) -> None:
        if not (0 <= v < self.camera.V and 0 <= h < self.camera.H):
            raise IndexError(f"view ({v}, {h}) outside the {self.camera.V}x{self.camera.H} grid")

    # ----- ground truth -----------------------------------------------------------------------
    @property
    def has_gt(self) -> bool:
        return "gt" in self.file and len(self.gt_names()) > 0

    def gt_coverage(self, name: str = "disparity", layer: int = 0) -> str:
        """``"all"`` when GT ``name`` is stored for every view, ``"reference"`` for one view only."""
        return _coverage(self._gt_dataset(name, layer))

    @property
    def reference_view(self) -> tuple[int, int]:
        """The view reference-only GT belongs to (``/gt`` attr ``reference_view``); else the centre view."""
        if "gt" in self.file and "reference_view" in self.file["gt"].attrs:
            v, h = np.asarray(self.file["gt"].attrs["reference_view"]).tolist()
            return int(v), int(h)
        return self.camera.center_view

    @property
    def layers(self) -> list[int]:
        """Depth layers present: ``[0]`` plus every ``/gt/layers/<k>``."""
        if "gt" not in self.file:
            return []
        extra = sorted(int(k) for k in self.file["gt"].get("layers", {}).keys())
        return [0, *extra]

    def _gt_group(self, layer: int) -> h5py.Group:
        if "gt" not in self.file:
            raise KeyError(f"{self.path} has no ground truth")
        group = self.file["gt"]
        if layer == 0:
            return group
        try:
            return group["layers"][str(layer)]
        except KeyError:
            raise KeyError(f"{self.path} has no ground-truth layer {layer}") from None

    def gt_names(self, layer: int = 0) -> list[str]:
        """Names of the GT datasets of ``layer`` (e.g. depth, disparity, valid, normals)."""
        if "gt" not in self.file:
            return []
        group = self._gt_group(layer)
        return [k for k in group.keys() if isinstance(group[k], h5py.Dataset)]

    def _gt_dataset(self, name: str, layer: int) -> h5py.Dataset:
        group = self._gt_group(layer)
        if name not in group:
            raise KeyError(f"{self.path} has no ground truth {name!r} in layer {layer}")
        return group[name]

    def gt(self, name: str = "disparity", v: int | None = None, h: int | None = None, layer: int = 0) -> np.ndarray:
        """One view of a GT dataset: [Y, X] (normals [Y, X, 3]); default view: the reference view.

        GT stored for the reference view only (real captures) exists for that view alone; asking
        for another view raises KeyError.
        """
        ds = self._gt_dataset(name, layer)
        ref = self.reference_view
        v = ref[0] if v is None else v
        h = ref[1] if h is None else h
        self._check_view(v, h)
        if _coverage(ds) == schema.COVERAGE_REFERENCE:
            if (v, h) != ref:
                raise KeyError(f"{self.path} holds ground truth {name!r} for view {ref} only, not ({v}, {h})")
            return ds[()]
        return ds[v, h]

    def gt_all(self, name: str = "disparity", layer: int = 0) -> np.ndarray:
        """A GT dataset for all views: [V, H, Y, X(, 3)]. KeyError for reference-only GT."""
        ds = self._gt_dataset(name, layer)
        if _coverage(ds) == schema.COVERAGE_REFERENCE:
            raise KeyError(f"{self.path} holds ground truth {name!r} for view {self.reference_view} only")
        return ds[()]

    @cached_property
    def label_names(self) -> dict[int, str]:
        """``{label: object name}`` from the ``names`` attribute of ``/gt/labels``."""
        if "gt" not in self.file or "labels" not in self.file["gt"]:
            return {}
        raw = self.file["gt/labels"].attrs.get("names", "{}")
        return {int(k): str(n) for k, n in json.loads(raw).items()}

    @cached_property
    def material_classes(self) -> list[str]:
        """Class names of ``/gt/material`` (index = stored value)."""
        if "gt" not in self.file or "material" not in self.file["gt"]:
            return []
        return list(json.loads(self.file["gt/material"].attrs.get("classes", "[]")))


def open(path: str | os.PathLike) -> LightField:  # noqa: A001 - mirrors h5py.File / io.open
    """Open an lfsynth HDF5 light field lazily (see :class:`LightField`)."""
    return LightField(path)


def _coverage(ds: h5py.Dataset) -> str:
    """Coverage of a GT dataset: its ``coverage`` attribute, else told by its shape."""
    if "coverage" in ds.attrs:
        return str(ds.attrs["coverage"])
    tail = schema.GT_SPECS.get(ds.name.rsplit("/", 1)[-1], (None, ()))[1]
    return schema.COVERAGE_ALL if ds.ndim == 4 + len(tail) else schema.COVERAGE_REFERENCE


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        return value.decode()
    return value
