"""Draw docs/scenes/<name>.png (centre view, GT disparity and, where mirrors or glass are seen,
GT layer-1 disparity) for every bundled scene and write docs/scenes.md. The views are rendered
the way ``lfsynth render --spp N --denoise`` renders them (two measured halves, denoised). Run:
``.venv/bin/python docs/make_scene_previews.py [--size 256] [--spp 64]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lfsynth.core.color import srgb_from_linear  # noqa: E402
from lfsynth.core.raycast import RayCaster  # noqa: E402
from lfsynth.synthesis.render import RenderSettings  # noqa: E402
from lfsynth.synthesis.render.pipeline import make_renderer, render_views, undenoised_pixels  # noqa: E402
from lfsynth.synthesis.scene.scripts import build_scene, list_scenes, load_module, scene_path  # noqa: E402

DOCS = Path(__file__).resolve().parent


def preview(name: str, size: int, spp: int) -> tuple[Path, dict]:
    scene = build_scene(name)
    centre = scene.camera.replace(
        resolution=(size, size), grid=(1, 1)
    )  # the centre view of an odd grid has no sensor shift
    caster = RayCaster.from_scene(scene)
    settings = RenderSettings(spp=spp, denoise=True)
    with make_renderer(scene, centre, settings) as renderer:
        (view,) = render_views(
            renderer, settings, [(0, 0)], 0, undenoised_pixels(settings, caster, centre, [(0, 0)])
        )
    image = srgb_from_linear(scene.add_sensor_noise(view.linear, 0))
    gt = caster.view(centre, 0, 0)
    disparity = scene.camera.disparity_from_depth(gt["depth"])  # at the scene's own resolution
    layer1 = np.where(
        gt["layer1_valid"], scene.camera.disparity_from_depth(gt["layer1_depth"]), np.nan
    )
    has_layer1 = bool(np.isfinite(layer1).any())
    fig, axes = plt.subplots(
        1, 3 if has_layer1 else 2, figsize=(12 if has_layer1 else 8, 3.6), dpi=100
    )
    axes[0].imshow(image)
    axes[0].set_title(
        f"centre view\n{view.spp} spp denoised, noise p99 {view.noise.p99:.1f} DN", fontsize=10
    )
    shown = axes[1].imshow(disparity, cmap="viridis")
    axes[1].set_title(f"GT disparity [px] at {scene.camera.width}²")
    fig.colorbar(shown, ax=axes[1], fraction=0.046)
    if has_layer1:  # the EPI slope of what mirrors and glass show; white = no layer 1
        shown = axes[2].imshow(layer1, cmap="viridis")
        axes[2].set_title(f"GT layer-1 disparity [px] at {scene.camera.width}²")
        fig.colorbar(shown, ax=axes[2], fraction=0.046)
    for ax in axes:
        ax.set_axis_off()
    fig.suptitle(name)
    fig.tight_layout()
    out = DOCS / "scenes" / f"{name}.png"
    fig.savefig(out)
    plt.close(fig)
    facts = {
        "category": scene.category,
        "doc": (load_module(scene_path(name)).__doc__ or "").strip(),
        "objects": len(scene.objects),
        "disparity": (float(np.nanmin(disparity)), float(np.nanmax(disparity))),
        "layer1": has_layer1,
    }
    return out, facts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--spp", type=int, default=64)
    args = parser.parse_args()
    lines = [
        "# The bundled scenes",
        "",
        "Every scene is a script in `scenes/` (`lfsynth scenes list`, `lfsynth scenes show NAME`);",
        "render one with `lfsynth render NAME -o NAME.h5`. Defaults: 9×9 views of 512², ground "
        "truth",
        "from the ray caster (depth, disparity, normals, labels, material, edges, layer 1 where a",
        "mirror or glass is hit). Disparity ranges are of the centre view at 512².",
        f"Pictures made by `docs/make_scene_previews.py` ({args.spp} spp, denoised, at "
        f"{args.size}²).",
        "",
    ]
    for name in list_scenes():
        path, facts = preview(name, args.size, args.spp)
        lo, hi = facts["disparity"]
        paragraphs = facts["doc"].split("\n\n")
        lines += [
            f"## {name}",
            "",
            f"*{facts['category']}* · {facts['objects']} objects · disparity {lo:.2f} … {hi:.2f} "
            f"px · layer 1: {'yes' if facts['layer1'] else 'no'}",
            "",
            " ".join(paragraphs[0].split()),
            "",
            " ".join(" ".join(paragraphs[1:]).split()),
            "",
            f"![{name}](scenes/{path.name})",
            "",
        ]
        print(f"wrote {path}")
    (DOCS / "scenes.md").write_text("\n".join(lines))
    print(f"wrote {DOCS / 'scenes.md'}")


if __name__ == "__main__":
    main()
