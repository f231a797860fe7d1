"""HCI 4D Light Field Benchmark (2016) folders, both directions.

A folder holds ``input_CamNNN.png`` (8-bit RGB, ``NNN = v*H + h``), ``parameters.cfg``
(configparser, ``=``), and optionally ``gt_disp_lowres.pfm`` / ``gt_depth_lowres.pfm`` (centre
view), ``gt_disp_lowres_CamNNN.pfm`` / ``gt_depth_lowres_CamNNN.pfm`` (every view),
``valid_mask.png`` and ``objectids_highres.png`` (centre view; the high-resolution ids are
``depth_map_scale`` times the image size and are sampled at the low-resolution pixel centres),
and the benchmark's evaluation data ``gt_disp_highres.pfm``, ``mask_<name>_lowres.png`` and
``mask_<name>_highres.png`` (kept as they are in ``/benchmark``, :mod:`lfsynth.core.regions`),
with ``gt_depth_highres.pfm`` (the high-resolution disparity's depth) on export, and lfsynth's
additions for the reference view (layer 1, material classes, edges:
:mod:`lfsynth.interop.hci2016_extras`).
"""

from __future__ import annotations

import configparser
import io
import math
import os
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lfsynth.core import limits, regions
from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError, size_text
from lfsynth.core.images import image_header, read_image, write_image
from lfsynth.core.job import LightFieldJob
from lfsynth.core.jsontext import parse_json
from lfsynth.core.lightfield import LightField
from lfsynth.core.outputs import atomic_output
from lfsynth.core.paths import check_links
from lfsynth.core.pfm import read_pfm, write_pfm
from lfsynth.core.schema import GZIP_LEVEL
from lfsynth.interop.formats import Format, imported_provenance
from lfsynth.interop.hci2016_extras import read_extras, write_extras

CFG_NAME = "parameters.cfg"
#: Largest parameters.cfg read (the benchmark's own are under 1 KB).
MAX_CFG_BYTES = 1 << 20

#: Numeric keys every parameters.cfg must have, by section.
REQUIRED_KEYS = {
    "intrinsics": (
        "focal_length_mm",
        "image_resolution_x_px",
        "image_resolution_y_px",
        "sensor_size_mm",
    ),
    "extrinsics": (
        "num_cams_x",
        "num_cams_y",
        "baseline_mm",
        "focus_distance_m",
        "center_cam_x_m",
        "center_cam_y_m",
        "center_cam_z_m",
        "center_cam_rx_rad",
        "center_cam_ry_rad",
        "center_cam_rz_rad",
    ),
}
#: Optional keys that must be numeric when present.
NUMERIC_OPTIONAL = {
    "intrinsics": ("fstop",),
    "extrinsics": ("offset",),
    "meta": (
        "cycles_seed",
        "disp_min",
        "disp_max",
        "frustum_disp_min",
        "frustum_disp_max",
        "depth_map_scale",
        "foreground_disparity",
        "background_disparity",
    ),
}
INTEGER_KEYS = {"image_resolution_x_px", "image_resolution_y_px", "num_cams_x", "num_cams_y"}


def view_name(index: int) -> str:
    return f"input_Cam{index:03d}.png"


