"""Module names of lfsynth 0.1 that moved in the layered layout, kept as deprecated aliases.

``import lfsynth.raycast`` still works for one release: it warns (:class:`DeprecationWarning`)
and returns the very module now at :mod:`lfsynth.core.raycast`, so both names share one module
object and its state. A name below a moved package (``lfsynth.render.mitsuba``) maps through
its package. The layers are described in docs/layers.md.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: Old dotted module name -> its name in the layered layout.
RENAMED = {
    "lfsynth.camera": "lfsynth.core.camera",
    "lfsynth.capture.simulate": "lfsynth.simulation.gantry",
    "lfsynth.capture.simulate_lytro": "lfsynth.simulation.lytro",
    "lfsynth.capture.simulate_raytrix": "lfsynth.simulation.raytrix",
    "lfsynth.color": "lfsynth.core.color",
    "lfsynth.dataset": "lfsynth.synthesis.dataset",
    "lfsynth.errors": "lfsynth.core.errors",
    "lfsynth.groundtruth.evaluate": "lfsynth.analysis.accuracy",
    "lfsynth.groundtruth.noise": "lfsynth.groundtruth.scan_noise",
    "lfsynth.groundtruth.render": "lfsynth.groundtruth.scan_truth",
    "lfsynth.groundtruth.simulate": "lfsynth.simulation.scanner",
    "lfsynth.h5write": "lfsynth.core.h5write",
    "lfsynth.hdf5": "lfsynth.core.hdf5",
    "lfsynth.interop.images": "lfsynth.core.images",
    "lfsynth.interop.pfm": "lfsynth.core.pfm",
    "lfsynth.job": "lfsynth.core.job",
    "lfsynth.jsontext": "lfsynth.core.jsontext",
    "lfsynth.lightfield": "lfsynth.core.lightfield",
    "lfsynth.limits": "lfsynth.core.limits",
    "lfsynth.outputs": "lfsynth.core.outputs",
    "lfsynth.paths": "lfsynth.core.paths",
    "lfsynth.preview": "lfsynth.core.preview",
    "lfsynth.quiet": "lfsynth.core.quiet",
    "lfsynth.raycast": "lfsynth.core.raycast",
    "lfsynth.region_masks": "lfsynth.synthesis.scene_regions",
    "lfsynth.regions": "lfsynth.core.regions",
    "lfsynth.render": "lfsynth.synthesis.render",
    "lfsynth.render.job": "lfsynth.synthesis.render.pipeline",
    "lfsynth.render.noise": "lfsynth.synthesis.render.mc_noise",
    "lfsynth.scene": "lfsynth.synthesis.scene",
    "lfsynth.scene.mesh": "lfsynth.core.mesh",
    "lfsynth.schema": "lfsynth.core.schema",
    "lfsynth.signals": "lfsynth.core.signals",
    "lfsynth.specular": "lfsynth.core.specular",
    "lfsynth.testpattern": "lfsynth.simulation.testpattern",
    "lfsynth.validate": "lfsynth.core.validate",
    "lfsynth.writer": "lfsynth.core.writer",
}


def new_name(name: str) -> str | None:
    """The current name of module ``name`` when it, or a package above it, moved; else None."""
    parts = name.split(".")
    for k in range(len(parts), 1, -1):
        new = RENAMED.get(".".join(parts[:k]))
        if new is not None:
            return ".".join([new, *parts[k:]])
    return None


def moved_child(package: str, name: str):
    """The module that ``from <old package> import <name>`` meant, for ``package`` the new name
    of an old package whose child moved elsewhere (``from lfsynth.render import job``: the
    pipeline); AttributeError otherwise. New packages call it from their ``__getattr__``."""
    for old, new in RENAMED.items():
        if new == package and f"{old}.{name}" in RENAMED:
            target = RENAMED[f"{old}.{name}"]
            warnings.warn(
                f"{old}.{name} is now {target}; the old name goes in the next release",
                DeprecationWarning,
                stacklevel=3,
            )
            return importlib.import_module(target)
    raise AttributeError(f"module {package!r} has no attribute {name!r}")


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old module name and loads it as the module under its new name."""

    def find_spec(self, fullname, path=None, target=None):
        new = new_name(fullname)
        if new is None:
            return None
        return importlib.util.spec_from_loader(fullname, self, is_package=False)

    def create_module(self, spec):
        new = new_name(spec.name)
        warnings.warn(
            f"{spec.name} is now {new}; the old name goes in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(new)

    def exec_module(self, module):
        """The module is already executed under its new name."""


def install() -> None:
    """Put the alias finder first on :data:`sys.meta_path` (once)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())


install()
