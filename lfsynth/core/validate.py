"""Check an lfsynth HDF5 file against the format spec (docs/format.md) and list every problem.

:func:`validate` decodes every chunk of the view and GT data, one view at a time, so memory
stays at a few images whatever the size of the light field. A file that is not HDF5 at all (or
whose structure :mod:`lfsynth.core.hdf5` refuses) raises :class:`InputError`; everything else, a
corrupt chunk included, comes back as a list of one-line problems (empty = valid).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import h5py
import numpy as np

from lfsynth.core import limits, regions, schema
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError, shown
from lfsynth.core.hdf5 import attr_text, file_errors, is_library_error, library_message, open_h5
from lfsynth.core.jsontext import parse_json
from lfsynth.core.lightfield import written_images


def validate(path: str | os.PathLike, progress: Callable[[int], None] | None = None) -> list[str]:
    """Validate the light field at ``path``; returns the problems found, one line each.

    ``progress`` (optional) is called with the number of views checked so far.

    Every chunk of the view and GT data is decoded, one view at a time; a chunk that fails to
    decompress or fails its checksum is a problem naming the dataset and the view.

    Raises:
        InputError: the file is not HDF5, its structure is corrupt (the HDF5 library cannot read
            it), leaves the file (external links or storage) or exceeds the bounds of
            :mod:`lfsynth.core.hdf5` (nesting depth, chunk size).
    """
    path = os.fspath(path)
    with open_h5(path) as f, file_errors(path):
        return _Checker(f, progress).run()


def view_count(path: str | os.PathLike) -> int | None:
    """The number of views the file's ``/camera`` declares (for a progress bar), or None."""
    try:
        with open_h5(path) as f, file_errors(os.fspath(path)):
            camera = CameraGrid.from_attrs(f["camera"].attrs)
        return camera.V * camera.H
    except (InputError, KeyError, TypeError, ValueError):
        return None


