"""HCI 2013 light-field archive files (``lf.h5``), both directions.

Root attributes yRes, xRes, vRes, hRes, channels, vSampling, hSampling, focalLength, dH, dV,
shift (some files: camDistance, with focalLength then a field of view in radians; see
:meth:`CameraGrid.from_hci2013`). Datasets ``LF`` uint8 [V, H, Y, X, C], ``GT_DEPTH`` and
``GT_DEPTH_MASK`` ([V, H, Y, X] or centre-view [Y, X]), and for two-layer scenes
``GT_DEPTH_FOREGROUND`` / ``GT_DEPTH_BACKGROUND`` with their ``_MASK`` datasets, which become
layer 0 and layer 1.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import h5py
import numpy as np

from lfsynth.core import limits
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError
from lfsynth.core.h5write import h5_output
from lfsynth.core.hdf5 import file_errors
from lfsynth.core.job import LightFieldJob
from lfsynth.core.lightfield import LightField, open_h5
from lfsynth.core.outputs import atomic_output
from lfsynth.core.schema import GZIP_LEVEL
from lfsynth.interop.formats import Format, imported_provenance

REQUIRED_ATTRS = ("yRes", "xRes", "vRes", "hRes", "focalLength", "dH")
#: Kept verbatim in provenance and written back on export.
PASSTHROUGH_ATTRS = ("vSampling", "hSampling")


def _scalar(value):
    value = np.asarray(value)
    return value.item() if value.size == 1 else value.tolist()


def import_hci2013(
    src: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    overwrite: bool = False,
    compression: int = GZIP_LEVEL,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Import an HCI 2013 ``lf.h5`` into an lfsynth light field at ``out_path``."""
    src = os.fspath(src)
    job = LightFieldJob(out_path, inputs=[src], overwrite=overwrite, command="import hci2013")
    with open_h5(src) as f, file_errors(src):
        attrs = {k: _scalar(v) for k, v in f.attrs.items()}
        camera = camera_from_attrs(attrs, src)
        lf = f.get("LF")
        if not isinstance(lf, h5py.Dataset):
            raise InputError(src, "dataset LF missing")
        expected = (*camera.grid, *camera.resolution)
        if lf.ndim != 5 or lf.shape[:4] != expected:
            raise InputError(
                src, f"LF has shape {lf.shape}, expected {expected + ('C',)} from the attributes"
            )
        if lf.dtype != np.uint8:
            raise InputError(src, f"LF has dtype {lf.dtype}, expected uint8")
        layers = _gt_layers(f, camera, src)
        all_names, ref_names, per_view_layers, ref_layers = [], [], [], []
        for k, (coverage, _) in layers.items():
            if k == 0:
                (all_names if coverage == "all" else ref_names).extend(
                    ["depth", "disparity", "valid"]
                )
            else:
                (per_view_layers if coverage == "all" else ref_layers).append(k)
        meta = {
            "provenance": {
                "format": "hci2013",
                "source": os.path.abspath(src),
                "attrs": {k: v for k, v in attrs.items() if isinstance(v, (int, float, str, list))},
            }
        }
        with job.writer(
            camera,
            gt=all_names,
            reference_gt=ref_names,
            layers=per_view_layers,
            reference_layers=ref_layers,
            channels=lf.shape[4],
            source="hci2013",
            scene=os.path.splitext(os.path.basename(src))[0],
            meta=meta,
            compression=compression,
        ) as writer:
            if writer.reference_pending:
                gt0 = layers[0][1](None) if 0 in layers and layers[0][0] == "reference" else {}
                writer.write_reference_gt(
                    **gt0, layers={k: layers[k][1](None) for k in ref_layers} or None
                )
            for v, h in writer.pending():
                gt0 = layers[0][1]((v, h)) if 0 in layers and layers[0][0] == "all" else {}
                extra = {k: layers[k][1]((v, h)) for k in per_view_layers}
                writer.write_view(v, h, lf[v, h], layers=extra or None, **gt0)
                if on_view:
                    on_view(v, h)
    return job.out


