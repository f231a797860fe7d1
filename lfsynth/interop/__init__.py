"""The field's formats: HCI 2016 benchmark folders, HCI 2013 ``lf.h5``, Stanford archive folders,
plain folders of views and Lytro ESLF images (import only), PFM.

Each format module has ``import_<format>(src, out_path, ...)`` writing an lfsynth light field and
``export_<format>(lf, dst, ...)`` writing the format from an opened :class:`~lfsynth.LightField`,
registered by format name (:mod:`lfsynth.interop.formats`: :func:`importer`, :func:`exporter`).
:func:`detect_format` tells the format of a path.
"""

from lfsynth.interop.detect import (
    FORMATS,
    IMPORT_FORMATS,
    detect_format,
    export_lightfield,
    import_lightfield,
)
from lfsynth.interop.formats import (
    Format,
    exporter,
    exporter_names,
    importer,
    importer_names,
    register_exporter,
    register_importer,
)

__all__ = [
    "FORMATS",
    "IMPORT_FORMATS",
    "Format",
    "detect_format",
    "export_lightfield",
    "exporter",
    "exporter_names",
    "import_lightfield",
    "importer",
    "importer_names",
    "register_exporter",
    "register_importer",
]
