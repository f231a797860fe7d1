"""Draw docs/layer1.png: what layer 1 means, measured in renders. A chrome ball reflecting a
textured wall behind the camera, and a glass ball refracting a wall behind it, each rendered
by Mitsuba as 9 views along the centre row. Per optic: the centre view, the EPI of the centre
row with the ground truth's layer-1 slopes drawn over it (the lines must follow the reflected or
refracted texture), and the layer-1 disparity map.

Run: ``.venv/bin/python docs/make_layer1_figure.py [--size 192] [--spp 32]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lfsynth import CameraGrid  # noqa: E402
from lfsynth.core.color import srgb_from_linear  # noqa: E402
from lfsynth.core.raycast import RayCaster  # noqa: E402
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer  # noqa: E402
from lfsynth.synthesis.scene import Scene, lights, materials, shapes, textures, transform  # noqa: E402

DOCS = Path(__file__).resolve().parent
FLIP = (180.0, 0.0, 0.0)  # a rectangle turned to face the camera


def optic_scene(kind: str, camera: CameraGrid) -> Scene:
    """A mirror ball and a wall behind the camera, or a glass ball and a wall behind it."""
    scene = Scene(kind, camera=camera)
    texture = textures.stripes(
        1024, 90 if kind == "mirror" else 10
    )  # vertical stripes: clean EPI lines
    if kind == "mirror":
        scene.add(
            "optic",
            shapes.sphere(0.35, (128, 256)),
            materials.Mirror(1.0),
            transform(translate=(0.0, 0.0, 2.6)),
        )
        scene.add(
            "wall",
            shapes.rectangle(30.0, 30.0),
            materials.Diffuse(texture),
            transform(translate=(0.0, 0.0, -1.5)),
        )
    else:
        scene.add(
            "optic",
            shapes.sphere(0.4, (128, 256)),
            materials.Glass(1.5),
            transform(translate=(0.0, 0.0, 2.4)),
        )
        scene.add(
            "wall",
            shapes.rectangle(3.0, 3.0),
            materials.Diffuse(texture),
            transform(translate=(0.0, 0.0, 4.6), rotate_deg=FLIP),
        )
    scene.add_light(lights.ConstantEnvironment((1.0, 1.0, 1.0)))
    return scene


def panels(axes, kind: str, size: int, spp: int) -> None:
    camera = CameraGrid(
        grid=(1, 9),
        resolution=(size, size),
        baseline_m=(0.03, 0.03),
        focal_length_mm=120,
        sensor_size_mm=36,
        focus_distance_m=3.0,
    )
    scene = optic_scene(kind, camera)
    renderer = MitsubaRenderer(scene, camera, spp=spp)
    views = np.stack(
        [srgb_from_linear(renderer.render_view(0, h, h)) for h in range(camera.H)]
    )  # [H, Y, X, 3]
    gt = RayCaster.from_scene(scene).view(camera, 0, camera.H // 2)
    layer1 = np.where(gt["layer1_valid"], gt["layer1_disparity"], np.nan)
    row = size // 2 + size // 16  # a row a little below the optic's centre
    centre = camera.H // 2
    axes[0].imshow(views[centre])
    axes[0].axhline(row, color="red", lw=0.8)
    axes[0].set_title(f"{kind}: centre view, EPI row in red")
    stretch = 6
    epi = np.repeat(
        views[:, row], stretch, axis=0
    )  # [H·stretch, X, 3]: view h on rows h·stretch ...
    axes[1].imshow(epi, aspect="auto", extent=(-0.5, size - 0.5, camera.H - 0.5, -0.5))
    inside = np.flatnonzero(np.isfinite(layer1[row]))
    lo, hi = (inside.min(), inside.max()) if inside.size else (0, size - 1)
    for x in np.linspace(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), 9).astype(int):
        d = layer1[row, x]
        if np.isfinite(d):
            hs = np.array([-0.5, camera.H - 0.5])
            axes[1].plot(x - d * (hs - centre), hs, color="red", lw=0.9)  # x_h = x_c - d (h - h_c)
    axes[1].set_xlim(lo - 4, hi + 4)
    axes[1].set_title("EPI (views top to bottom), GT layer-1 slopes")
    axes[1].set_ylabel("view h")
    shown = axes[2].imshow(layer1, cmap="viridis")
    axes[2].set_title("GT layer-1 disparity [px]")
    plt.colorbar(shown, ax=axes[2], fraction=0.046)
    for ax in (axes[0], axes[2]):
        ax.set_axis_off()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=192)
    parser.add_argument("--spp", type=int, default=32)
    args = parser.parse_args()
    fig, axes = plt.subplots(2, 3, figsize=(13, 8), dpi=100)
    for ax_row, kind in zip(axes, ("mirror", "glass")):
        panels(ax_row, kind, args.size, args.spp)
    fig.tight_layout()
    out = DOCS / "layer1.png"
    fig.savefig(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
