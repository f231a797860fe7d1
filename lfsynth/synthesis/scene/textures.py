"""Textures: linear-RGB images generated with numpy (seeded) or loaded from image files.

A :class:`Texture` holds float32 [Y, X, 3] linear reflectance (or transmittance) in [0, 1].
Row 0 is the top of the image, i.e. texture coordinate ``v = 1``; ``u`` runs left to right.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field

import numpy as np

from lfsynth.core.color import linear_from_srgb
from lfsynth.core.errors import InputError

RGB = tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class Texture:
    """A texture image. ``data``: float32 [Y, X, 3] linear in [0, 1]; ``params`` describe how it was
    made."""

    data: np.ndarray
    params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        data = np.ascontiguousarray(self.data, dtype=np.float32)
        if data.ndim == 2:
            data = np.repeat(data[..., None], 3, axis=-1)
        if data.ndim != 3 or data.shape[2] != 3 or min(data.shape[:2]) < 1:
            raise ValueError(f"texture data must be [Y, X, 3], got shape {data.shape}")
        if not np.all(np.isfinite(data)) or data.min() < 0:
            raise ValueError("texture values must be finite and >= 0")
        object.__setattr__(self, "data", data)

    @property
    def max(self) -> float:
        return float(self.data.max())

    def describe(self) -> dict:
        """JSON description: how it was made, its resolution and a digest of its pixels."""
        return {
            **self.params,
            "resolution": list(self.data.shape[:2]),
            "sha1": hashlib.sha1(self.data.tobytes()).hexdigest()[:16],
        }


def _mix(t: np.ndarray, colors) -> np.ndarray:
    """float32 [Y, X, 3]: ``t`` in [0, 1] blends from ``colors[0]`` to ``colors[1]``."""
    a, b = (np.asarray(c, dtype=np.float32) for c in colors)
    return (a + (b - a) * t[..., None].astype(np.float32)).astype(np.float32)


def noise_field(
    shape: tuple[int, int], cells: float = 8.0, octaves: int = 4, seed: int = 0
) -> np.ndarray:
    """float32 [Y, X] band-limited value noise in [0, 1]: ``cells`` features across, ``octaves`` of
    detail."""
    import cv2

    rng = np.random.default_rng(seed)
    out = np.zeros(shape, np.float32)
    for octave in range(int(octaves)):
        n = int(np.ceil(cells * 2**octave)) + 3
        grid = rng.random((n, n), dtype=np.float32)
        out += 0.5**octave * cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    lo, hi = out.min(), out.max()
    return (out - lo) / max(hi - lo, 1e-12)


def noise(
    resolution: int = 512,
    cells: float = 8.0,
    octaves: int = 4,
    seed: int = 0,
    colorful: bool = True,
    colors=((0.05, 0.05, 0.05), (0.8, 0.8, 0.8)),
) -> Texture:
    """Multi-octave value noise; ``colorful`` draws each channel independently, else blends
    ``colors``."""
    shape = (int(resolution), int(resolution))
    if colorful:
        data = (
            np.stack([noise_field(shape, cells, octaves, seed * 3 + c) for c in range(3)], -1) * 0.8
            + 0.02
        )
    else:
        data = _mix(noise_field(shape, cells, octaves, seed), colors)
    return Texture(
        data,
        {"kind": "noise", "cells": cells, "octaves": octaves, "seed": seed, "colorful": colorful},
    )


def checker(
    resolution: int = 512, squares: int = 8, colors=((0.05, 0.05, 0.05), (0.8, 0.8, 0.8))
) -> Texture:
    """A ``squares`` × ``squares`` checkerboard."""
    i = np.arange(int(resolution)) * squares // int(resolution)
    t = ((i[:, None] + i[None, :]) % 2).astype(np.float32)
    return Texture(
        _mix(t, colors),
        {"kind": "checker", "squares": squares, "colors": [list(c) for c in colors]},
    )


def stripes(
    resolution: int = 512,
    count: int = 16,
    angle_deg: float = 0.0,
    colors=((0.05, 0.05, 0.05), (0.8, 0.8, 0.8)),
) -> Texture:
    """``count`` stripe pairs across the texture at ``angle_deg`` (0 = vertical stripes)."""
    y, x = np.mgrid[0 : int(resolution), 0 : int(resolution)] / float(resolution)
    a = np.radians(angle_deg)
    t = (np.floor((x * np.cos(a) + y * np.sin(a)) * count * 2) % 2).astype(np.float32)
    return Texture(_mix(t, colors), {"kind": "stripes", "count": count, "angle_deg": angle_deg})


def dots(
    resolution: int = 512,
    count: int = 200,
    radius: float = 0.015,
    seed: int = 0,
    background=(0.75, 0.75, 0.7),
) -> Texture:
    """``count`` random discs of random colour and radius about ``radius`` (fraction of the
    side)."""
    import cv2

    rng = np.random.default_rng(seed)
    n = int(resolution)
    image = np.empty((n, n, 3), np.float32)
    image[:] = background
    for _ in range(int(count)):
        centre = tuple(int(c) for c in rng.integers(0, n, 2))
        r = max(1, int(n * radius * rng.uniform(0.5, 1.5)))
        cv2.circle(
            image,
            centre,
            r,
            tuple(float(c) for c in rng.uniform(0.02, 0.9, 3)),
            -1,
            lineType=cv2.LINE_AA,
        )
    return Texture(image, {"kind": "dots", "count": count, "radius": radius, "seed": seed})


def print_like(resolution: int = 512, seed: int = 0, lines: int = 24) -> Texture:
    """A printed page: lines of random text in a Hershey font, dark ink on off-white paper."""
    import cv2

    rng = np.random.default_rng(seed)
    n = int(resolution)
    image = np.full((n, n, 3), 0.8, np.float32)
    image *= (1.0 - 0.05 * noise_field((n, n), 6, 2, seed))[..., None]
    letters = np.array(list("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789      "))
    scale = n / (lines * 30.0)
    for row in range(int(lines)):
        text = "".join(rng.choice(letters, 60))
        y = int((row + 0.8) * n / lines)
        cv2.putText(
            image,
            text,
            (int(0.02 * n), y),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            (0.02, 0.02, 0.03),
            max(1, int(2 * scale)),
            cv2.LINE_AA,
        )
    return Texture(image, {"kind": "print", "seed": seed, "lines": lines})


def image_file(path: str | os.PathLike, srgb: bool = True) -> Texture:
    """A texture read from an image file (PNG, JPEG, EXR …); 8/16-bit images are sRGB-decoded when
    ``srgb``."""
    import cv2

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "texture image not found")
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH)
    if image is None:
        raise InputError(path, "not a readable image")
    if image.ndim == 3:
        image = cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2RGB)
    if image.dtype == np.uint8 or image.dtype == np.uint16:
        scaled = image.astype(np.float32) / np.iinfo(image.dtype).max
        data = linear_from_srgb(scaled) if srgb else scaled
    else:
        data = np.maximum(image.astype(np.float32), 0.0)
    return Texture(data, {"kind": "image", "path": path, "srgb": srgb})


#: Photographs bundled with scikit-image (no download) that are CC0 or public domain, as their
#: scikit-image docstrings state: name -> what it shows.
PHOTOS = {
    "brick": "a brick wall (CC0 Textures, CC0)",
    "grass": "grass (CC0)",
    "gravel": "gravel (CC0 Textures, CC0)",
    "coffee": "a cup of coffee (CC0, Rachel Michetti)",
    "chelsea": "a cat (CC0, Stefan van der Walt)",
    "astronaut": "astronaut Eileen Collins (NASA, public domain)",
    "rocket": "a Falcon 9 rocket (SpaceX, public domain)",
    "camera": "a photographer (CC0, Lav Varshney)",
    "coins": "Greek coins (Brooklyn Museum, no known copyright)",
    "text": "printed text on a corner (public domain)",
}


def photo(name: str, resolution: int = 512) -> Texture:
    """A photograph bundled with scikit-image (:data:`PHOTOS`) as a linear texture: the central
    square, resized to ``resolution`` px (area filter), sRGB-decoded; grey ones as grey RGB."""
    import cv2
    import skimage.data

    if name not in PHOTOS:
        raise ValueError(f"no photo {name!r}; known: {', '.join(PHOTOS)}")
    image = np.asarray(getattr(skimage.data, name)())
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=-1)
    image = image[..., :3]
    side = min(image.shape[:2])
    top, left = (image.shape[0] - side) // 2, (image.shape[1] - side) // 2
    square = np.ascontiguousarray(image[top : top + side, left : left + side])
    resized = cv2.resize(
        square,
        (int(resolution), int(resolution)),
        interpolation=cv2.INTER_AREA if resolution < side else cv2.INTER_LINEAR,
    )
    return Texture(
        linear_from_srgb(resized), {"kind": "photo", "name": name, "resolution_px": int(resolution)}
    )