def read_cfg(path: str | os.PathLike) -> tuple[dict[str, dict[str, str]], dict[str, float]]:
    """Read ``parameters.cfg``: ``(raw strings by section, numeric values by key)``.

    Raises InputError for a missing file, a syntax error, a missing required key or a
    non-numeric value.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "no such file (an HCI 2016 folder needs parameters.cfg)")
    data = limits.read_bounded(path, MAX_CFG_BYTES, "parameters.cfg")
    parser = configparser.ConfigParser(interpolation=None)
    try:
        parser.read_string(data.decode("utf-8"), source=path)
    except (configparser.Error, UnicodeDecodeError, RecursionError) as exc:
        raise InputError(path, f"not a valid cfg file ({str(exc).splitlines()[0]})") from None
    raw = {s: dict(parser.items(s)) for s in parser.sections()}
    values: dict[str, float] = {}
    for section, keys in REQUIRED_KEYS.items():
        for key in keys:
            if key not in raw.get(section, {}):
                raise InputError(path, f"key '{key}' missing in section [{section}]")
    for section, keys in list(REQUIRED_KEYS.items()) + list(NUMERIC_OPTIONAL.items()):
        for key in keys:
            if key in raw.get(section, {}):
                text = raw[section][key]
                try:
                    values[key] = float(text)
                except ValueError:
                    raise InputError(
                        path, f"[{section}] {key} = {text!r:.40} is not a number"
                    ) from None
                if not math.isfinite(values[key]) and key != "focus_distance_m":
                    raise InputError(
                        path, f"[{section}] {key} = {text!r:.40} is not a finite number"
                    )
                if key in INTEGER_KEYS and (not values[key].is_integer() or values[key] < 1):
                    raise InputError(
                        path, f"[{section}] {key} = {text!r} is not a positive integer"
                    )
    for key in ("focal_length_mm", "sensor_size_mm", "focus_distance_m"):
        if not values[key] > 0:
            raise InputError(path, f"{key} = {raw_value(raw, key)} must be > 0")
    if not (math.isfinite(values["baseline_mm"]) and values["baseline_mm"] >= 0):
        raise InputError(path, f"baseline_mm = {raw_value(raw, 'baseline_mm')} must be >= 0")
    return raw, values


def raw_value(raw: dict[str, dict[str, str]], key: str) -> str | None:
    for section in raw.values():
        if key in section:
            return section[key]
    return None


def import_hci2016(
    src: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    overwrite: bool = False,
    compression: int = GZIP_LEVEL,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Import an HCI 2016 benchmark folder into an lfsynth light field at ``out_path``.

    Views and disparity are stored exactly as in the files; depth comes from the depth PFMs when
    present, else from the disparity by the camera model. GT of every view is used when all
    ``gt_disp_lowres_CamNNN.pfm`` exist, else the centre-view PFM becomes reference-view GT.
    """
    folder = Path(src)
    if not folder.is_dir():
        raise InputError(folder, "no such folder")
    job = LightFieldJob(out_path, inputs=[folder], overwrite=overwrite, command="import hci2016")
    check_links(folder, "HCI 2016 folder")
    raw, values = read_cfg(folder / CFG_NAME)
    camera = _camera_of(folder, values)
    names = _check_views(folder, camera)
    gt = _read_gt(folder, camera)
    extras = read_extras(folder, camera.resolution, raw)
    gt["reference"].update(extras["reference"])
    gt["reference_names"] += list(extras["reference"])
    per_view = gt.pop("per_view")
    cfg_meta = raw.get("meta", {})
    scene = cfg_meta.get("scene", folder.name)
    benchmark = _read_benchmark(folder, camera, values, cfg_meta.get("stratified", scene))
    first = read_image(folder / names[0])
    channels = first.shape[2]
    meta = {
        "scene": {"name": scene},
        "provenance": {"format": "hci2016", "source": str(folder.resolve()), "cfg": raw},
    }
    with job.writer(
        camera,
        gt=gt["all_names"],
        reference_gt=gt["reference_names"],
        channels=channels,
        source="hci2016",
        scene=scene,
        category=cfg_meta.get("category", ""),
        meta=meta,
        label_names=gt.get("label_names"),
        compression=compression,
        reference_layers=list(extras["layers"]),
        layer_extras=_layer_extras(extras["layers"]),
        **({"material_classes": extras["material_classes"]} if extras["material_classes"] else {}),
    ) as writer:
        if writer.reference_pending:
            writer.write_reference_gt(layers=extras["layers"], **gt["reference"])
        for v, h in writer.pending():
            path = folder / names[v * camera.H + h]
            image = first if (v, h) == (0, 0) else read_image(path)
            _check_view(path, image, camera, names[0], channels)
            writer.write_view(v, h, image, **per_view(v, h))
            if on_view:
                on_view(v, h)
        if benchmark is not None:
            writer.write_benchmark(benchmark)
    return job.out


def _layer_extras(layers: dict) -> tuple[str, ...]:
    """The optional layer datasets (``disparity_vertical``) the folder's layer 1 has."""
    return tuple(n for n in ("disparity_vertical",) if any(n in data for data in layers.values()))


def _camera_of(folder: Path, values: dict[str, float]) -> CameraGrid:
    """The camera grid of a cfg's numeric values, its total pixel count checked."""
    try:
        camera = CameraGrid.from_hci2016(values)
    except ValueError as exc:
        raise InputError(folder / CFG_NAME, str(exc)) from None
    V, H = camera.grid
    limits.check_total_pixels(
        folder / CFG_NAME, V * H * camera.resolution[0] * camera.resolution[1], V * H, "views"
    )
    return camera


def _check_size(path: Path, shape: tuple[int, ...], camera: CameraGrid, whence: str = "") -> None:
    """InputError unless ``shape[:2]`` is the camera's image size (``whence``: where the
    expected size comes from, appended to the message)."""
    if tuple(shape[:2]) != camera.resolution:
        raise InputError(
            path, f"is {size_text(*shape[:2])}, expected {size_text(*camera.resolution)}{whence}"
        )