class _Checker:
    def __init__(self, f: h5py.File, progress):
        self.f = f
        self.problems: list[str] = []
        self.progress = progress or (lambda n: None)

    def bad(self, text: str) -> None:
        self.problems.append(text)

    def run(self) -> list[str]:
        f = self.f
        if "lfsynth_format" not in f.attrs:
            self.bad("root attribute 'lfsynth_format' missing: not an lfsynth light field")
            return self.problems
        if "meta" not in f:
            self.bad(
                "group /meta missing (docs/format.md: /meta/scene, /meta/render, /meta/provenance)"
            )
        elif not isinstance(f["meta"], h5py.Group):
            self.bad("/meta is not a group")
        if "gt" in f and not isinstance(f["gt"], h5py.Group):
            self.bad("/gt is not a group")
            return self.problems
        self.check_root()
        camera = self.check_camera()
        if camera is None or not self.check_views(camera):
            return self.problems
        self.check_gt_layout(camera)
        self.check_render(camera)
        self.check_benchmark(camera)
        self.check_meta()
        if not self.problems:
            self.check_pixels(camera)
        return self.problems

    # ----- structure --------------------------------------------------------------------------
    def check_root(self) -> None:
        attrs = self.f.attrs
        for name in schema.ROOT_ATTRS:
            if name not in attrs:
                self.bad(f"root attribute '{name}' missing")
        version = attrs.get("lfsynth_format")
        if not (
            np.ndim(version) == 0
            and isinstance(version, (int, np.integer))
            and not isinstance(version, (bool, np.bool_))
        ):
            self.bad(
                f"root attribute 'lfsynth_format' is {shown(version)}, expected the integer "
                f"{schema.FORMAT_VERSION}"
            )
        elif int(version) != schema.FORMAT_VERSION:
            self.bad(f"lfsynth_format is {int(version)}, expected {schema.FORMAT_VERSION}")
        if "convention" in attrs and attr_text(attrs["convention"]) != schema.CONVENTION:
            self.bad(f"convention is {shown(attrs['convention'])}, expected {schema.CONVENTION!r}")
        if "complete" in attrs and not (
            np.ndim(attrs["complete"]) == 0 and bool(attrs["complete"])
        ):
            self.bad("file is incomplete: its writer was interrupted (re-run it to resume)")
        for name in ("source", "scene", "category", "created"):
            if name in attrs and attr_text(attrs[name]) is None:
                self.bad(f"root attribute '{name}' is {shown(attrs[name])}, expected a string")
        if "versions" in attrs:
            try:
                parse_json(attrs["versions"], "", "root attribute 'versions'")
            except InputError:
                self.bad("root attribute 'versions' is not a JSON object string")
        done = self.f.get("view_complete")
        if isinstance(done, h5py.Dataset) and done.dtype == bool and done.size <= limits.MAX_VIEWS:
            values = done[()]
            if not np.all(values):
                self.bad(
                    f"/view_complete: {int(np.count_nonzero(values))} of {values.size} "
                    "views written"
                )

    def check_camera(self) -> CameraGrid | None:
        if "camera" not in self.f:
            self.bad("group /camera missing")
            return None
        if not isinstance(self.f["camera"], h5py.Group):
            self.bad("/camera is not a group")
            return None
        attrs = self.f["camera"].attrs
        ok = True
        for name, shape in schema.CAMERA_ATTRS.items():
            if name not in attrs:
                self.bad(f"/camera attribute '{name}' missing")
                ok = False
            elif np.shape(attrs[name]) != shape:
                self.bad(
                    f"/camera attribute '{name}' has shape {np.shape(attrs[name])}, "
                    f"expected {shape}"
                )
                ok = False
        if not ok:
            return None
        try:
            camera = CameraGrid.from_attrs(attrs)
        except (ValueError, TypeError) as exc:
            self.bad(f"/camera attributes are invalid: {exc}")
            return None
        if (
            np.asarray(attrs["focal_length_px"]).dtype.kind not in "iuf"
            or np.asarray(attrs["disparity_offset_px"]).dtype.kind not in "iuf"
        ):
            self.bad("/camera attributes focal_length_px and disparity_offset_px must be numbers")
            return camera
        if not math.isclose(float(attrs["focal_length_px"]), camera.focal_length_px, rel_tol=1e-9):
            self.bad(
                f"/camera focal_length_px {float(attrs['focal_length_px'])} != "
                f"focal_length_mm*max(X,Y)/sensor_size_mm = {camera.focal_length_px}"
            )
        if not np.allclose(
            attrs["disparity_offset_px"], camera.disparity_offset_px, rtol=1e-9, atol=1e-12
        ):
            self.bad("/camera disparity_offset_px disagrees with f_px*baseline/focus_distance")
        for name, expected in (
            ("K", camera.Ks()),
            ("world_from_camera", camera.world_from_cameras()),
        ):
            if name not in self.f["camera"]:
                self.bad(f"dataset /camera/{name} missing")
                continue
            ds = self.f["camera"][name]
            if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "iuf":
                self.bad(f"/camera/{name} is not a numeric dataset")
            elif ds.shape != expected.shape:
                self.bad(f"/camera/{name} has shape {ds.shape}, expected {expected.shape}")
            elif not np.allclose(ds[()], expected, rtol=1e-9, atol=1e-9):
                self.bad(
                    f"/camera/{name} disagrees with the camera-grid model of /camera's attributes"
                )
        return camera

    def check_views(self, camera: CameraGrid) -> bool:
        if "views" not in self.f:
            self.bad("dataset /views missing")
            return False
        ds = self.f["views"]
        if not isinstance(ds, h5py.Dataset):
            self.bad("/views is not a dataset")
            return False
        expected = (*camera.grid, *camera.resolution)
        if ds.ndim != 5 or ds.shape[:4] != expected or ds.shape[4] not in (1, 3, 4):
            self.bad(f"/views has shape {ds.shape}, expected {expected + ('C',)} with C in 1, 3, 4")
            return False
        if ds.dtype != np.uint8:
            self.bad(f"/views has dtype {ds.dtype}, expected uint8")
        self.check_chunks(ds, 3)
        written = written_images(ds, 3)
        if written < camera.V * camera.H:
            self.bad(f"/views: only {written} of {camera.V * camera.H} views were ever written")
        if "views_linear" in self.f:
            lin = self.f["views_linear"]
            if not isinstance(lin, h5py.Dataset):
                self.bad("/views_linear is not a dataset")
            elif lin.shape != (*expected, 3):
                self.bad(f"/views_linear has shape {lin.shape}, expected {(*expected, 3)}")
            if lin.dtype not in (np.float16, np.float32):
                self.bad(f"/views_linear has dtype {lin.dtype}, expected float16 or float32")
        if "view_complete" not in self.f:
            self.bad("dataset /view_complete missing")
        elif (
            not isinstance(self.f["view_complete"], h5py.Dataset)
            or self.f["view_complete"].dtype != bool
        ):
            self.bad("/view_complete is not a bool dataset")
        elif self.f["view_complete"].shape != camera.grid:
            self.bad(
                f"/view_complete has shape {self.f['view_complete'].shape}, expected {camera.grid}"
            )
        return True

    def check_chunks(self, ds: h5py.Dataset, image_ndim: int) -> None:
        if ds.ndim > image_ndim:
            expected = (1,) * (ds.ndim - image_ndim) + ds.shape[-image_ndim:]
            if ds.chunks != expected:
                self.bad(
                    f"{ds.name} is chunked {ds.chunks}, expected one image per chunk {expected}"
                )

    def gt_groups(self) -> list[tuple[int, h5py.Group]]:
        gt = self.f["gt"]
        groups = [(0, gt)]
        layers = gt.get("layers")
        if isinstance(layers, h5py.Group):
            for key in layers:
                if key.isdigit() and int(key) >= 1 and isinstance(layers[key], h5py.Group):
                    groups.append((int(key), layers[key]))
        return groups

    def check_gt_layout(self, camera: CameraGrid) -> None:
        if "gt" not in self.f:
            return
        gt = self.f["gt"]
        layers = gt.get("layers")
        if layers is not None and not isinstance(layers, h5py.Group):
            self.bad("/gt/layers is not a group")
        for key in layers if isinstance(layers, h5py.Group) else ():
            if not key.isdigit() or int(key) < 1:
                self.bad(f"/gt/layers/{key[:40]}: layer names are integers >= 1")
            elif not isinstance(layers[key], h5py.Group):
                self.bad(f"/gt/layers/{key} is not a group")
        ref = gt.attrs.get("reference_view")
        if ref is None or np.shape(ref) != (2,) or np.asarray(ref).dtype.kind not in "iu":
            self.bad("/gt attribute 'reference_view' [v, h] (two integers) missing")
        elif not (0 <= int(ref[0]) < camera.V and 0 <= int(ref[1]) < camera.H):
            self.bad(f"/gt reference_view {list(ref)} outside the {camera.V}x{camera.H} grid")
        if not bool(gt.attrs.get("reference_written", True)):
            self.bad("/gt: reference-view ground truth was declared but never written")
        for layer, group in self.gt_groups():
            names = [k for k in group if isinstance(group[k], h5py.Dataset)]
            for name in names:
                ds = group[name]
                if (
                    name not in schema.GT_SPECS
                    or (layer > 0 and name not in schema.LAYER_NAMES + schema.LAYER_EXTRAS)
                    or (layer == 0 and name in schema.LAYER_EXTRAS)
                ):
                    self.bad(f"{ds.name}: unknown ground-truth dataset")
                    continue
                coverage = attr_text(ds.attrs.get("coverage"))
                if coverage not in (schema.COVERAGE_ALL, schema.COVERAGE_REFERENCE):
                    self.bad(
                        f"{ds.name} attribute 'coverage' is {coverage!r}, expected 'all' or "
                        "'reference'"
                    )
                    continue
                dtype, tail = schema.GT_SPECS[name]
                lead = camera.grid if coverage == schema.COVERAGE_ALL else ()
                shape = (*lead, *camera.resolution, *tail)
                if ds.shape != shape:
                    self.bad(
                        f"{ds.name} has shape {ds.shape}, expected {shape} (coverage {coverage})"
                    )
                if ds.dtype != dtype:
                    self.bad(f"{ds.name} has dtype {ds.dtype}, expected {dtype}")
                if coverage == schema.COVERAGE_ALL:
                    self.check_chunks(ds, 2 + len(tail))
            required = schema.LAYER_NAMES if layer > 0 or "depth" in names else ()
            for name in required:
                if name not in names:
                    self.bad(
                        f"{group.name}/{name} missing (depth, disparity and valid go together)"
                    )
            coverages = {
                attr_text(group[n].attrs.get("coverage")) for n in schema.LAYER_NAMES if n in names
            }
            if len(coverages) > 1:
                self.bad(f"{group.name}: depth, disparity and valid have different coverage")
        if isinstance(gt.get("labels"), h5py.Dataset):
            try:
                names = parse_json(gt["labels"].attrs["names"], "", "/gt/labels attribute 'names'")
                {int(k): str(v) for k, v in names.items()}
            except (KeyError, ValueError, InputError):
                self.bad("/gt/labels attribute 'names' missing or not a JSON object {label: name}")
        if isinstance(gt.get("material"), h5py.Dataset):
            try:
                parse_json(
                    gt["material"].attrs["classes"],
                    "",
                    "/gt/material attribute 'classes'",
                    expect=list,
                )
            except (KeyError, InputError):
                self.bad("/gt/material attribute 'classes' missing or not a JSON list")

    def check_render(self, camera: CameraGrid) -> None:
        """``/render``: declared datasets of the right shape and dtype; samples >= 1 and noise >= 0
        in every written view; a view over its noise target only where it reached ``max_spp``."""
        group = self.f.get("render")
        if group is None:
            return
        if not isinstance(group, h5py.Group):
            self.bad("/render is not a group")
            return
        found = {}
        for name in group:
            ds = group[name]
            if name not in schema.RENDER_DATASETS:
                self.bad(
                    f"/render/{shown(name)}: unknown render dataset (known: "
                    f"{', '.join(schema.RENDER_DATASETS)})"
                )
                continue
            dtype, kind, _ = schema.RENDER_DATASETS[name]
            shape = camera.grid if kind == "view" else (*camera.grid, *camera.resolution)
            if not isinstance(ds, h5py.Dataset) or ds.shape != shape or ds.dtype != dtype:
                self.bad(f"/render/{name} is not {dtype.name} {shape}")
                continue
            if kind == "view":
                found[name] = ds[()]
        complete = self.f.get("view_complete")
        done = np.ones(camera.grid, bool)
        if isinstance(complete, h5py.Dataset) and complete.shape == camera.grid:
            done = np.asarray(complete[()]).astype(bool)  # a mask, whatever its stored dtype
        if "spp" in found and np.any(found["spp"][done] < 1):
            self.bad("/render/spp: a written view has fewer than 1 sample per pixel")
        for name in ("noise_p99", "noise_median"):
            if name in found and np.any(found[name][done] < 0):
                self.bad(f"/render/{name}: negative noise")
        settings = self._render_settings()
        target, max_spp = settings.get("noise_target"), settings.get("max_spp")
        if (
            isinstance(target, (int, float))
            and isinstance(max_spp, int)
            and "spp" in found
            and "noise_p99" in found
        ):
            early = done & (found["noise_p99"] > target) & (found["spp"] < max_spp)
            if early.any():
                v, h = np.argwhere(early)[0]
                self.bad(
                    f"/render: view ({v}, {h}) stopped at {found['spp'][v, h]} spp with "
                    f"noise {found['noise_p99'][v, h]:.3g} DN over its target {target:g} "
                    f"(max_spp {max_spp})"
                )

    def _render_settings(self) -> dict:
        try:
            doc = parse_json(self.f["meta"]["render"][()], "", "/meta/render")
        except (InputError, KeyError, TypeError, ValueError, AttributeError):
            return {}  # check_meta reports a bad /meta/render
        settings = doc.get("settings")
        return settings if isinstance(settings, dict) else {}

    def check_benchmark(self, camera: CameraGrid) -> None:
        """``/benchmark`` (lfsynth.core.regions): datasets at the views' size or ``scale`` times it,
        float32 ``gt_disp`` at high resolution only, uint8 masks, a known stratified scene
        (nothing is read but the attributes)."""
        group = self.f.get(regions.GROUP)
        if group is None:
            return
        if not isinstance(group, h5py.Group):
            self.bad(f"/{regions.GROUP} is not a group")
            return
        try:
            regions.layout(group, camera.resolution)
        except (ValueError, TypeError) as exc:
            self.bad(f"/{regions.GROUP}: {exc}")

    def check_meta(self) -> None:
        if not isinstance(self.f.get("meta"), h5py.Group):
            return
        for name in self.f["meta"]:
            ds = self.f["meta"][name]
            if (
                not isinstance(ds, h5py.Dataset)
                or ds.shape != ()
                or ds.dtype.kind not in ("O", "S", "U")
            ):
                self.bad(f"/meta/{name[:40]} is not a JSON string")
                continue
            try:
                parse_json(ds[()], "", f"/meta/{name}")
            except InputError:
                self.bad(f"/meta/{name[:40]} is not a JSON object")

    # ----- pixel data -------------------------------------------------------------------------
    def check_pixels(self, camera: CameraGrid) -> None:
        """Per view: every chunk of the view data and the GT decoded (a chunk that fails to
        decompress or fails its checksum is a problem naming the dataset and the view), then the
        NaN policy, masks consistent, disparity equal to the conversion of depth. Memory: one
        view of each dataset at a time."""
        groups = self.gt_groups() if "gt" in self.f else []
        if groups:
            ref = tuple(int(i) for i in self.f["gt"].attrs["reference_view"])
            self.check_gt_view(camera, groups, schema.COVERAGE_REFERENCE, (), ref)
        images = self.view_datasets()
        for n, (v, h) in enumerate(camera.views(), 1):
            for ds in images:
                self.decoded(ds, (v, h), f"view {(v, h)}")
            if groups:
                self.check_gt_view(camera, groups, schema.COVERAGE_ALL, (v, h), (v, h))
            self.progress(n)
            if len(self.problems) > 50:
                self.bad("more than 50 problems; stopped checking")
                return

    def view_datasets(self) -> list[h5py.Dataset]:
        """The per-view image datasets besides GT: ``/views``, ``/views_linear``, the per-pixel
        ``/render`` maps (their shapes were checked before)."""
        found = [self.f["views"]] + ([self.f["views_linear"]] if "views_linear" in self.f else [])
        render = self.f.get("render")
        for name in render if isinstance(render, h5py.Group) else ():
            if schema.RENDER_DATASETS.get(name, (None, "view"))[1] == "image":
                found.append(render[name])
        return found

    def decoded(self, ds: h5py.Dataset, index: tuple, where: str) -> np.ndarray | None:
        """``ds[index]`` (one view: one chunk), or None after listing a chunk the HDF5 library
        cannot decode (failed decompression or checksum) as a problem."""
        try:
            return ds[index]
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
            if not is_library_error(exc):
                raise
            self.bad(
                f"{ds.name} {where}: corrupt chunk, the HDF5 library cannot decode it "
                f"({library_message(exc)})"
            )
            return None

    def decoded_gt(
        self, groups, coverage: str, index: tuple, where: str
    ) -> list[dict[str, np.ndarray]]:
        """Every GT dataset of ``coverage`` at one view, per layer of ``groups``: ``{name: array}``
        (a dataset whose chunk cannot be decoded is listed as a problem and left out)."""
        out = []
        for _, group in groups:
            found = {}
            for name in group:
                ds = group[name]
                if isinstance(ds, h5py.Dataset) and attr_text(ds.attrs.get("coverage")) == coverage:
                    found[name] = self.decoded(ds, index, where)
            out.append({k: a for k, a in found.items() if a is not None})
        return out

    def check_gt_view(
        self, camera: CameraGrid, groups, coverage: str, index: tuple, view: tuple
    ) -> None:
        """Decode the GT datasets of one coverage at one view (``index`` () for reference-only)
        and check them."""
        where = f"view {view}"
        data = self.decoded_gt(groups, coverage, index, where)
        for (_, group), found in zip(groups, data):
            label = group.name
            depth, disparity, valid = (found.get(n) for n in schema.LAYER_NAMES)
            if depth is None or disparity is None or valid is None:
                continue
            if np.any(depth <= 0):
                self.bad(
                    f"{label}/depth {where}: {int(np.sum(depth <= 0))} pixel(s) <= 0 (depth "
                    "is planar z > 0, NaN = no hit)"
                )
            if np.any(np.isnan(depth) != np.isnan(disparity)):
                self.bad(f"{label}/disparity {where}: NaN where depth is not (or the reverse)")
            vertical = found.get("disparity_vertical")
            if vertical is not None and np.any(np.isnan(vertical) != np.isnan(disparity)):
                self.bad(
                    f"{label}/disparity_vertical {where}: NaN where disparity is not (or "
                    "the reverse)"
                )
            if np.any(valid & ~np.isfinite(depth)):
                self.bad(
                    f"{label}/valid {where}: {int(np.sum(valid & ~np.isfinite(depth)))} "
                    "valid pixel(s) without finite depth"
                )
            finite = np.isfinite(depth) & np.isfinite(disparity)
            expected = camera.disparity_from_depth(depth[finite])
            err = np.abs(disparity[finite].astype(np.float64) - expected)
            tol = schema.DISPARITY_ATOL_PX + schema.DISPARITY_RTOL * np.abs(expected)
            if np.any(err > tol):
                self.bad(
                    f"{label}/disparity {where}: differs from the conversion of depth by up "
                    f"to {err.max():.3g} px "
                    f"at {int(np.sum(err > tol))} pixel(s)"
                )
        gt, read = groups[0][1], data[0].get
        normals = read("normals")
        if normals is not None:
            finite = np.all(np.isfinite(normals), axis=-1)
            if np.any(np.abs(np.linalg.norm(normals[finite], axis=-1) - 1) > 1e-3):
                self.bad(f"/gt/normals {where}: normals that are not unit length (NaN = no hit)")
        material = read("material")
        if material is not None and material.size:
            classes = parse_json(gt["material"].attrs.get("classes", "[]"), "", "", expect=list)
            if int(material.max()) >= len(classes):
                self.bad(
                    f"/gt/material {where}: value {int(material.max())} has no class "
                    f"(classes: {classes})"
                )
        labels = read("labels")
        if labels is not None:
            known = {int(k) for k in parse_json(gt["labels"].attrs.get("names", "{}"), "", "")}
            unnamed = sorted(set(np.unique(labels).tolist()) - {0} - known)
            if known and unnamed:
                self.bad(
                    f"/gt/labels {where}: label(s) {unnamed[:5]} have no name in the "
                    "'names' attribute"
                )
        sigma = read("depth_sigma")
        if sigma is not None and np.any(sigma < 0):
            self.bad(f"/gt/depth_sigma {where}: negative uncertainty")
