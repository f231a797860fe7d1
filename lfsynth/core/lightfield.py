"""Lazy reader of lfsynth HDF5 light fields (format spec: docs/format.md).

Opening a file reads attributes and the small camera datasets only; pixel data is read on
demand, one view (one HDF5 chunk) at a time::

    with lfsynth.open("scene.h5") as lf:
        centre = lf.center                 # uint8 [Y, X, C]
        epi = lf.epi_h(y=256)              # uint8 [H, X, C], centre view row
        disparity = lf.gt("disparity")     # float32 [Y, X], centre view
"""

from __future__ import annotations

import os
from functools import cached_property

import h5py
import numpy as np

from lfsynth.core import limits, regions, schema
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError, shown
from lfsynth.core.hdf5 import attr_text, file_errors, guarded, open_h5
from lfsynth.core.jsontext import parse_json

__all__ = ["LightField", "open", "open_h5", "parse_json", "read_json_dataset"]


def read_json_dataset(group: h5py.Group, name: str, path: str = "") -> dict:
    """Parse a scalar JSON string dataset ``group[name]``; an absent dataset gives ``{}``.

    Raises:
        InputError: the dataset is not a scalar string, not JSON, not a JSON object, or nested
            deeper than :data:`lfsynth.core.limits.MAX_NESTING`.
    """
    if name not in group:
        return {}
    where = f"{group.name.rstrip('/')}/{name}"
    path = path or group.file.filename
    ds = group[name]
    if not isinstance(ds, h5py.Dataset) or ds.shape != () or ds.dtype.kind not in ("O", "S", "U"):
        raise InputError(path, f"{where} is not a JSON string")
    return parse_json(ds[()], path, where)


