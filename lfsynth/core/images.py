"""Image files through OpenCV, in RGB order: 8/16-bit PNG, TIFF, JPEG.

The size an image declares is read from its header first (PNG ``IHDR``, TIFF through tifffile,
other formats through Pillow) and checked against :data:`lfsynth.core.limits.MAX_PIXELS` before
anything is decoded, so a small file that declares a huge image is refused at once.
"""

from __future__ import annotations

import errno
import os
import struct

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.core.quiet import native_chatter

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TIFF_MAGICS = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")


def image_header(path: str | os.PathLike) -> tuple[int, int, int]:
    """``(Y, X, C)`` an image file declares, read from its header without decoding the pixels.

    Raises:
        InputError: missing file, or not a PNG/TIFF/JPEG (or other Pillow-readable) header.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(
            path,
            "is a folder, not an image"
            if os.path.isdir(path)
            else "no such file"
            if not os.path.lexists(path)
            else "is not a regular file",
        )
    try:
        with open(path, "rb") as fh:
            head = fh.read(33)
    except OSError as exc:
        raise InputError(path, f"cannot read the file ({exc.strerror})") from None
    if head.startswith(PNG_MAGIC):
        if len(head) < 33 or head[12:16] != b"IHDR":
            raise InputError(path, "truncated PNG header")
        width, height, depth, colour = struct.unpack(">IIBB", head[16:26])
        channels = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}.get(colour)
        if channels is None or depth not in (1, 2, 4, 8, 16):
            raise InputError(path, f"bad PNG header (colour type {colour}, bit depth {depth})")
        return height, width, channels
    if head[:4] in TIFF_MAGICS:
        return _tiff_header(path)
    return _pillow_header(path)


def _tiff_header(path: str) -> tuple[int, int, int]:
    import tifffile

    try:
        with native_chatter(), tifffile.TiffFile(path) as tif:
            page = tif.pages.first
            height, width = int(page.imagelength), int(page.imagewidth)
            channels = int(page.samplesperpixel)
    except Exception as exc:  # noqa: BLE001 - tifffile raises many kinds on a corrupt header
        raise InputError(
            path,
            f"not a readable TIFF header ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})",
        ) from None
    return height, width, channels


def _pillow_header(path: str) -> tuple[int, int, int]:
    from PIL import Image, UnidentifiedImageError

    Image.MAX_IMAGE_PIXELS = None  # lfsynth checks the size itself, against limits.MAX_PIXELS
    try:
        with Image.open(path) as image:
            width, height = image.size
            channels = len(image.getbands())
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, struct.error):
        raise InputError(path, "not a readable image (PNG, TIFF or JPEG expected)") from None
    return height, width, channels


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image as stored: uint8 or uint16 [Y, X, C] with C = 1, 3 (RGB) or 4 (RGBA).

    The declared size is checked before decoding (see the module docstring).

    Raises:
        InputError: missing, unreadable, truncated or too large an image, or another channel count.
    """
    import cv2

    path = os.fspath(path)
    height, width, channels = image_header(path)
    limits.check_pixels(path, height, width)
    if channels > limits.MAX_CHANNELS:
        raise InputError(
            path, f"{channels} channels per pixel; at most {limits.MAX_CHANNELS} are supported"
        )
    with native_chatter():
        image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(
            path, "not a readable image (PNG, TIFF or JPEG expected; truncated or corrupt?)"
        )
    if image.shape[:2] != (height, width):
        raise InputError(
            path,
            f"decodes to {image.shape[0]}x{image.shape[1]} px, its header says "
            f"{height}x{width} (height x width)",
        )
    if image.ndim == 2:
        return image[..., None]
    if image.shape[2] == 3:
        return image[..., ::-1].copy()
    if image.shape[2] == 4:
        return image[..., [2, 1, 0, 3]].copy()
    if image.shape[2] == 1:
        return image
    raise InputError(path, f"unsupported channel count {image.shape[2]}")


def read_image_size(path: str | os.PathLike) -> tuple[int, int]:
    """``(Y, X)`` of an image file, from its header (nothing is decoded)."""
    return image_header(path)[:2]


def to_uint8(image: np.ndarray, path: str | os.PathLike) -> np.ndarray:
    """uint8 from uint8 (as is) or uint16 (rounded from 0..65535), [Y, X, C]."""
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return np.round(image.astype(np.float32) * (255.0 / 65535.0)).astype(np.uint8)
    raise InputError(path, f"unsupported image dtype {image.dtype}")


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write uint8/uint16 [Y, X], [Y, X, 1], [Y, X, 3] (RGB) or [Y, X, 4] (RGBA)."""
    import cv2

    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    elif image.ndim == 3 and image.shape[2] == 3:
        image = image[..., ::-1]
    elif image.ndim == 3 and image.shape[2] == 4:
        image = image[..., [2, 1, 0, 3]]
    path = os.fspath(path)
    with native_chatter():
        ok, data = cv2.imencode(os.path.splitext(path)[1] or ".png", np.ascontiguousarray(image))
    if not ok:
        raise OSError(errno.EINVAL, "the image could not be encoded", path)
    with open(path, "wb") as fh:  # a failed write raises with its errno (a full disk: ENOSPC)
        fh.write(data.tobytes())
