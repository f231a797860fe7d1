"""Which format a path holds, and dispatch of import/export by format name."""

from __future__ import annotations

import os
from pathlib import Path

import h5py

from lfsynth.core.errors import InputError
from lfsynth.core.hdf5 import file_errors, open_h5
from lfsynth.core.lightfield import LightField
from lfsynth.interop import folder, formats, hci2013, hci2016, stanford
from lfsynth.interop.formats import Format

for _name, _import in (
    (Format.HCI2016, hci2016.import_hci2016),
    (Format.HCI2013, hci2013.import_hci2013),
    (Format.STANFORD, stanford.import_stanford),
    (Format.FOLDER, folder.import_folder),
    (Format.ESLF, folder.import_eslf),
):
    formats.register_importer(_name)(_import)
for _name, _export in (
    (Format.HCI2016, hci2016.export_hci2016),
    (Format.HCI2013, hci2013.export_hci2013),
    (Format.STANFORD, stanford.export_stanford),
):
    formats.register_exporter(_name)(_export)
del _name, _import, _export

#: Formats that ``lfsynth export`` writes.
FORMATS = formats.exporter_names()
#: Formats that ``lfsynth import`` reads: those, plain folders of views and Lytro ESLF images.
IMPORT_FORMATS = formats.importer_names()


def detect_format(path: str | os.PathLike) -> str:
    """``"hci2016"``, ``"hci2013"``, ``"stanford"`` or ``"folder"`` (views named in one of
    :data:`lfsynth.interop.folder.LAYOUTS`) for a path in one of those formats. (An ESLF image is
    a plain PNG: name it with ``--format eslf``.)

    Raises InputError when the path is none of them.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file or folder")
    if p.is_dir():
        if (p / hci2016.CFG_NAME).is_file():
            return Format.HCI2016.value
        if stanford.scan_folder(p):
            return Format.STANFORD.value
        if any(folder.scan(p, pattern) for _, pattern in folder.LAYOUTS):
            return Format.FOLDER.value
        raise InputError(
            p,
            "folder is neither an HCI 2016 scene (parameters.cfg), a Stanford archive folder "
            "(out_RR_CC_*.png) nor views named R_C.png or NNNN_RR_CC.png (name others with "
            "--format folder --pattern)",
        )
    if _is_hdf5(p):
        with open_h5(p) as f, file_errors(os.fspath(p)):
            if "LF" in f and "focalLength" in f.attrs:
                return Format.HCI2013.value
            if "lfsynth_format" in f.attrs:
                raise InputError(p, "is already an lfsynth light field")
        raise InputError(
            p, "HDF5 file is not an HCI 2013 lf.h5 (dataset LF and attribute focalLength expected)"
        )
    raise InputError(
        p,
        "not a light-field format lfsynth detects (HCI 2016 folder, HCI 2013 lf.h5, Stanford "
        "folder, folder of views; an ESLF image needs --format eslf)",
    )


def _is_hdf5(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(1024)
    except OSError as exc:
        raise InputError(path, f"cannot read the file ({exc.strerror})") from None
    return b"\x89HDF\r\n\x1a\n" in head[:8] or h5py.is_hdf5(path)


def import_lightfield(
    src: str | os.PathLike, out_path: str | os.PathLike, fmt: str | None = None, **options
) -> str:
    """Import ``src`` (format ``fmt`` or detected) into an lfsynth light field at ``out_path``."""
    return formats.importer(fmt or detect_format(src))(src, out_path, **options)


def export_lightfield(lf: LightField, fmt: str, dst: str | os.PathLike, **options) -> str:
    """Write the opened light field ``lf`` in format ``fmt`` at ``dst``."""
    return formats.exporter(fmt)(lf, dst, **options)
