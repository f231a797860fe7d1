"""Benchmark evaluation data of a light field: high-resolution GT and region masks (``/benchmark``).

The HCI 4D benchmark scores some metrics on a disparity map ``scale`` times (10×) finer than the
views and each region metric on a mask of its own (planes, smooth surfaces, discontinuities, fine
structures, and the masks of the stratified scenes). lfsynth keeps them, for the reference view
of layer 0, in the group ``/benchmark`` (docs/format.md, section "Benchmark evaluation data"):

- attributes ``scale`` (int, the high-resolution factor), ``stratified`` (``""`` or the
  benchmark scene whose stratified metrics apply: ``backgammon``, ``dots``, ``pyramids``,
  ``stripes``), ``foreground_disparity`` / ``background_disparity`` (float, px; the
  extrapolated fore- and background of the fattening/thinning metrics, NaN: the benchmark's own
  rule, a column of the GT);
- ``/benchmark/lowres/<stem>`` [Y, X] and ``/benchmark/highres/<stem>`` [scale·Y, scale·X] with
  the benchmark's file stems: ``gt_disp`` (float32 px per view step, in low-resolution pixels,
  NaN = no surface; high resolution only, the low-resolution GT is ``/gt/disparity``) and
  ``mask_<name>`` (uint8: 0/1, or labels for ``mask_boxes``, ``mask_dots_by_size``,
  ``mask_vertical_bins``).

An HCI 2016 folder holds the same as ``<stem>_lowres.png|pfm`` and ``<stem>_highres.png|pfm``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import h5py
import numpy as np

from lfsynth.core.errors import InputError, shown, size_text
from lfsynth.core.images import image_header, read_image, write_image
from lfsynth.core.pfm import pfm_header, read_pfm, write_pfm

GROUP = "benchmark"
#: The benchmark's high-resolution factor.
HIGHRES_SCALE = 10
#: Stratified benchmark scenes, and those whose general metrics (MSE, BadPix, Q25) the benchmark
#: scores at high resolution.
STRATIFIED = ("backgammon", "dots", "pyramids", "stripes")
GENERAL_HIGHRES = ("backgammon", "dots", "stripes")
#: Masks that hold labels rather than 0/1.
LABEL_MASKS = ("mask_boxes", "mask_dots_by_size", "mask_vertical_bins")
#: The masks the benchmark toolkit reads for each stratified scene, at the resolution it scores
#: them at (it skips the whole scene when one is missing).
TOOLKIT_MASKS = {
    "backgammon": {"mask_foreground_fattening": "highres", "mask_foreground_thinning": "highres"},
    "dots": {"mask_background": "highres", "mask_boxes": "highres", "mask_dots_by_size": "highres"},
    "pyramids": {
        "mask_plane": "lowres",
        "mask_sphere_in": "lowres",
        "mask_sphere_out": "lowres",
        "mask_pyramids": "lowres",
    },
    "stripes": {
        "mask_low_texture": "highres",
        "mask_high_contrast": "highres",
        "mask_low_contrast": "highres",
    },
}
RESOLUTIONS = ("lowres", "highres")


@dataclass
class RegionData:
    """High-resolution GT and masks of a light field's reference view (module docstring).

    ``lowres`` / ``highres``: stem -> array (float32 ``gt_disp``; uint8 ``mask_*``), [Y, X] and
    [scale·Y, scale·X].
    """

    shape: tuple[int, int]
    scale: int = HIGHRES_SCALE
    lowres: dict[str, np.ndarray] = field(default_factory=dict)
    highres: dict[str, np.ndarray] = field(default_factory=dict)
    stratified: str = ""
    foreground_disparity: float = math.nan
    background_disparity: float = math.nan

    def __post_init__(self):
        if self.stratified not in ("", *STRATIFIED):
            raise ValueError(
                f"stratified {shown(self.stratified)}: expected '' or one of "
                f"{', '.join(STRATIFIED)}"
            )
        if self.scale < 1:
            raise ValueError(f"scale {self.scale} < 1")
        for resolution in RESOLUTIONS:
            expected = self.shape_at(resolution == "highres")
            for stem, data in getattr(self, resolution).items():
                if data.shape != expected:
                    raise ValueError(
                        f"{resolution} {stem}: shape {data.shape}, expected {expected}"
                    )
        if "gt_disp" in self.lowres:
            raise ValueError("the low-resolution gt_disp is the light field's /gt/disparity")

    def shape_at(self, highres: bool) -> tuple[int, int]:
        return (
            (self.shape[0] * self.scale, self.shape[1] * self.scale)
            if highres
            else tuple(self.shape)
        )

    @property
    def general_highres(self) -> bool:
        """Whether the benchmark scores MSE, BadPix and Q25 of this scene at high resolution."""
        return self.stratified in GENERAL_HIGHRES and "gt_disp" in self.highres

    def mask_names(self) -> list[str]:
        return sorted({s for s in (*self.lowres, *self.highres) if s.startswith("mask_")})

    def mask(self, name: str, highres: bool) -> np.ndarray | None:
        """Mask ``mask_<name>`` at one resolution: bool [Y', X'] (labels uint8 for
        :data:`LABEL_MASKS`); taken from the other resolution where only that one is stored
        (sampled at the pixel centres, or repeated by nearest neighbour); None when absent."""
        stem = name if name.startswith("mask_") else f"mask_{name}"
        mine, other = (self.highres, self.lowres) if highres else (self.lowres, self.highres)
        if stem in mine:
            data = mine[stem]
        elif stem in other:
            data = (
                upsampled(other[stem], self.scale)
                if highres
                else downsampled(other[stem], self.scale)
            )
        else:
            return None
        return data if stem in LABEL_MASKS else data > 0


def upsampled(image: np.ndarray, scale: int) -> np.ndarray:
    """[Y, X] -> [scale·Y, scale·X], each pixel repeated over its block (a mask brought to the
    other resolution; the benchmark toolkit brings an estimate to high resolution otherwise:
    :func:`lfsynth.analysis.benchmark.toolkit_upsampled`)."""
    from scipy import ndimage

    return (
        ndimage.zoom(image, scale, order=0, grid_mode=True, mode="nearest") if scale > 1 else image
    )


def downsampled(image: np.ndarray, scale: int) -> np.ndarray:
    """[scale·Y, scale·X] -> [Y, X]: the sample at each low-resolution pixel centre."""
    return image[scale // 2 :: scale, scale // 2 :: scale] if scale > 1 else image


# ----- HDF5 --------------------------------------------------------------------------------------
def write(f, data: RegionData, compression: int = 4) -> None:
    """Write (replace) ``/benchmark`` of an open, writable h5py file (gzip ``compression``
    level, 0 = none)."""
    if GROUP in f:
        del f[GROUP]
    group = f.create_group(GROUP)
    group.attrs["scale"] = np.int64(data.scale)
    group.attrs["stratified"] = data.stratified
    group.attrs["foreground_disparity"] = float(data.foreground_disparity)
    group.attrs["background_disparity"] = float(data.background_disparity)
    for resolution in RESOLUTIONS:
        sub = group.create_group(resolution)
        for stem, array in getattr(data, resolution).items():
            dtype = np.float32 if stem == "gt_disp" else np.uint8
            options = (
                {"compression": "gzip", "compression_opts": compression} if compression > 0 else {}
            )
            sub.create_dataset(stem, data=np.asarray(array, dtype), **options)


def read(lf) -> RegionData | None:
    """The ``/benchmark`` data of an open :class:`~lfsynth.core.lightfield.LightField`, or None.

    Raises:
        InputError: a ``/benchmark`` group whose datasets do not fit its scale or the views.
    """
    return _checked(lf, with_arrays=True)


def attributes(lf) -> RegionData | None:
    """The ``/benchmark`` attributes of an open light field (scale, stratified scene, fore- and
    background disparity) as a RegionData without arrays, nothing read but them; None when
    the file has none. Raises InputError like :func:`read`."""
    return _checked(lf, with_arrays=False)


def _checked(lf, with_arrays: bool) -> RegionData | None:
    """:func:`layout` of the light field's ``/benchmark`` (None without one), its datasets read
    after the check where ``with_arrays``; a bad group is an InputError naming the file."""
    group = lf.file.get(GROUP)
    if group is None:
        return None
    try:
        declared = layout(group, lf.camera.resolution)  # shapes checked before anything is read
        if not with_arrays:
            return declared["data"]
        arrays = {r: {stem: group[r][stem][()] for stem in declared[r]} for r in RESOLUTIONS}
        return replace(declared["data"], **arrays)
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise InputError(lf.path, f"/benchmark: {exc}") from None


def layout(group, shape: tuple[int, int]) -> dict:
    """Check an HDF5 ``/benchmark`` group without reading its datasets: ``{"lowres": [stems],
    "highres": [stems], "data": RegionData with the attributes and no arrays}``.

    Raises:
        ValueError: an unknown member, a dataset of the wrong dtype or shape, bad attributes.
    """
    scale = group.attrs.get("scale", HIGHRES_SCALE)
    if not (isinstance(scale, (int, np.integer)) and 1 <= scale <= 64):
        raise ValueError(f"scale {scale!r} is not an integer in 1..64")
    data = RegionData(
        shape=tuple(shape),
        scale=int(scale),
        stratified=str(group.attrs.get("stratified", "")),
        foreground_disparity=float(group.attrs.get("foreground_disparity", math.nan)),
        background_disparity=float(group.attrs.get("background_disparity", math.nan)),
    )
    unknown = sorted(set(group) - set(RESOLUTIONS))
    if unknown:
        raise ValueError(
            f"unknown member(s) {', '.join(shown(u) for u in unknown[:5])} (known: "
            f"{', '.join(RESOLUTIONS)})"
        )
    out: dict = {"data": data}
    for resolution in RESOLUTIONS:
        sub = group.get(resolution)
        if sub is not None and not isinstance(sub, h5py.Group):
            raise ValueError(f"{resolution} is not a group")
        stems = list(sub) if sub is not None else []
        expected = data.shape_at(resolution == "highres")
        for stem in stems:
            ds = sub[stem]
            dtype = np.float32 if stem == "gt_disp" else np.uint8
            if (
                not isinstance(ds, h5py.Dataset)
                or not (stem == "gt_disp" or stem.startswith("mask_"))
                or ds.dtype != dtype
            ):
                raise ValueError(
                    f"{resolution}/{shown(stem)}: expected float32 gt_disp or a uint8 mask_<name>"
                )
            if ds.shape != expected:
                raise ValueError(
                    f"{resolution}/{shown(stem)}: shape {ds.shape}, expected {expected}"
                )
            if stem == "gt_disp" and resolution == "lowres":
                raise ValueError("the low-resolution gt_disp is the light field's /gt/disparity")
        out[resolution] = stems
    return out


# ----- HCI 2016 folders --------------------------------------------------------------------------
def read_hci_folder(
    folder: str | os.PathLike, shape: tuple[int, int], scale: float, scene: str
) -> RegionData | None:
    """``gt_disp_highres.pfm`` and every ``mask_*_lowres.png`` / ``mask_*_highres.png`` of an HCI
    2016 folder (None when it has none of them); ``scale`` is the cfg's ``depth_map_scale``,
    ``scene`` the benchmark scene it is (or is an analogue of: ``[meta] stratified``).
    Every file's size is checked from its header before it is decoded.

    Raises:
        InputError: a file of the wrong size, an unreadable file, or a non-integer scale.
    """
    folder = Path(folder)
    files = sorted(p for p in folder.iterdir() if p.is_file() and _stem_of(p.name) is not None)
    if not files:
        return None
    if not (float(scale).is_integer() and scale >= 1):
        raise InputError(
            folder / "parameters.cfg",
            f"depth_map_scale = {scale:g} is not a whole number >= 1, needed for the "
            "high-resolution files",
        )
    k = int(scale)
    lowres: dict[str, np.ndarray] = {}
    highres: dict[str, np.ndarray] = {}
    for path in files:
        stem, resolution = _stem_of(path.name)
        expected = (shape[0] * k, shape[1] * k) if resolution == "highres" else tuple(shape)
        declared = pfm_header(path)[:2] if path.suffix == ".pfm" else image_header(path)[:2]
        if tuple(declared) != expected:
            raise InputError(
                path,
                f"is {size_text(*declared)}, expected {size_text(*expected)} ({resolution}, "
                f"depth_map_scale {k})",
            )
        if path.suffix == ".pfm":
            data = read_pfm(path)
            if data.ndim != 2:
                raise InputError(path, "is a 3-channel PFM, expected 1 channel (Pf)")
        else:
            image = read_image(path)
            data = image.max(axis=2) if stem not in LABEL_MASKS else image[..., 0]
            if data.dtype != np.uint8 and stem not in LABEL_MASKS:
                data = data > 0
            if data.max(initial=0) > 255:
                raise InputError(path, f"holds labels up to {int(data.max())}, more than 255")
        (highres if resolution == "highres" else lowres)[stem] = data
    lowres.pop("gt_disp", None)  # the low-resolution GT is the light field's /gt/disparity
    stratified = scene if scene in STRATIFIED else ""
    return RegionData(
        shape=tuple(shape), scale=k, lowres=lowres, highres=highres, stratified=stratified
    )


def _stem_of(name: str) -> tuple[str, str] | None:
    """``("mask_planes", "lowres")`` of ``mask_planes_lowres.png``; ``("gt_disp", "highres")``
    of ``gt_disp_highres.pfm``; None for any other file."""
    if name == "gt_disp_highres.pfm":
        return "gt_disp", "highres"
    if name.startswith("mask_") and name.endswith(".png"):
        for resolution in RESOLUTIONS:
            if name.endswith(f"_{resolution}.png") and len(name) > len(f"mask__{resolution}.png"):
                return name[: -len(f"_{resolution}.png")], resolution
    return None


def write_hci_folder(data: RegionData, folder: Path) -> list[str]:
    """Write the benchmark's file names into ``folder`` (being built); the names written. A
    stratified scene also gets every mask the toolkit reads for it (:data:`TOOLKIT_MASKS`) at
    the resolution it reads it: taken from the other resolution where only that one is stored,
    empty where the scene has none (an analogue without spheres has an empty
    ``mask_sphere_in``), so that the toolkit scores the folder rather than skipping it."""
    names = []
    arrays = {resolution: dict(getattr(data, resolution)) for resolution in RESOLUTIONS}
    for stem, resolution in TOOLKIT_MASKS.get(data.stratified, {}).items():
        if stem not in arrays[resolution]:
            found = data.mask(stem, resolution == "highres")
            arrays[resolution][stem] = (
                np.zeros(data.shape_at(resolution == "highres"), np.uint8)
                if found is None
                else np.asarray(found, np.uint8)
            )
    for resolution in RESOLUTIONS:
        for stem, array in arrays[resolution].items():
            if stem == "gt_disp":
                name = f"gt_disp_{resolution}.pfm"
                write_pfm(folder / name, np.asarray(array, np.float32))
            else:
                name = f"{stem}_{resolution}.png"
                values = np.asarray(array, np.uint8)
                write_image(
                    folder / name,
                    values if stem in LABEL_MASKS else (values > 0).astype(np.uint8) * 255,
                )
            names.append(name)
    return names
