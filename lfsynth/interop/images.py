"""Image files through OpenCV, in RGB order: 8/16-bit PNG, TIFF, JPEG."""
from __future__ import annotations

import os

import cv2
import numpy as np

from ..errors import InputError


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image as stored: uint8 or uint16 [Y, X, C] with C = 1, 3 (RGB) or 4 (RGBA)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "no such file")
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(path, "not a readable image (PNG, TIFF or JPEG expected)")
    if image.ndim == 2:
        return image[..., None]
    if image.shape[2] == 3:
        return image[..., ::-1].copy()
    if image.shape[2] == 4:
        return image[..., [2, 1, 0, 3]].copy()
    raise InputError(path, f"unsupported channel count {image.shape[2]}")


def read_image_size(path: str | os.PathLike) -> tuple[int, int]:
    """``(Y, X)`` of an image file."""
    return read_image(path).shape[:2]


def to_uint8(image: np.ndarray, path: str | os.PathLike) -> np.ndarray:
    """uint8 from uint8 (as is) or uint16 (rounded from 0..65535), [Y, X, C]."""
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return np.round(image.astype(np.float32) * (255.0 / 65535.0)).astype(np.uint8)
    raise InputError(path, f"unsupported image dtype {image.dtype}")


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write uint8/uint16 [Y, X], [Y, X, 1], [Y, X, 3] (RGB) or [Y, X, 4] (RGBA)."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    elif image.ndim == 3 and image.shape[2] == 3:
        image = image[..., ::-1]
    elif image.ndim == 3 and image.shape[2] == 4:
        image = image[..., [2, 1, 0, 3]]
    if not cv2.imwrite(os.fspath(path), np.ascontiguousarray(image)):
        raise OSError(f"{path}: could not write image")
