"""Storing a decoded capture: the views of a light field and the decoder's own datasets."""

from __future__ import annotations

import os

import numpy as np

from lfsynth.core.color import srgb_from_linear
from lfsynth.core.job import LightFieldJob


def store_views(
    job: LightFieldJob,
    camera,
    source: str,
    raw_path: str,
    views: np.ndarray,
    extras: dict[str, np.ndarray],
) -> str:
    """Write ``views`` float32 [V, H, Y, X, C] (linear; C = 1 is repeated to RGB) of the job's
    light field as sRGB uint8 plus linear float16, then ``extras`` (name -> array) under their
    names; the scene is named after ``raw_path``. Views already written (a resumed job) are
    skipped. Returns the light field's path."""
    with job.writer(
        camera,
        source=source,
        scene=os.path.splitext(os.path.basename(raw_path))[0],
        category="capture",
        channels=3,
        linear_dtype=np.float16,
    ) as writer:
        for v, h in writer.pending():
            view = views[v, h]
            view = np.repeat(view, 3, axis=2) if view.shape[-1] == 1 else view
            writer.write_view(v, h, srgb_from_linear(view), linear=view)
        for name, values in extras.items():
            writer.write_extra(name, values)
    return job.out