def _check_views(folder: Path, camera: CameraGrid) -> list[str]:
    """The view file names, every one present and its header of the cfg's size (before anything
    is written)."""
    V, H = camera.grid
    names = [view_name(i) for i in range(V * H)]
    missing = [n for n in names if not (folder / n).is_file()]
    if missing:
        raise InputError(
            folder, f"{len(missing)} of {V * H} views missing, e.g. {', '.join(missing[:3])}"
        )
    for name in names:
        _check_size(folder / name, image_header(folder / name), camera, f" from {CFG_NAME}")
    return names


def _check_view(path: Path, image: np.ndarray, camera: CameraGrid, first: str, channels: int):
    """InputError unless a decoded view is 8-bit, of the cfg's size and of the first view's
    channel count."""
    _check_size(path, image.shape, camera, f" from {CFG_NAME}")
    if image.shape[2] != channels:
        raise InputError(path, f"has {image.shape[2]} channels, {first} has {channels}")
    if image.dtype != np.uint8:
        raise InputError(path, f"is {image.dtype}, HCI 2016 views are 8-bit")


def _read_benchmark(folder: Path, camera: CameraGrid, values: dict[str, float], stratified: str):
    """The benchmark's evaluation data of the folder (:func:`lfsynth.core.regions.read_hci_folder`)
    with the cfg's layer disparities, or None."""
    benchmark = regions.read_hci_folder(
        folder,
        camera.resolution,
        values.get("depth_map_scale", regions.HIGHRES_SCALE),
        stratified,
    )
    if benchmark is not None:
        benchmark.foreground_disparity = values.get("foreground_disparity", math.nan)
        benchmark.background_disparity = values.get("background_disparity", math.nan)
    return benchmark


def _read_pfm_checked(path: Path, camera: CameraGrid) -> np.ndarray:
    data = read_pfm(path)
    if data.ndim != 2:
        raise InputError(path, "is a 3-channel PFM, expected 1 channel (Pf)")
    _check_size(path, data.shape, camera)
    return data


def _depth_and_disparity(
    camera: CameraGrid, disp_path: Path, depth_path: Path, depth_file: bool
) -> dict[str, np.ndarray]:
    """``{depth, disparity, valid}`` of one view: float32 [Y, X] disparity (px) from its PFM, depth
    (m) from its PFM when ``depth_file`` (warning where the two disagree), else from the
    disparity; valid where both are finite."""
    disparity = _read_pfm_checked(disp_path, camera)
    if depth_file:
        depth = _read_pfm_checked(depth_path, camera)
        expected = camera.disparity_from_depth(depth)
        if np.nanmax(np.abs(expected - disparity), initial=0) > 1e-3:
            warnings.warn(
                f"{depth_path}: depth disagrees with {disp_path.name} by more than 1e-3 px"
            )
    else:
        depth = camera.depth_from_disparity(disparity).astype(np.float32)
    return {
        "depth": depth,
        "disparity": disparity,
        "valid": np.isfinite(depth) & np.isfinite(disparity),
    }


def _read_gt(folder: Path, camera: CameraGrid) -> dict:
    """Find the GT files: which datasets are per view, which reference-only, and their data.

    Returns ``{per_view: (v, h) -> {name: array}, all_names, reference: {name: array},
    reference_names}`` and ``label_names`` where the folder has object ids.
    """
    per_view, all_names, reference = _disparity_gt(folder, camera)
    result: dict = {}
    mask_path = folder / "valid_mask.png"
    if mask_path.is_file():
        mask = read_image(mask_path)[..., 0] > 0
        _check_size(mask_path, mask.shape, camera)
        if "valid" in reference:
            reference["valid"] &= mask
        else:  # per-view GT: the mask refines the centre view's validity
            per_view = _masked_centre(per_view, mask, camera.center_view)
    ids_path = folder / "objectids_highres.png"
    if ids_path.is_file():
        ids = read_image(ids_path)[..., 0]
        reference["labels"] = _downsample_ids(ids, camera, ids_path)
        result["label_names"] = {
            int(i): f"object_{int(i)}" for i in np.unique(reference["labels"]) if i != 0
        }
    result.update(
        per_view=per_view, all_names=all_names, reference=reference, reference_names=list(reference)
    )
    return result