class LightField:
    """An opened lfsynth light field. Use :func:`lfsynth.open` or ``LightField(path)``.

    Raises :class:`InputError` when the file is not HDF5, truncated, not an lfsynth file, written
    by an interrupted writer, or lacks the attributes needed to describe its cameras; when its
    structure leaves the file or cannot be read in time (:mod:`lfsynth.core.hdf5`; ``sandbox`` as
    there); or when a structure the accessors rely on is malformed (docs/format.md, "Reading
    untrusted files").
    """

    def __init__(self, path: str | os.PathLike, *, sandbox: bool | None = None):
        self.path = os.fspath(path)
        self.file = open_h5(self.path, sandbox=sandbox)
        try:
            with file_errors(self.path):
                self._check_core()
        except BaseException:
            self.file.close()
            raise

    def _check_core(self) -> None:
        """Everything the accessors rely on, so that they cannot fail on a malformed file or
        allocate more than one declared view: InputError with the first problem found."""
        f, path = self.file, self.path
        self._check_root()
        self.camera = camera_from_file(f, path)
        self._check_views()
        for name in ("gt", "meta", "render"):
            if name in f and not isinstance(f[name], h5py.Group):
                raise InputError(path, f"/{name} is not a group")
        if "gt" in f:
            self._check_gt()
        if "render" in f:
            self._check_render()
        for name in f.get("meta", {}):
            read_json_dataset(f["meta"], name, path)
        self.label_names, self.material_classes  # noqa: B018 - parsed now: bad JSON fails at open

    def _check_root(self) -> None:
        """The root attributes: this format version, and a complete file."""
        f, path = self.file, self.path
        if "lfsynth_format" not in f.attrs:
            raise InputError(
                path, "not an lfsynth light field (root attribute 'lfsynth_format' missing)"
            )
        version = f.attrs["lfsynth_format"]
        if not (np.ndim(version) == 0 and isinstance(version, (int, np.integer))):
            raise InputError(
                path,
                f"root attribute 'lfsynth_format' is {shown(version)}, expected the integer "
                f"{schema.FORMAT_VERSION}",
            )
        if int(version) != schema.FORMAT_VERSION:
            raise InputError(
                path,
                f"lfsynth format version {int(version)} is not supported (this is version "
                f"{schema.FORMAT_VERSION})",
            )
        if not _true(f.attrs.get("complete", False)):
            done = f.get("view_complete")
            count = ""
            if (
                isinstance(done, h5py.Dataset)
                and done.dtype == bool
                and done.size <= limits.MAX_VIEWS
            ):
                count = f" ({int(np.count_nonzero(done[()]))} of {done.size} views written)"
            raise InputError(
                path,
                f"incomplete light field: its writer was interrupted{count}; re-run it to resume",
            )

    def _check_views(self) -> None:
        """``/views`` (and ``/views_linear``, ``/view_complete``) of the camera's grid and size,
        every view written, within the bound on the total pixels."""
        f, path = self.file, self.path
        (V, H), (Y, X) = self.camera.grid, self.camera.resolution
        limits.check_total_pixels(path, V * H * Y * X, V * H, "views")
        views = _dataset(f, "views", path)
        expected = (*self.camera.grid, *self.camera.resolution)
        if views.ndim != 5 or views.shape[:4] != expected or views.shape[4] not in (1, 3, 4):
            raise InputError(
                path,
                f"/views has shape {views.shape}, expected {expected + ('C',)} from /camera "
                "with C in 1, 3, 4",
            )
        if views.dtype != np.uint8:
            raise InputError(path, f"/views has dtype {views.dtype}, expected uint8")
        written = written_images(views, 3)
        if written < self.camera.V * self.camera.H:
            raise InputError(
                path,
                f"/views: only {written} of {self.camera.V * self.camera.H} views were ever "
                "written",
            )
        if "views_linear" in f:
            linear = _dataset(f, "views_linear", path)
            if linear.shape != (*expected, 3) or linear.dtype not in (np.float16, np.float32):
                raise InputError(
                    path,
                    f"/views_linear is {linear.dtype} {linear.shape}, expected float16/32 "
                    f"{(*expected, 3)}",
                )
        done = f.get("view_complete")
        if done is not None and (
            not isinstance(done, h5py.Dataset) or done.shape != self.camera.grid
        ):
            raise InputError(
                path,
                "/view_complete is not a [V, H] dataset of the "
                f"{self.camera.V}x{self.camera.H} grid",
            )

    def _check_gt(self) -> None:
        f, path, camera = self.file, self.path, self.camera
        gt = f["gt"]
        ref = gt.attrs.get("reference_view")
        if ref is not None:
            ref = np.asarray(ref)
            if (
                ref.shape != (2,)
                or ref.dtype.kind not in "iu"
                or not (0 <= ref[0] < camera.V and 0 <= ref[1] < camera.H)
            ):
                raise InputError(
                    path,
                    f"/gt attribute 'reference_view' is {shown(ref.tolist())}, expected [v, "
                    f"h] inside the {camera.V}x{camera.H} grid",
                )
        if "layers" in gt:
            layers = gt["layers"]
            if not isinstance(layers, h5py.Group):
                raise InputError(path, "/gt/layers is not a group")
            for key in layers:
                if not (key.isdigit() and int(key) >= 1 and isinstance(layers[key], h5py.Group)):
                    raise InputError(
                        path, f"/gt/layers/{shown(key)}: layers are groups named by integers >= 1"
                    )
        for group in [gt] + [gt["layers"][k] for k in gt.get("layers", {})]:
            for name in group:
                ds = group[name]
                if not isinstance(ds, h5py.Dataset):
                    continue
                tail = schema.GT_SPECS.get(name, (None, ()))[1]
                per_view, reference = (
                    (*camera.grid, *camera.resolution, *tail),
                    (*camera.resolution, *tail),
                )
                if ds.shape not in (per_view, reference):
                    raise InputError(
                        path,
                        f"{ds.name} has shape {ds.shape}, expected {per_view} (every view) "
                        f"or {reference} (reference view)",
                    )
                coverage = ds.attrs.get("coverage", schema.COVERAGE_ALL)
                if attr_text(coverage) not in (schema.COVERAGE_ALL, schema.COVERAGE_REFERENCE):
                    raise InputError(
                        path,
                        f"{ds.name} attribute 'coverage' is {shown(coverage)}, expected "
                        "'all' or 'reference'",
                    )

    def _check_render(self) -> None:
        camera = self.camera
        for name in self.file["render"]:
            ds = self.file["render"][name]
            if name not in schema.RENDER_DATASETS:
                continue  # a later format's dataset: readers skip what they do not know
            dtype, kind, _ = schema.RENDER_DATASETS[name]
            shape = camera.grid if kind == "view" else (*camera.grid, *camera.resolution)
            if not isinstance(ds, h5py.Dataset) or ds.shape != shape or ds.dtype.kind != dtype.kind:
                raise InputError(
                    self.path,
                    f"/render/{shown(name)} is not a {dtype.name} dataset of shape {shape}",
                )

    # ----- image quality ----------------------------------------------------------------------
    def render_names(self) -> list[str]:
        """The image-quality datasets ``/render/<name>`` stored (``spp``, ``noise_p99`` …)."""
        return [n for n in self.file.get("render", {}) if n in schema.RENDER_DATASETS]

    @guarded
    def render_data(self, name: str, v: int | None = None, h: int | None = None) -> np.ndarray:
        """``/render/<name>``: the [V, H] values of a per-view figure (numpy), the h5py dataset
        [V, H, Y, X] of a per-pixel map (read lazily), or one view's number or [Y, X] map with
        ``v, h``.

        Per-view noise is in 8-bit sRGB DN (docs/format.md, "Image quality")."""
        if name not in self.render_names():
            raise KeyError(
                f"{self.path}: no /render/{name}; stored: "
                f"{', '.join(self.render_names()) or 'none'}"
            )
        ds = self.file["render"][name]
        if v is None:
            return ds[()] if ds.ndim == 2 else ds
        self._check_view(v, h)
        return ds[v, h]

    @guarded
    def image_quality(self) -> dict | None:
        """Summary of the views' measured noise and samples (None when not recorded): ``spp``
        [min, max] over views of the most a pixel got, ``spp_mean`` the mean per pixel,
        ``noise_p99_dn`` [min, max] over views, ``noise_target_dn``, ``max_spp``,
        ``denoised``, ``views_over_target``, ``quality`` (``draft``, ``benchmark`` or None: the
        named quality the job was rendered at)."""
        if "spp" not in self.render_names():
            return None
        spp = self.render_data("spp")
        settings = self.meta("render").get("settings", {})
        out = {
            "spp": [int(spp.min()), int(spp.max())],
            "spp_mean": (
                round(float(np.mean(self.render_data("spp_mean"))), 2)
                if "spp_mean" in self.render_names()
                else float(np.mean(spp))
            ),
            "noise_target_dn": settings.get("noise_target"),
            "max_spp": settings.get("max_spp"),
            "denoised": bool(settings.get("denoise", False)),
            "quality": settings.get("quality"),
        }
        if "noise_p99" in self.render_names():
            p99 = self.render_data("noise_p99").astype(np.float64)
            finite = p99[np.isfinite(p99)]
            out["noise_p99_dn"] = (
                [round(float(finite.min()), 3), round(float(finite.max()), 3)]
                if finite.size
                else None
            )
            target = out["noise_target_dn"]
            out["views_over_target"] = (
                int(np.count_nonzero(finite > target)) if isinstance(target, (int, float)) else None
            )
        return out

    @cached_property
    def benchmark(self):
        """The high-resolution GT and region masks (``/benchmark``) as a
        :class:`lfsynth.core.regions.RegionData`, read once; None when the file has none."""
        return regions.read(self)

    # ----- context manager --------------------------------------------------------------------
    def close(self) -> None:
        """Close the underlying HDF5 file."""
        self.file.close()

    def __enter__(self) -> LightField:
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
    @guarded
    def attrs(self) -> dict:
        """Root attributes as plain Python values."""
        return {k: _plain(v) for k, v in self.file.attrs.items()}

    @property
    def scene(self) -> str:
        return self._root_text("scene")

    @property
    def category(self) -> str:
        return self._root_text("category")

    @property
    def source(self) -> str:
        return self._root_text("source")

    @guarded
    def _root_text(self, name: str) -> str:
        value = self.file.attrs.get(name, "")
        return attr_text(value) if attr_text(value) is not None else str(_plain(value))

    @guarded
    def meta(self, name: str) -> dict:
        """The JSON document ``/meta/<name>`` (scene, render or provenance); ``{}`` when absent.

        Raises InputError when it is not a JSON object."""
        return read_json_dataset(self.file["meta"], name, self.path) if "meta" in self.file else {}

    # ----- views ------------------------------------------------------------------------------
    @guarded
    def view(self, v: int, h: int) -> np.ndarray:
        """View ``(v, h)``: uint8 [Y, X, C] sRGB."""
        self._check_view(v, h)
        return self.file["views"][v, h]

    @property
    def center(self) -> np.ndarray:
        """The centre view (``camera.center_view``): uint8 [Y, X, C]."""
        return self.view(*self.camera.center_view)

    @guarded
    def views(self) -> np.ndarray:
        """All views: uint8 [V, H, Y, X, C] (reads the whole light field).

        Raises InputError when they need more memory than is available."""
        limits.check_memory(self.path, self.file["views"].nbytes, "reading all views")
        return self.file["views"][()]

    @guarded
    def view_linear(self, v: int, h: int) -> np.ndarray | None:
        """Linear radiance of view ``(v, h)`` (float [Y, X, 3]) or None when not stored."""
        self._check_view(v, h)
        return self.file["views_linear"][v, h] if "views_linear" in self.file else None

    @guarded
    def epi_h(self, y: int, v: int | None = None) -> np.ndarray:
        """Horizontal EPI: image row ``y`` of the views in grid row ``v`` (default: centre row).

        Returns uint8 [H, X, C]; EPI row ``h`` is view ``(v, h)``.
        """
        v = self.camera.center_view[0] if v is None else v
        self._check_view(v, 0)
        if not 0 <= y < self.camera.height:
            raise IndexError(f"image row {y} outside 0..{self.camera.height - 1}")
        return self.file["views"][v, :, y]

    @guarded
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
        """``"all"`` when GT ``name`` is stored for every view, ``"reference"`` for one view only
        (:class:`~lfsynth.core.schema.Coverage`)."""
        return _coverage(self._gt_dataset(name, layer))

    @cached_property
    def reference_view(self) -> tuple[int, int]:
        """The view reference-only GT belongs to (``/gt`` attr ``reference_view``); else the
        centre view."""
        with file_errors(self.path):
            if "gt" in self.file and "reference_view" in self.file["gt"].attrs:
                v, h = np.asarray(
                    self.file["gt"].attrs["reference_view"]
                ).tolist()  # checked at open
                return int(v), int(h)
        return self.camera.center_view

    @cached_property
    def layers(self) -> list[int]:
        """Depth layers present: ``[0]`` plus every ``/gt/layers/<k>``."""
        with file_errors(self.path):
            if "gt" not in self.file:
                return []
            extra = sorted(
                int(k) for k in self.file["gt"].get("layers", {}).keys()
            )  # checked at open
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

    @guarded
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

    @guarded
    def gt(
        self, name: str = "disparity", v: int | None = None, h: int | None = None, layer: int = 0
    ) -> np.ndarray:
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
                raise KeyError(
                    f"{self.path} holds ground truth {name!r} for view {ref} only, not ({v}, {h})"
                )
            return ds[()]
        return ds[v, h]

    @guarded
    def gt_all(self, name: str = "disparity", layer: int = 0) -> np.ndarray:
        """A GT dataset for all views: [V, H, Y, X(, 3)]. KeyError for reference-only GT."""
        ds = self._gt_dataset(name, layer)
        if _coverage(ds) == schema.COVERAGE_REFERENCE:
            raise KeyError(
                f"{self.path} holds ground truth {name!r} for view {self.reference_view} only"
            )
        limits.check_memory(self.path, ds.nbytes, f"reading {name} of all views")
        return ds[()]

    @cached_property
    def label_names(self) -> dict[int, str]:
        """``{label: object name}`` from the ``names`` attribute of ``/gt/labels``.

        Raises InputError when the attribute is not a JSON object of integer labels."""
        with file_errors(self.path):
            if "gt" not in self.file or "labels" not in self.file["gt"]:
                return {}
            doc = parse_json(
                self.file["gt/labels"].attrs.get("names", "{}"),
                self.path,
                "/gt/labels attribute 'names'",
            )
        try:
            return {int(k): str(n) for k, n in doc.items()}
        except ValueError:
            raise InputError(
                self.path, "/gt/labels attribute 'names' has keys that are not integer labels"
            ) from None

    @cached_property
    def material_classes(self) -> list[str]:
        """Class names of ``/gt/material`` (index = stored value).

        Raises InputError when the attribute is not a JSON list."""
        with file_errors(self.path):
            if "gt" not in self.file or "material" not in self.file["gt"]:
                return []
            doc = parse_json(
                self.file["gt/material"].attrs.get("classes", "[]"),
                self.path,
                "/gt/material attribute 'classes'",
                expect=list,
            )
        return [str(c) for c in doc]


