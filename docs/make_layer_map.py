"""Draw docs/layers.png: lfsynth's layers and the imports allowed between them (docs/layers.md).

Run: .venv/bin/python docs/make_layer_map.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

#: (label, packages, x, y, width): boxes in data units of a 12 x 8 canvas.
BOXES = {
    "cli": (
        "CLI",
        "lfsynth.cli\nlfsynth render, capture, groundtruth, evaluate ...",
        0.5,
        7.0,
        11.0,
    ),
    "simulation": (
        "simulation",
        "lfsynth.simulation\ngantry, Lytro, Raytrix, scanner,\ntest pattern",
        0.5,
        5.2,
        5.2,
    ),
    "analysis": (
        "analysis",
        "lfsynth.analysis\nestimators, metrics, benchmark protocol,\naccuracy, reports, harness",
        6.3,
        5.2,
        5.2,
    ),
    "synthesis": (
        "synthesis",
        "lfsynth.synthesis + lfsynth.scenes\nscene model, renderers, region masks,\n"
        "datasets, the scene library",
        0.5,
        3.2,
        5.2,
    ),
    "ingest": (
        "ingest",
        "lfsynth.interop, lfsynth.capture, lfsynth.groundtruth\nformats, capture decoders,\n"
        "scan registration",
        6.3,
        3.2,
        5.2,
    ),
    "core": (
        "core",
        "lfsynth.core\nfile format, camera, bounds, outputs, errors, codecs,\n"
        "regions, meshes, ray caster",
        0.5,
        0.8,
        11.0,
    ),
}
HEIGHT = 1.5
#: Allowed imports (importer, imported) drawn as arrows.
ARROWS = [
    ("cli", "simulation"),
    ("cli", "analysis"),
    ("simulation", "synthesis"),
    ("simulation", "ingest"),
    ("analysis", "ingest"),
    ("synthesis", "ingest"),
    ("synthesis", "core"),
    ("ingest", "core"),
]
COLOURS = {
    "cli": "#d9d9d9",
    "simulation": "#f4cccc",
    "analysis": "#fce5cd",
    "synthesis": "#d9ead3",
    "ingest": "#cfe2f3",
    "core": "#ead1dc",
}


def _anchor(name: str, top: bool) -> tuple[float, float]:
    _, _, x, y, w = BOXES[name]
    return x + w / 2, y + (HEIGHT if top else 0.0)


def main(out: Path | None = None) -> None:
    out = out or Path(__file__).with_name("layers.png")
    fig, ax = plt.subplots(figsize=(10, 6.8))
    ax.set_xlim(0, 12)
    ax.set_ylim(0.4, 8.7)
    ax.axis("off")
    for name, (title, text, x, y, w) in BOXES.items():
        ax.add_patch(
            FancyBboxPatch(
                (x, y), w, HEIGHT, boxstyle="round,pad=0.05", fc=COLOURS[name], ec="#444"
            )
        )
        ax.text(x + 0.15, y + HEIGHT - 0.2, title, fontsize=12, weight="bold", va="top")
        ax.text(x + w / 2, y + 0.42 * HEIGHT, text, fontsize=8.5, ha="center", va="center")
    for importer, imported in ARROWS:
        a, b = _anchor(importer, top=False), _anchor(imported, top=True)
        if BOXES[importer][3] == BOXES[imported][3]:  # same row: side to side
            (_, _, xa, ya, wa), (_, _, xb, _, _) = BOXES[importer], BOXES[imported]
            a, b = (xa + wa + 0.05, ya + HEIGHT / 2), (xb - 0.05, ya + HEIGHT / 2)
        ax.add_patch(
            FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=14, color="#333", lw=1.2)
        )
    ax.set_title(
        "lfsynth's layers: an arrow is an allowed import (checked by tests/test_layers.py)",
        fontsize=11,
    )
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
