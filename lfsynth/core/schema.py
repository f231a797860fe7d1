"""Names, dtypes and shapes of the lfsynth HDF5 format, version 1 (spec: docs/format.md).

Writers, readers and the validator share these tables, so the format is defined in one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

FORMAT_VERSION = 1
CONVENTION = "hci4d"

#: Root attributes every complete file carries.
ROOT_ATTRS = (
    "lfsynth_format",
    "convention",
    "source",
    "scene",
    "category",
    "created",
    "versions",
    "complete",
)

#: ``/camera`` attributes (see CameraGrid.to_attrs) and their shapes (() = scalar).
CAMERA_ATTRS = {
    "grid": (2,),
    "resolution": (2,),
    "baseline_m": (2,),
    "focal_length_px": (),
    "focal_length_mm": (),
    "sensor_size_mm": (),
    "focus_distance_m": (),
    "disparity_offset_px": (2,),
    "world_from_center": (4, 4),
}

#: Ground-truth datasets: name -> (dtype, trailing shape after [V, H, Y, X] or [Y, X]).
GT_SPECS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "depth": (np.dtype(np.float32), ()),
    "disparity": (np.dtype(np.float32), ()),
    "valid": (np.dtype(np.bool_), ()),
    "edges": (np.dtype(np.bool_), ()),
    "normals": (np.dtype(np.float32), (3,)),
    "labels": (np.dtype(np.uint16), ()),
    "material": (np.dtype(np.uint8), ()),
    "depth_sigma": (np.dtype(np.float32), ()),
    "disparity_vertical": (np.dtype(np.float32), ()),
}

#: Datasets of a further depth layer ``/gt/layers/<k>`` (k >= 1).
LAYER_NAMES = ("depth", "disparity", "valid")
#: Optional datasets of a further depth layer: the vertical EPI slope (px per view step, in the
#: units of ``disparity``), stored where reflections and refractions are astigmatic.
LAYER_EXTRAS = ("disparity_vertical",)

#: Default material classes of ``/gt/material`` (value = index). A file records its own list
#: (attribute ``material_classes`` of ``/gt``), so readers go by name.
MATERIAL_CLASSES = ("none", "diffuse", "glossy", "mirror", "glass", "emitter")
#: The material classes of ground truth from registered scans: what a scan can tell apart.
SCAN_MATERIAL_CLASSES = ("none", "diffuse", "glass")

#: The per-view ground truth a render stores (``lfsynth render``; disparity and valid follow).
RENDERED_GT_NAMES = ("depth", "normals", "labels", "material", "edges")
#: The ground truth registration stores from scans (``lfsynth groundtruth register``).
REGISTERED_GT_NAMES = (
    "depth",
    "disparity",
    "valid",
    "edges",
    "normals",
    "labels",
    "material",
    "depth_sigma",
)


class Coverage(StrEnum):
    """Attribute ``coverage`` of each GT dataset: stored for every view ([V, H, Y, X, ...]) or for
    the reference view only ([Y, X, ...], the view in the ``/gt`` attribute ``reference_view``)."""

    ALL = "all"
    REFERENCE = "reference"


COVERAGE_ALL = Coverage.ALL
COVERAGE_REFERENCE = Coverage.REFERENCE


@dataclass(frozen=True)
class ExtraSpec:
    """An extra dataset of captures: dtype, number of axes, whether its first two axes are the
    view grid (then stored one image per chunk), and what it holds."""

    dtype: np.dtype
    ndim: int
    per_view: bool
    doc: str


#: Extra datasets a job may write with ``LightFieldWriter.write_extra`` (spec: docs/format.md).
EXTRA_DATASETS: dict[str, ExtraSpec] = {
    "capture/weight": ExtraSpec(
        np.dtype(np.float16),
        4,
        True,
        "[V, H, Y, X] white-image weight of every decoded sample, 0 outside the micro-images"
        " (lenslet raws)",
    ),
    "capture/virtual_depth": ExtraSpec(
        np.dtype(np.float32),
        2,
        False,
        "[Y, X] virtual depth of the micro-lens each pixel of the reference view comes from"
        " (focused plenoptic raws)",
    ),
    "capture/lenses": ExtraSpec(
        np.dtype(np.float64),
        2,
        False,
        "[K, 4] micro-lens centre x, y (px), lens type, chosen patch size (px)"
        " (focused plenoptic raws)",
    ),
}


class RenderKind(StrEnum):
    """What a ``/render/<name>`` dataset holds: one value per view [V, H] or a map per view
    [V, H, Y, X]."""

    VIEW = "view"
    IMAGE = "image"


#: Per-view image-quality datasets of renders, ``/render/<name>``, written with each view: name ->
#: (dtype, :class:`RenderKind`, what).
RENDER_DATASETS: dict[str, tuple[np.dtype, RenderKind, str]] = {
    "spp": (
        np.dtype(np.int32),
        RenderKind.VIEW,
        "samples the view's most-sampled pixel got (both halves; every pixel's without adaptive"
        " sampling)",
    ),
    "spp_mean": (
        np.dtype(np.float32),
        RenderKind.VIEW,
        "mean samples per pixel of the view (both halves)",
    ),
    "noise_p99": (
        np.dtype(np.float32),
        RenderKind.VIEW,
        "99th percentile of the view's noise map, 8-bit sRGB DN (NaN: not measured)",
    ),
    "noise_median": (
        np.dtype(np.float32),
        RenderKind.VIEW,
        "median of the view's noise map, 8-bit sRGB DN (NaN: not measured)",
    ),
    "noise_map": (
        np.dtype(np.float16),
        RenderKind.IMAGE,
        "per-pixel noise of the stored view, 8-bit sRGB DN",
    ),
    "spp_map": (
        np.dtype(np.uint32),
        RenderKind.IMAGE,
        "samples every pixel got (both halves), written with the noise map",
    ),
    "denoised": (
        np.dtype(np.bool_),
        RenderKind.IMAGE,
        "pixels the denoiser changed (False: the plain mean of the samples)",
    ),
    "cross_view": (
        np.dtype(np.bool_),
        RenderKind.IMAGE,
        "pixels that hold the mean of every view's estimate of their surface point (--cross-view)",
    ),
}

#: Absolute and relative tolerance of the check "stored disparity == disparity from stored depth"
#: (float32 storage of both rounds at about 1e-7 relative).
DISPARITY_ATOL_PX = 1e-4
DISPARITY_RTOL = 1e-5

#: Default gzip level of pixel datasets. benchmarks/io.py on the HCI backgammon views: level 1
#: stores 81% of the raw size at 42 MB/s, level 4 82% at 32 MB/s; natural images gain little more.
GZIP_LEVEL = 1