def open(path: str | os.PathLike) -> LightField:  # noqa: A001 - mirrors h5py.File / io.open
    """Open an lfsynth HDF5 light field lazily (see :class:`LightField`)."""
    return LightField(path)


def camera_from_file(f: h5py.File, path: str) -> CameraGrid:
    """The camera grid of ``/camera``; InputError naming the first bad or missing attribute."""
    group = f.get("camera")
    if not isinstance(group, h5py.Group):
        raise InputError(path, "group /camera missing")
    missing = [a for a in schema.CAMERA_ATTRS if a not in group.attrs]
    if missing:
        raise InputError(path, f"/camera attribute(s) missing: {', '.join(missing)}")
    try:
        return CameraGrid.from_attrs(group.attrs)
    except (ValueError, TypeError) as exc:
        raise InputError(path, f"/camera attributes are invalid: {exc}") from None


def written_images(ds: h5py.Dataset, image_ndim: int) -> int:
    """How many images (the last ``image_ndim`` axes) of ``ds`` hold written data: allocated
    chunks for a chunked dataset (one image per chunk), all or none for a contiguous one."""
    count = int(np.prod(ds.shape[: ds.ndim - image_ndim], dtype=np.int64))
    if ds.chunks is None:
        return count if ds.id.get_storage_size() > 0 or ds.nbytes == 0 else 0
    per_image = int(np.prod(ds.shape[ds.ndim - image_ndim :], dtype=np.int64))
    per_chunk = int(np.prod(ds.chunks, dtype=np.int64))
    return min(count, ds.id.get_num_chunks() * max(per_chunk // max(per_image, 1), 1))


def _dataset(f: h5py.File, name: str, path: str) -> h5py.Dataset:
    obj = f.get(name)
    if obj is None:
        raise InputError(path, f"dataset /{name} missing")
    if not isinstance(obj, h5py.Dataset):
        raise InputError(path, f"/{name} is not a dataset")
    return obj


def _true(value) -> bool:
    return (
        np.ndim(value) == 0 and isinstance(value, (bool, np.bool_, int, np.integer)) and bool(value)
    )


def _coverage(ds: h5py.Dataset) -> str:
    """Coverage of a GT dataset: its ``coverage`` attribute, else told by its shape."""
    if "coverage" in ds.attrs:
        return attr_text(ds.attrs["coverage"]) or schema.COVERAGE_ALL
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


#: Deprecated alias (lfsynth 0.1): :func:`camera_from_file`.
camera_of = camera_from_file
