"""lfsynth's additions to an HCI 2016 folder: the truth of a rendered light field that the
benchmark's format has no file for (docs/conventions.md, "HCI 4D benchmark 2016"), for the reference
view, which the folder's own ``gt_disp_lowres.pfm`` belongs to.

- ``lfsynth_layer1_disp.pfm``, ``lfsynth_layer1_depth.pfm`` (float32 [Y, X], px per view step
  and m, NaN where there is no second layer), ``lfsynth_layer1_valid.png`` (0/255) and, where the
  light field has it, ``lfsynth_layer1_disp_vertical.pfm``: layer 1, what mirrors and glass show;
- ``lfsynth_material.png`` (uint8 class ids [Y, X]) with the class names, comma-separated, in
  ``parameters.cfg`` as ``[lfsynth] material_classes``;
- ``lfsynth_edges.png`` (0/255): the GT edges.

The benchmark's toolkit reads none of them (it reads its own file names only); ``lfsynth
import`` reads them back, every file's size checked from its header before it is decoded.
"""

from __future__ import annotations

import configparser
import io
from pathlib import Path

import numpy as np

from lfsynth.core.errors import InputError, size_text
from lfsynth.core.images import image_header, read_image, write_image
from lfsynth.core.pfm import pfm_header, read_pfm, write_pfm

SECTION = "lfsynth"
LAYER1 = {
    "disparity": "lfsynth_layer1_disp.pfm",
    "depth": "lfsynth_layer1_depth.pfm",
    "valid": "lfsynth_layer1_valid.png",
    "disparity_vertical": "lfsynth_layer1_disp_vertical.pfm",
}
MATERIAL = "lfsynth_material.png"
EDGES = "lfsynth_edges.png"


def write_extras(lf, folder: Path, cfg: str) -> str:
    """Write the additions of the light field's reference view into ``folder`` (being built);
    the cfg text with the ``[lfsynth]`` section they need."""
    ref = lf.reference_view
    names = lf.gt_names()
    if 1 in lf.layers:
        layer = lf.gt_names(1)
        for name, file in LAYER1.items():
            if name not in layer:
                continue
            data = lf.gt(name, *ref, layer=1)
            if name == "valid":
                write_image(folder / file, np.asarray(data, bool).astype(np.uint8) * 255)
            else:
                write_pfm(folder / file, np.asarray(data, np.float32))
    if "edges" in names:
        write_image(folder / EDGES, np.asarray(lf.gt("edges", *ref), bool).astype(np.uint8) * 255)
    if "material" not in names:
        return cfg
    material = np.asarray(lf.gt("material", *ref))
    write_image(folder / MATERIAL, material.astype(np.uint8))
    parser = configparser.ConfigParser(interpolation=None)
    parser.read_string(cfg)
    if parser.has_section(SECTION):
        parser.remove_section(SECTION)
    parser.add_section(SECTION)
    parser.set(SECTION, "material_classes", ",".join(lf.material_classes))
    out = io.StringIO()
    parser.write(out)
    return out.getvalue()


def read_extras(folder: Path, shape: tuple[int, int], raw: dict) -> dict:
    """The additions found in ``folder``: ``{"reference": {name: array}, "layers": {1: {...}}
    or {}, "material_classes": [...] or None}`` (``shape``: the views' (Y, X)).

    Raises:
        InputError: a file of the wrong size or kind, layer 1 without its disparity, or a
            material map without ``[lfsynth] material_classes`` (or with ids beyond them).
    """
    out: dict = {"reference": {}, "layers": {}, "material_classes": None}
    layer = {}
    for name, file in LAYER1.items():
        if (folder / file).is_file():
            layer[name] = _read(folder / file, shape, mask=name == "valid")
    if layer:
        if "disparity" not in layer or "depth" not in layer:
            raise InputError(folder / LAYER1["disparity"], "layer 1 needs both disparity and depth")
        layer.setdefault("valid", np.isfinite(layer["depth"]) & np.isfinite(layer["disparity"]))
        out["layers"] = {1: layer}
    if (folder / EDGES).is_file():
        out["reference"]["edges"] = _read(folder / EDGES, shape, mask=True)
    if (folder / MATERIAL).is_file():
        text = raw.get(SECTION, {}).get("material_classes")
        if not text:
            raise InputError(
                folder / MATERIAL, f"needs [{SECTION}] material_classes in parameters.cfg"
            )
        classes = [c.strip() for c in text.split(",")]
        material = _read(folder / MATERIAL, shape, mask=False)
        if int(material.max(initial=0)) >= len(classes):
            raise InputError(
                folder / MATERIAL,
                f"holds class {int(material.max())}, but [{SECTION}] material_classes names "
                f"{len(classes)}",
            )
        out["reference"]["material"] = material
        out["material_classes"] = classes
    return out


def _read(path: Path, shape: tuple[int, int], mask: bool) -> np.ndarray:
    """A PFM (float32) or an 8-bit PNG (bool with ``mask``, else uint8 ids) of ``shape``."""
    declared = pfm_header(path)[:2] if path.suffix == ".pfm" else image_header(path)[:2]
    if tuple(declared) != tuple(shape):
        raise InputError(path, f"is {size_text(*declared)}, expected {size_text(*shape)}")
    if path.suffix == ".pfm":
        data = read_pfm(path)
        if data.ndim != 2:
            raise InputError(path, "is a 3-channel PFM, expected 1 channel (Pf)")
        return data.astype(np.float32)
    image = read_image(path)
    if image.dtype != np.uint8:
        raise InputError(path, f"is a {image.dtype} image, expected 8 bits")
    return image[..., 0] > 0 if mask else image[..., 0]
