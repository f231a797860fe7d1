"""Gantry photos as a camera writes them: 8-bit sRGB, 16-bit (linear or sRGB) and raw files.

Raw photos (DNG and the makers' own formats) are decoded with rawpy (LibRaw): demosaiced, the
camera's white balance and colour matrix applied into linear sRGB primaries, no tone curve, no
automatic brightening, black and white levels from the file (LibRaw's adjustment of the white
level to the data's maximum is off, so the scale is the sensor's own), 16 bits. The image size
LibRaw reads from the file's metadata is checked against :data:`lfsynth.core.limits.MAX_PIXELS`
before anything is demosaiced.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from lfsynth.core import limits
from lfsynth.core.color import linear_from_srgb, srgb_from_linear
from lfsynth.core.errors import InputError
from lfsynth.core.images import read_image, read_image_size
from lfsynth.core.quiet import native_chatter

#: File extensions read as camera raws (rawpy / LibRaw).
RAW_EXTENSIONS = (
    ".dng",
    ".nef",
    ".nrw",
    ".cr2",
    ".cr3",
    ".crw",
    ".arw",
    ".srf",
    ".sr2",
    ".raf",
    ".orf",
    ".rw2",
    ".pef",
    ".srw",
    ".3fr",
    ".iiq",
    ".erf",
    ".kdc",
    ".mos",
    ".x3f",
)


class Encoding(StrEnum):
    """How a photo's code values relate to light: the sRGB transfer curve, or linear."""

    SRGB = "srgb"
    LINEAR = "linear"


#: The encodings, as the manifest and the command line name them.
ENCODINGS = tuple(Encoding)
#: Largest raw file read (bytes): a 150 MP medium-format raw is about 300 MB.
MAX_RAW_BYTES = 2**30


@dataclass(frozen=True)
class Photo:
    """One photo: ``image`` uint8 or uint16 [Y, X, 3] as decoded, and its ``encoding``."""

    image: np.ndarray
    encoding: Encoding

    def linear(self) -> np.ndarray:
        """float32 [Y, X, 3] linear values in [0, 1]."""
        scaled = self.image.astype(np.float32) / float(np.iinfo(self.image.dtype).max)
        return scaled if self.encoding == Encoding.LINEAR else linear_from_srgb(scaled)

    def display(self) -> np.ndarray:
        """uint8 [Y, X, 3] sRGB for viewing and feature detection."""
        if self.encoding == Encoding.SRGB and self.image.dtype == np.uint8:
            return self.image
        return srgb_from_linear(self.linear())


def grey_image(image: np.ndarray) -> np.ndarray:
    """[Y, X] grey of an [Y, X], [Y, X, 1] or RGB(A) [Y, X, 3|4] image, in its own dtype."""
    import cv2

    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim == 2:
        return image
    return cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)


def is_raw(path: str) -> bool:
    return os.fspath(path).lower().endswith(RAW_EXTENSIONS)


def default_encoding(path: str, dtype) -> Encoding:
    """``linear`` for raws and 16-bit images (a camera's 16-bit export is usually linear),
    ``srgb`` for 8-bit ones."""
    return Encoding.LINEAR if is_raw(path) or np.dtype(dtype) == np.uint16 else Encoding.SRGB


def photo_size(path: str) -> tuple[int, int]:
    """(width, height) of a photo from its header or raw metadata (nothing demosaiced)."""
    if is_raw(path):
        with _open_raw(path) as raw:
            return int(raw.sizes.width), int(raw.sizes.height)
    y, x = read_image_size(path)
    return x, y


def read_photo(path: str, encoding: str | None = None) -> Photo:
    """Read a gantry photo (PNG, JPEG, TIFF of 8 or 16 bits, or a camera raw) as RGB.

    Args:
        encoding: ``srgb`` or ``linear`` for non-raw files (default :func:`default_encoding`);
            raws are always decoded linear.

    Raises:
        InputError: unreadable, too large or truncated files; an ``srgb`` encoding for a raw.
    """
    path = os.fspath(path)
    if encoding is not None and encoding not in ENCODINGS:
        raise ValueError(f"unknown encoding {encoding!r} ({', '.join(ENCODINGS)})")
    if is_raw(path):
        if encoding == "srgb":
            raise InputError(path, "a camera raw holds linear data: its encoding cannot be srgb")
        return Photo(_decode_raw(path), Encoding.LINEAR)
    image = read_image(path)
    image = np.repeat(image, 3, axis=2) if image.shape[2] == 1 else image[..., :3]
    return Photo(image, Encoding(encoding) if encoding else default_encoding(path, image.dtype))


def _open_raw(path: str):
    import rawpy

    size = os.path.getsize(path) if os.path.isfile(path) else -1
    if size < 0:
        raise InputError(path, "no such raw file")
    if size > MAX_RAW_BYTES:
        raise InputError(
            path, f"raw file of {size} bytes is larger than the {MAX_RAW_BYTES} bytes lfsynth reads"
        )
    try:
        with native_chatter():  # LibRaw prints "Unexpected end of file" and the like itself
            raw = rawpy.imread(path)
    except (rawpy.LibRawError, OSError, ValueError) as exc:
        raise _libraw_error(path, "not a readable camera raw", exc, "LibRaw refused it") from None
    limits.check_pixels(path, int(raw.sizes.raw_height), int(raw.sizes.raw_width), "raw image")
    return raw


def _decode_raw(path: str) -> np.ndarray:
    """uint16 [Y, X, 3] linear sRGB-primaries image of a camera raw (see the module docstring)."""
    import rawpy

    with _open_raw(path) as raw:
        try:
            with native_chatter():
                return raw.postprocess(
                    gamma=(1.0, 1.0),
                    no_auto_bright=True,
                    output_bps=16,
                    use_camera_wb=True,
                    adjust_maximum_thr=0.0,
                    output_color=rawpy.ColorSpace.sRGB,
                    demosaic_algorithm=rawpy.DemosaicAlgorithm.AHD,
                    user_flip=0,
                )
        except (rawpy.LibRawError, OSError, ValueError) as exc:
            raise _libraw_error(path, "raw data cannot be decoded", exc, "truncated?") from None


def _libraw_error(path: str, problem: str, exc: Exception, otherwise: str) -> InputError:
    """``problem (ExceptionType: its message)`` for ``path``; ``otherwise`` where LibRaw gave
    no message."""
    return InputError(path, f"{problem} ({type(exc).__name__}: {str(exc).strip() or otherwise})")
