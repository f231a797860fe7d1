"""The dense source light field the plenoptic simulators sample: its depth range, its render and
its views read back.

Both plenoptic simulators (:mod:`~lfsynth.simulation.lytro`, :mod:`~lfsynth.simulation.raytrix`)
fit the source camera's baseline to the scene's depth range (ray-cast centre view), render the
light field with GT into ``source.h5`` (linear float32 views beside the sRGB ones) and read the
linear views back as float64.
"""

from __future__ import annotations

import os

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.core.lightfield import LightField
from lfsynth.core.raycast import RayCaster
from lfsynth.synthesis.render.pipeline import RenderSettings, render_lightfield

#: The source light field's file name in a plenoptic simulator's output folder.
SOURCE_NAME = "source.h5"


def depth_range(scene, camera: CameraGrid) -> tuple[float, float]:
    """The 1st and 99th percentile (m) of the depth the centre view of ``camera`` sees of
    ``scene`` (ray-cast, one layer, no edges): the near and far depths a baseline is fitted to."""
    depth = RayCaster.from_scene(scene).view(
        camera.replace(grid=(1, 1)), 0, 0, second_layer=False, edges=False
    )["depth"]
    z_near, z_far = np.nanpercentile(depth, [1, 99])
    return float(z_near), float(z_far)


def render_source(
    scene, out_dir: str, camera: CameraGrid, spp: int, seed: int, on_view=None
) -> str:
    """Render ``scene`` through ``camera`` into ``out_dir/source.h5`` (with GT and linear
    float32 views; an existing file is replaced); returns its path."""
    source = os.path.join(out_dir, SOURCE_NAME)
    render_lightfield(
        scene,
        source,
        RenderSettings(spp=spp, seed=seed, linear="float32"),
        camera,
        overwrite=True,
        on_view=on_view,
    )
    return source


def linear_views(lf: LightField, views: int) -> np.ndarray:
    """float64 [views, views, Y, X, 3] linear views of an open source light field."""
    return np.stack([[lf.view_linear(v, h) for h in range(views)] for v in range(views)]).astype(
        np.float64
    )
