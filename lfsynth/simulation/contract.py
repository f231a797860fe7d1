"""The one contract of the simulators: a name, the files it writes, a ``simulate`` entry, and
``truth.json`` written one way.

Every simulator (gantry capture, Lytro-style raw, Raytrix-style raw, laser scanner) renders or
samples a scene and writes into a folder what a device would, with ``truth.json`` beside it:
what the ingest step should recover. :func:`write_truth` is the one writer of that file (UTF-8,
JSON indented by one space); each simulator module describes itself as a :class:`Simulator`
(``SIMULATOR``), and :mod:`lfsynth.simulation.registry` lists them by name.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass

#: The truth document's file name, in every simulator's output folder.
TRUTH_NAME = "truth.json"


def write_truth(out_dir: str, truth: dict) -> str:
    """Write ``truth`` as ``out_dir/truth.json`` (UTF-8, JSON indented by one space); returns
    the path. The one writer of every simulator's truth document."""
    path = os.path.join(out_dir, TRUTH_NAME)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(truth, fh, indent=1)
    return path


@dataclass(frozen=True)
class Simulator:
    """A simulator behind the common contract.

    Attributes:
        name: what the CLI and the registry call it (``gantry``, ``lytro``, ``raytrix``,
            ``scanner``).
        description: one line saying what it simulates.
        writes: the files it writes into its output folder (patterns where they vary, e.g.
            ``raw.lfp|raw.lfr|raw.png``); always ``truth.json`` among them.
        entry: the module's public function, called as ``entry(scene, out_dir, **options)``
            (the scanner's takes ``lf_path`` as an option); returns the truth document.
    """

    name: str
    description: str
    writes: tuple[str, ...]
    entry: Callable[..., dict]

    def simulate(self, scene, out_dir: str, **options) -> dict:
        """Simulate ``scene`` into ``out_dir`` (options: the entry's keywords); returns the
        truth document, also written as ``out_dir/truth.json``."""
        return self.entry(scene, out_dir, **options)