def _disparity_gt(folder: Path, camera: CameraGrid) -> tuple[Callable, list[str], dict]:
    """``(per_view, per-view GT names, reference GT)`` from the disparity and depth PFMs: every
    view's when all ``gt_disp_lowres_CamNNN.pfm`` exist, else the centre view's (if any)."""
    V, H = camera.grid
    n = V * H
    disp_all = [folder / f"gt_disp_lowres_Cam{i:03d}.pfm" for i in range(n)]
    depth_all = [folder / f"gt_depth_lowres_Cam{i:03d}.pfm" for i in range(n)]
    some = sum(p.is_file() for p in disp_all)
    if some == n:
        have_depth_all = all(p.is_file() for p in depth_all)

        def per_view(v: int, h: int) -> dict:
            i = v * H + h
            return _depth_and_disparity(camera, disp_all[i], depth_all[i], have_depth_all)

        return per_view, ["depth", "disparity", "valid"], {}
    if some:
        warnings.warn(
            f"{folder}: only {some} of {n} per-view disparity PFMs; using the centre-view GT"
        )
    reference: dict[str, np.ndarray] = {}
    centre, centre_depth = folder / "gt_disp_lowres.pfm", folder / "gt_depth_lowres.pfm"
    if centre.is_file():
        reference.update(_depth_and_disparity(camera, centre, centre_depth, centre_depth.is_file()))
    return (lambda v, h: {}), [], reference


def _masked_centre(per_view: Callable, mask: np.ndarray, centre_view: tuple[int, int]) -> Callable:
    """``per_view`` with the centre view's ``valid`` GT (where it has one) and-ed with ``mask``."""

    def masked(v: int, h: int) -> dict:
        gt = per_view(v, h)
        if (v, h) == centre_view and "valid" in gt:
            gt["valid"] = gt["valid"] & mask
        return gt

    return masked


