"""Analytic test light fields: textured fronto-parallel rectangles, exact by construction.

Every pixel-centre ray of every view is intersected in closed form with a few planes of constant
depth, and the colour is a procedural texture of the hit point's world position, so views,
depth, disparity, normals, labels and edges are exact without any renderer. Used by ``lfsynth
demo`` before a renderer is installed and by tests that need a light field with known truth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.core.writer import LightFieldWriter


@dataclass(frozen=True)
class Plate:
    """A rectangle parallel to the image plane of the centre camera.

    Attributes:
        name: object name (its label is its 1-based position in the plate list).
        depth_m: planar depth in the centre camera's frame (m).
        extent_m: ``(x0, x1, y0, y1)`` in the centre camera's frame at that depth (m);
            ``None`` = infinite (a background).
        frequency: texture frequency in cycles per metre.
        tint: RGB multiplier in 0..1.
    """

    name: str
    depth_m: float
    extent_m: tuple[float, float, float, float] | None
    frequency: float
    tint: tuple[float, float, float]


def default_plates(camera: CameraGrid) -> list[Plate]:
    """A background and two plates at disparities of about -0.8 (never beyond 60% of the way to
    infinity), +0.4 and +1.0 px around the focus plane."""
    zf = camera.focus_distance_m if np.isfinite(camera.focus_distance_m) else 2.0
    f, b = camera.focal_length_px, camera.baseline_m[0]
    z_for = lambda d: 1.0 / (d / (f * b) + 1.0 / zf) if b > 0 else zf  # noqa: E731
    d_infinity = -f * b / zf
    z_back, z_mid, z_front = z_for(max(-0.8, 0.6 * d_infinity)), z_for(0.4), z_for(1.0)
    half = lambda z: 0.5 * z * camera.width / f  # noqa: E731  half image width at depth z
    return [
        Plate("background", z_back, None, 6.0 / half(z_back), (0.55, 0.75, 0.95)),
        Plate(
            "board",
            z_mid,
            (-0.55 * half(z_mid), 0.15 * half(z_mid), -0.5 * half(z_mid), 0.45 * half(z_mid)),
            9.0 / half(z_mid),
            (0.95, 0.7, 0.4),
        ),
        Plate(
            "bar",
            z_front,
            (0.05 * half(z_front), 0.3 * half(z_front), -0.8 * half(z_front), 0.8 * half(z_front)),
            14.0 / half(z_front),
            (0.5, 0.95, 0.5),
        ),
    ]


def texture(x: np.ndarray, y: np.ndarray, frequency: float) -> np.ndarray:
    """Procedural grey texture in 0..1 of world coordinates (m): crossed sinusoids and a checker."""
    u, v = x * frequency, y * frequency
    waves = (
        0.5
        + 0.25 * np.sin(2 * np.pi * u) * np.cos(2 * np.pi * 0.7 * v)
        + 0.15 * np.sin(2 * np.pi * 2.3 * (u + v))
    )
    checker = ((np.floor(u * 0.5) + np.floor(v * 0.5)) % 2) * 0.2
    return np.clip(waves * 0.8 + checker, 0.0, 1.0)


def render_view(
    camera: CameraGrid, plates: Sequence[Plate], v: int, h: int, subsamples: int = 3
) -> dict[str, np.ndarray]:
    """One view: image uint8 [Y, X, 3] and GT depth, normals, labels, edges [Y, X(, 3)].

    ``edges`` marks pixels whose ``subsamples``×``subsamples`` sub-pixel rays hit different plates.
    """
    # the plates are fronto-parallel in the centre camera's frame, which every view shares: work
    # there
    o = camera.center_from_camera(v, h)[:3, 3]
    k = camera.K(v, h)
    ys, xs = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)

    def rays(dx: float, dy: float) -> np.ndarray:
        return np.stack(
            [(xs + dx - k[0, 2]) / k[0, 0], (ys + dy - k[1, 2]) / k[1, 1], np.ones_like(xs)],
            axis=-1,
        )

    d = rays(0.0, 0.0)
    label, depth = _nearest_hit(plates, o, d)
    hit = label > 0
    image = np.zeros((*camera.resolution, 3))
    for i, plate in enumerate(plates, 1):
        mask = label == i
        t = plate.depth_m - o[2]
        x, y = o[0] + t * d[mask][:, 0], o[1] + t * d[mask][:, 1]
        image[mask] = texture(x, y, plate.frequency)[:, None] * np.asarray(plate.tint)
    srgb = np.round(255 * np.clip(image, 0, 1) ** (1 / 2.2)).astype(np.uint8)
    normals = np.full((*camera.resolution, 3), np.nan, dtype=np.float32)
    normals[hit] = (0.0, 0.0, -1.0)  # facing the camera, camera frame (z forward)
    edges = np.zeros(camera.resolution, dtype=bool)
    offsets = (np.arange(subsamples) + 0.5) / subsamples - 0.5
    for dy in offsets:
        for dx in offsets:
            edges |= _nearest_hit(plates, o, rays(dx, dy))[0] != label
    return {
        "image": srgb,
        "depth": depth.astype(np.float32),
        "normals": normals,
        "labels": label.astype(np.uint16),
        "edges": edges,
    }


def _nearest_hit(
    plates: Sequence[Plate], origin: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Label (0 = miss) and planar depth (NaN = miss) of the nearest plate along each ray."""
    label = np.zeros(dirs.shape[:-1], dtype=np.int64)
    depth = np.full(dirs.shape[:-1], np.inf)
    for i, plate in enumerate(plates, 1):
        t = (plate.depth_m - origin[2]) / dirs[..., 2]
        x, y = origin[0] + t * dirs[..., 0], origin[1] + t * dirs[..., 1]
        inside = t > 0
        if plate.extent_m is not None:
            x0, x1, y0, y1 = plate.extent_m
            inside &= (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
        closer = inside & (plate.depth_m < depth)
        label[closer], depth[closer] = i, plate.depth_m
    depth[label == 0] = np.nan
    return label, depth


def write_test_pattern(
    path: str,
    camera: CameraGrid,
    plates: Sequence[Plate] | None = None,
    overwrite: bool = False,
    on_view: Callable[[int, int], None] | None = None,
) -> str:
    """Write the analytic light field of ``plates`` (default :func:`default_plates`) to ``path``.

    Resumable like every lfsynth write; ``on_view(v, h)`` is called after each view is written.
    """
    plates = list(plates or default_plates(camera))
    meta = {
        "scene": {
            "generator": "lfsynth.testpattern",  # as written since 0.1: files keep it
            "plates": [p.__dict__ for p in plates],
        },
        "render": {"renderer": "analytic", "samples_per_pixel": 1},
        "provenance": {"tool": "lfsynth.testpattern.write_test_pattern"},  # as since 0.1
    }
    with LightFieldWriter(
        path,
        camera,
        gt=("depth", "normals", "labels", "edges"),
        source="testpattern",
        scene="plates",
        category="test",
        meta=meta,
        label_names={i: p.name for i, p in enumerate(plates, 1)},
        overwrite=overwrite,
    ) as writer:
        for v, h in writer.pending():
            view = render_view(camera, plates, v, h)
            writer.write_view(v, h, view.pop("image"), **view)
            if on_view:
                on_view(v, h)
    return path