def camera_from_attrs(attrs: dict, src: str) -> CameraGrid:
    """The camera grid of an ``lf.h5``'s root attributes; InputError naming the attribute that
    is missing, not a number, or out of range."""
    missing = [a for a in REQUIRED_ATTRS if a not in attrs]
    if missing:
        raise InputError(
            src, f"root attribute(s) {', '.join(missing)} missing (not an HCI 2013 lf.h5?)"
        )
    numeric = {}
    for key in (*REQUIRED_ATTRS, "dV", "shift", "camDistance"):
        if key in attrs:
            value = attrs[key]
            if (
                isinstance(value, (bool, str, bytes, list))
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise InputError(
                    src, f"root attribute {key} is {value!r:.40}, expected a finite number"
                )
            numeric[key] = float(value)
    for key in ("yRes", "xRes", "vRes", "hRes"):
        if not (numeric[key].is_integer() and numeric[key] >= 1):
            raise InputError(
                src, f"root attribute {key} = {numeric[key]:g} is not a positive integer"
            )
    limits.check_grid(src, int(numeric["vRes"]), int(numeric["hRes"]), "vRes x hRes")
    limits.check_pixels(src, int(numeric["yRes"]), int(numeric["xRes"]), "yRes x xRes")
    for key in ("dH", "dV"):
        if key in numeric and not numeric[key] > 0:
            raise InputError(
                src,
                f"root attribute {key} = {numeric[key]:g} is the camera spacing and must be > 0",
            )
    if not numeric["focalLength"] > 0:
        raise InputError(
            src, f"root attribute focalLength = {numeric['focalLength']:g} must be > 0"
        )
    if "camDistance" in numeric and not numeric["camDistance"] > 0:
        raise InputError(
            src,
            f"root attribute camDistance = {numeric['camDistance']:g} is the focus distance and "
            "must be > 0",
        )
    if "camDistance" not in numeric and numeric.get("shift", 0.0) < 0:
        raise InputError(
            src,
            f"root attribute shift = {numeric['shift']:g} puts the zero-disparity plane behind "
            "the cameras (expected shift >= 0)",
        )
    try:
        return CameraGrid.from_hci2013(numeric)
    except ValueError as exc:
        raise InputError(src, f"bad camera attributes ({exc})") from None


def _gt_layers(f: h5py.File, camera: CameraGrid, src: str) -> dict[int, tuple[str, Callable]]:
    """``{layer: (coverage, read(view or None) -> {depth, valid})}`` from the GT datasets
    present."""
    if "GT_DEPTH_FOREGROUND" in f:
        sources = {0: "GT_DEPTH_FOREGROUND"}
        if "GT_DEPTH_BACKGROUND" in f:
            sources[1] = "GT_DEPTH_BACKGROUND"
    elif "GT_DEPTH" in f:
        sources = {0: "GT_DEPTH"}
    else:
        return {}
    layers = {}
    for k, name in sources.items():
        ds = f[name]
        if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "iuf":
            raise InputError(src, f"{name} is not a numeric dataset")
        if ds.shape == (*camera.grid, *camera.resolution):
            coverage = "all"
        elif ds.shape == camera.resolution:
            coverage = "reference"
        else:
            raise InputError(
                src,
                f"{name} has shape {ds.shape}, expected {(*camera.grid, *camera.resolution)} or "
                f"{camera.resolution}",
            )
        mask = f.get(name + "_MASK")
        if mask is not None and (
            not isinstance(mask, h5py.Dataset) or mask.dtype.kind not in "biuf"
        ):
            raise InputError(src, f"{name}_MASK is not a numeric dataset")
        if mask is not None and mask.shape != ds.shape:
            raise InputError(src, f"{name}_MASK has shape {mask.shape}, {name} has {ds.shape}")
        layers[k] = (coverage, _reader(ds, mask, camera))
    return layers


def _reader(ds: h5py.Dataset, mask: h5py.Dataset | None, camera: CameraGrid) -> Callable:
    def read(view):
        index = () if view is None else view
        depth = ds[index].astype(np.float32)
        depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
        valid = np.isfinite(depth)
        if mask is not None:
            valid &= mask[index].astype(bool)
        return {"depth": depth, "valid": valid}

    return read


def export_hci2013(
    lf: LightField,
    dst: str | os.PathLike,
    *,
    overwrite: bool = False,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Write an HCI 2013 ``lf.h5`` (standard variant: focal length in px, shift) at ``dst``.

    Written under a temporary name and renamed when complete.
    """
    camera = lf.camera
    original = imported_provenance(lf, Format.HCI2013).get("attrs", {})
    with atomic_output(dst, overwrite=overwrite, inputs=[lf.path]) as tmp, h5_output(tmp) as f:
        attrs = camera.to_hci2013()
        attrs["channels"] = lf.shape[4]
        for key in PASSTHROUGH_ATTRS:
            attrs[key] = original.get(key, 1.0)
        for key, value in attrs.items():
            f.attrs[key] = value
        V, H, Y, X, C = lf.shape
        out = f.create_dataset(
            "LF",
            shape=(V, H, Y, X, C),
            dtype=np.uint8,
            chunks=(1, 1, Y, X, C),
            compression="gzip",
            compression_opts=GZIP_LEVEL,
        )
        for v, h in camera.views():
            out[v, h] = lf.view(v, h)
            if on_view:
                on_view(v, h)
        two_layer = 1 in lf.layers
        for layer, name in (
            (0, "GT_DEPTH_FOREGROUND" if two_layer else "GT_DEPTH"),
            (1, "GT_DEPTH_BACKGROUND"),
        ):
            if layer not in lf.layers or "depth" not in lf.gt_names(layer):
                continue
            if lf.gt_coverage("depth", layer) == "all":
                depth, valid = lf.gt_all("depth", layer), lf.gt_all("valid", layer)
            else:
                depth, valid = lf.gt("depth", layer=layer), lf.gt("valid", layer=layer)
            _write_depth(f, name, depth, valid)
            if two_layer and layer == 0:
                _write_depth(f, "GT_DEPTH", depth, valid)
    return os.fspath(dst)


def _write_depth(f: h5py.File, name: str, depth: np.ndarray, valid: np.ndarray) -> None:
    """Datasets ``name`` (float32 depth) and ``name_MASK`` (uint8 0/1), gzip-compressed."""
    f.create_dataset(
        name, data=depth.astype(np.float32), compression="gzip", compression_opts=GZIP_LEVEL
    )
    f.create_dataset(
        name + "_MASK", data=valid.astype(np.uint8), compression="gzip", compression_opts=GZIP_LEVEL
    )


#: Deprecated alias (lfsynth 0.1): :func:`camera_from_attrs`.
camera_of = camera_from_attrs