def _downsample_ids(ids: np.ndarray, camera: CameraGrid, path: Path) -> np.ndarray:
    """Object ids at the image resolution: the high-res sample at each low-res pixel centre."""
    (y, x), (Y, X) = ids.shape, camera.resolution
    if (y, x) == (Y, X):
        return ids.astype(np.uint16)
    if y % Y or x % X or y // Y != x // X:
        raise InputError(
            path, f"is {size_text(y, x)}, not an integer multiple of the {size_text(Y, X)} views"
        )
    k = y // Y
    return ids[k // 2 :: k, k // 2 :: k].astype(np.uint16)


# ----- export ------------------------------------------------------------------------------------
def format_value(value: float, original: str | None) -> str:
    """The cfg text of ``value``: the original text when it parses to (nearly) the same number."""
    if original is not None:
        try:
            if math.isclose(float(original), float(value), rel_tol=1e-9, abs_tol=1e-12):
                return original
        except ValueError:
            pass
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return repr(float(value))


#: The sections and keys of an exported ``parameters.cfg``, in the benchmark's order.
CFG_SECTIONS = {
    "intrinsics": [*REQUIRED_KEYS["intrinsics"], "fstop"],
    "extrinsics": [*REQUIRED_KEYS["extrinsics"], "offset"],
}


def cfg_text(lf: LightField) -> str:
    """``parameters.cfg`` text for an opened light field."""
    camera = lf.camera
    params = camera.to_hci2016()
    original = imported_provenance(lf, Format.HCI2016).get("cfg", {})
    parser = configparser.ConfigParser(interpolation=None)
    for section, keys in CFG_SECTIONS.items():
        parser.add_section(section)
        given = original.get(section, {})
        for key in keys:
            if key in params:
                if key == "offset" and "offset" not in given and original:
                    continue  # the benchmark's own files have no offset: keep it that way
                parser.set(section, key, format_value(params[key], given.get(key)))
            elif key in given:
                parser.set(section, key, given[key])
            elif (
                key == "fstop"
            ):  # lfsynth's cameras are pinholes: the benchmark's all-in-focus value
                parser.set(section, key, "100.0")
        for key, text in given.items():  # keys of newer writers, kept verbatim
            if not parser.has_option(section, key):
                parser.set(section, key, text)
    meta = _cfg_meta(lf, original)
    parser.add_section("meta")
    for key, text in meta.items():
        parser.set("meta", key, text)
    for section, items in original.items():
        if not parser.has_section(section):
            parser.add_section(section)
            for key, text in items.items():
                parser.set(section, key, text)
    out = io.StringIO()
    parser.write(out)
    return out.getvalue()


def _cfg_meta(lf: LightField, original: dict) -> dict[str, str]:
    """The ``[meta]`` section of an exported ``parameters.cfg``: an imported file's own, else
    the light field's scene, date, version and disparity range; with the high-resolution GT's
    scale and a stratified analogue's keys."""
    meta = dict(original.get("meta", {}))
    if not meta:
        versions = parse_json(lf.attrs.get("versions", "{}"), lf.path, "the versions attribute")
        version = versions.get("lfsynth", "")
        meta = {
            "scene": lf.scene,
            "category": lf.category,
            "date": str(lf.attrs.get("created", ""))[:10],
            "version": f"lfsynth {version}",
        }
        if "disparity" in lf.gt_names():
            d = lf.gt("disparity")
            if np.isfinite(d).any():
                meta["disp_min"] = repr(float(np.nanmin(d)))
                meta["disp_max"] = repr(float(np.nanmax(d)))
                # the range an estimator should search: the GT's, widened to whole half pixels
                meta["frustum_disp_min"] = repr(float(np.floor(2.0 * np.nanmin(d)) / 2.0))
                meta["frustum_disp_max"] = repr(float(np.ceil(2.0 * np.nanmax(d)) / 2.0))
        meta.update(authors="lfsynth", contact="")
    # the benchmark's toolkit reads the high-res GT's scale unconditionally: the scale of the
    # light field's high-resolution GT (lfsynth.core.regions), else 1 (the object ids at the
    # views' size)
    benchmark = regions.attributes(lf)
    meta["depth_map_scale"] = (
        repr(float(benchmark.scale))
        if benchmark is not None
        else meta.get("depth_map_scale", "1.0")
    )
    if benchmark is not None and benchmark.stratified and benchmark.stratified != meta.get("scene"):
        # lfsynth's analogue of a stratified benchmark scene (keys the toolkit does not read)
        meta["stratified"] = benchmark.stratified
        for key in ("foreground_disparity", "background_disparity"):
            if math.isfinite(getattr(benchmark, key)):
                meta[key] = repr(float(getattr(benchmark, key)))
    return meta


def export_hci2016(
    lf: LightField,
    dst: str | os.PathLike,
    *,
    overwrite: bool = False,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Write an HCI 2016 benchmark folder at ``dst`` (atomically: built beside it, then renamed)."""
    try:
        cfg = cfg_text(lf)
    except ValueError as exc:
        raise InputError(lf.path, f"cannot be written as HCI 2016: {exc}") from None
    with atomic_output(dst, overwrite=overwrite, kind="hci2016", inputs=[lf.path]) as tmp:
        _write_folder(lf, tmp, write_extras(lf, tmp, cfg), on_view)
    return os.fspath(dst)


def _write_folder(lf: LightField, tmp: Path, cfg: str, on_view) -> None:
    camera = lf.camera
    H = camera.H
    (tmp / CFG_NAME).write_text(cfg)
    for v, h in camera.views():
        image = lf.view(v, h)
        write_image(tmp / view_name(v * H + h), image)
        if on_view:
            on_view(v, h)
    names = lf.gt_names()
    ref = lf.reference_view
    for name, stem in (("disparity", "gt_disp_lowres"), ("depth", "gt_depth_lowres")):
        if name not in names:
            continue
        if lf.gt_coverage(name) == "all":
            for v, h in camera.views():
                write_pfm(tmp / f"{stem}_Cam{v * H + h:03d}.pfm", lf.gt(name, v, h))
        write_pfm(tmp / f"{stem}.pfm", lf.gt(name, *ref))
    if "valid" in names:
        valid = lf.gt("valid", *ref)
        if not valid.all():
            write_image(tmp / "valid_mask.png", valid.astype(np.uint8) * 255)
    if lf.benchmark is not None:
        regions.write_hci_folder(lf.benchmark, tmp)
        if "gt_disp" in lf.benchmark.highres:  # what the dataset's read_depth(highres=True) reads
            depth = camera.depth_from_disparity(lf.benchmark.highres["gt_disp"].astype(np.float64))
            write_pfm(tmp / "gt_depth_highres.pfm", depth.astype(np.float32))
    if "labels" in names:  # at the cfg's depth_map_scale (each id repeated over its high-res block)
        labels = lf.gt("labels", *ref)
        k = _ids_scale(cfg)
        labels = np.repeat(np.repeat(labels, k, axis=0), k, axis=1)
        write_image(
            tmp / "objectids_highres.png",
            labels.astype(np.uint8 if labels.max() < 256 else np.uint16),
        )


def _ids_scale(cfg: str) -> int:
    """The integer ``[meta] depth_map_scale`` of a cfg text (1 where it is missing or not a
    whole number)."""
    parser = configparser.ConfigParser(interpolation=None)
    parser.read_string(cfg)
    try:
        scale = float(parser.get("meta", "depth_map_scale", fallback="1"))
    except ValueError:
        return 1
    return int(scale) if scale >= 1 and scale == int(scale) else 1
