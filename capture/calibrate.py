"""Camera calibration from ChArUco or chessboard images (OpenCV 4.11), saved as JSON for reuse.

Board specs: ``charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICTIONARY`` (squares) or
``chessboard:COLSxROWS:SQUARE_MM`` (inner corners).
"""

from __future__ import annotations

import glob
import json
import math
import os
from dataclasses import asdict, dataclass, fields
from enum import StrEnum

import numpy as np

from lfsynth.capture.photos import RAW_EXTENSIONS, grey_image, read_photo
from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.core.jsontext import parse_json
from lfsynth.core.outputs import atomic_output

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff")
#: Largest calibration JSON read (bytes): a real one is about 1 kB.
MAX_CALIBRATION_BYTES = 2**20
#: Distortion coefficient counts OpenCV knows (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tx ty]]]]).
DIST_COUNTS = (4, 5, 8, 12, 14)


class Distortion(StrEnum):
    """The OpenCV distortion models :func:`calibrate` fits."""

    RADIAL = "radial"
    RATIONAL = "rational"
    THIN_PRISM = "thin-prism"


class BoardKind(StrEnum):
    """Calibration boards: ChArUco (squares with markers) or a plain chessboard."""

    CHARUCO = "charuco"
    CHESSBOARD = "chessboard"


#: OpenCV distortion models ``calibrate`` fits: name -> (calibrateCamera flags, coefficients kept).
DISTORTION_MODELS = {
    # radial k1, k2: tangential terms trade off against the principal point
    Distortion.RADIAL: ("CALIB_FIX_K3 | CALIB_ZERO_TANGENT_DIST", 5),
    Distortion.RATIONAL: ("CALIB_RATIONAL_MODEL", 8),  # k1 k2 p1 p2 k3 k4 k5 k6
    Distortion.THIN_PRISM: ("CALIB_RATIONAL_MODEL | CALIB_THIN_PRISM_MODEL", 12),  # + s1..s4
}
#: Board squares (or inner corners) per side a board spec may declare.
BOARD_SIDE = (2, 200)


@dataclass
class Calibration:
    """Pinhole intrinsics with OpenCV distortion (pixel (0, 0) centre at 0.0).

    Attributes:
        K: float64 [3, 3]; dist: float64 [5] (k1, k2, p1, p2, k3), [8] (+ k4, k5, k6: the
        rational model) or [12] (+ s1 … s4: thin prism), OpenCV's order; image_size: (width,
        height); rms: reprojection RMS in px; std_intrinsics: 1-sigma of fx, fy, cx, cy and then
        of each coefficient of ``dist``;
        images: number of board images used; board: the spec.
    """

    K: list
    dist: list
    image_size: tuple[int, int]
    rms: float
    std_intrinsics: list
    images: int
    board: str

    def save(self, path: str, *, overwrite: bool = True, inputs=()) -> str:
        """Write the calibration JSON (beside ``path``, then renamed; see
        :mod:`lfsynth.core.outputs`)."""
        with atomic_output(path, overwrite=overwrite, inputs=inputs) as tmp:
            tmp.write_text(json.dumps(asdict(self), indent=1))
        return path

    @classmethod
    def load(cls, path: str) -> Calibration:
        """Read a calibration JSON written by :meth:`save`, checked field by field: ``K`` a 3x3
        matrix of finite numbers with positive focal lengths, ``dist`` 4, 5, 8, 12 or 14 finite
        numbers, ``image_size`` two positive integers (width, height).

        Raises:
            InputError: naming ``path``: missing, too large (over :data:`MAX_CALIBRATION_BYTES`),
                not JSON, a field missing, unknown or malformed.
        """
        path = os.fspath(path)
        doc = parse_json(
            limits.read_bounded(path, MAX_CALIBRATION_BYTES, "calibration file"),
            path,
            where="calibration file",
        )
        names = [f.name for f in fields(cls)]
        missing, unknown = [n for n in names if n not in doc], sorted(set(doc) - set(names))
        if missing or unknown:
            problem = (
                "missing " + ", ".join(missing) if missing else "unknown " + ", ".join(unknown)
            )
            raise InputError(path, f"not an lfsynth calibration file ({problem})")
        return cls(**_checked_fields(doc, path))


def _finite_list(value, length=None) -> bool:
    """A list of finite JSON numbers (not bools), of ``length`` items where given."""
    return (
        isinstance(value, list)
        and (length is None or len(value) == length)
        and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
    )


def _checked_fields(doc: dict, path: str) -> dict:
    """The fields of a calibration JSON object, each checked (see :meth:`Calibration.load`)."""
    K, dist, size = doc["K"], doc["dist"], doc["image_size"]
    if not (isinstance(K, list) and len(K) == 3 and all(_finite_list(row, 3) for row in K)):
        raise InputError(path, "calibration K is not a 3x3 matrix of finite numbers")
    if not (K[0][0] > 0 and K[1][1] > 0):
        raise InputError(
            path, f"calibration K has focal lengths {K[0][0]:g}, {K[1][1]:g} px (positive expected)"
        )
    if not (_finite_list(dist) and len(dist) in DIST_COUNTS):
        raise InputError(
            path, f"calibration dist is not {', '.join(map(str, DIST_COUNTS))} finite numbers"
        )
    if not (_finite_list(size, 2) and all(float(v).is_integer() and v >= 1 for v in size)):
        raise InputError(
            path, "calibration image_size is not two positive integers (width, height)"
        )
    rms, std, images, board = doc["rms"], doc["std_intrinsics"], doc["images"], doc["board"]
    if not (_finite_list([rms]) and rms >= 0):
        raise InputError(
            path, f"calibration rms is {rms!r}"[:120] + " (a finite number of px expected)"
        )
    if not (
        isinstance(std, list)
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in std)
    ):
        raise InputError(path, "calibration std_intrinsics is not a list of numbers")
    if not (_finite_list([images]) and float(images).is_integer() and images >= 0):
        raise InputError(path, f"calibration images is {images!r}"[:120] + " (a count expected)")
    if not isinstance(board, str):
        raise InputError(path, "calibration board is not a board spec string")
    return {
        "K": K,
        "dist": dist,
        "image_size": (int(size[0]), int(size[1])),
        "rms": float(rms),
        "std_intrinsics": std,
        "images": int(images),
        "board": board,
    }


def parse_board(spec: str):
    """``(kind, board)`` from a board spec string: ``("charuco", cv2.aruco.CharucoBoard)`` or
    ``("chessboard", ((cols, rows), square_m))``.

    Raises:
        InputError: a malformed spec, sides outside :data:`BOARD_SIDE`, sizes that are not
            finite positive mm (the marker smaller than the square), an unknown ``DICT_…``
            dictionary or one with too few markers for the board.
    """
    import cv2

    usage = (
        "board spec must be charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT or "
        "chessboard:COLSxROWS:SQUARE_MM"
    )
    where = spec if isinstance(spec, str) and spec else "--board"
    parts = spec.split(":") if isinstance(spec, str) else []
    kind = parts[0] if parts else ""
    if not (
        (kind == BoardKind.CHARUCO and len(parts) == 5)
        or (kind == BoardKind.CHESSBOARD and len(parts) == 3)
    ):
        raise InputError(where, usage)
    kind = BoardKind(kind)
    cols, rows = _board_sides(parts[1], where, usage)
    sizes = [
        _board_mm(text, where, usage) for text in parts[2 : 4 if kind == BoardKind.CHARUCO else 3]
    ]
    if kind == BoardKind.CHESSBOARD:
        return kind, ((cols, rows), sizes[0] / 1000.0)
    square, marker = sizes
    if marker >= square:
        raise InputError(
            where, f"board marker of {marker:g} mm is not smaller than its square of {square:g} mm"
        )
    name = parts[4]
    code = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if not isinstance(code, int):
        raise InputError(
            where,
            f"unknown ArUco dictionary {name[:40]!r} (a cv2.aruco DICT_... name such as "
            "DICT_5X5_100 expected)",
        )
    try:
        dictionary = cv2.aruco.getPredefinedDictionary(code)
    except cv2.error:
        raise InputError(
            where,
            f"unknown ArUco dictionary {name[:40]!r} (a cv2.aruco DICT_... name such as "
            "DICT_5X5_100 expected)",
        ) from None
    markers, available = cols * rows // 2, len(dictionary.bytesList)
    if markers > available:
        raise InputError(
            where, f"a {cols}x{rows} ChArUco board needs {markers} markers, {name} has {available}"
        )
    return kind, cv2.aruco.CharucoBoard((cols, rows), square / 1000.0, marker / 1000.0, dictionary)


def _board_sides(text: str, where: str, usage: str) -> tuple[int, int]:
    """(cols, rows) of ``COLSxROWS``, each within :data:`BOARD_SIDE`."""
    pieces = text.lower().split("x")
    if len(pieces) != 2 or not all(p.isdigit() and p.isascii() for p in pieces):
        raise InputError(where, usage)
    cols, rows = (int(p) for p in pieces)
    low, high = BOARD_SIDE
    if not (low <= cols <= high and low <= rows <= high):
        raise InputError(
            where, f"board of {cols}x{rows} (columns x rows): each side must be {low} to {high}"
        )
    return cols, rows


def _board_mm(text: str, where: str, usage: str) -> float:
    """A finite positive length in mm."""
    try:
        value = float(text)
    except ValueError:
        raise InputError(where, usage) from None
    if not (math.isfinite(value) and value > 0):
        raise InputError(where, f"board size {text!r} mm is not a finite positive length")
    return value


def detect(image: np.ndarray, kind: str, board) -> tuple[np.ndarray, np.ndarray] | None:
    """(object points [N, 3], image points [N, 2]) of one board image, or None when not found."""
    import cv2

    grey = grey_image(image)
    if grey.dtype != np.uint8:
        grey = (grey / max(1, grey.max()) * 255).astype(np.uint8)
    if kind == BoardKind.CHARUCO:
        corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(grey)
        if corners is None or len(corners) < 6:
            return None
        obj, img = board.matchImagePoints(corners, ids)
        return obj.reshape(-1, 3).astype(np.float32), img.reshape(-1, 2).astype(np.float32)
    (cols, rows), square = board
    found, corners = cv2.findChessboardCornersSB(grey, (cols, rows))
    if not found:
        return None
    grid = np.zeros((rows * cols, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return grid, corners.reshape(-1, 2).astype(np.float32)


def calibrate(
    folder: str, board_spec: str, min_images: int = 4, distortion: str = "radial"
) -> Calibration:
    """Intrinsics and distortion from the board images in ``folder`` (PNG, JPEG, TIFF or
    camera raws), with one of :data:`DISTORTION_MODELS`."""
    import cv2

    if distortion not in DISTORTION_MODELS:
        raise ValueError(
            f"unknown distortion model {distortion!r} ({', '.join(DISTORTION_MODELS)})"
        )
    kind, board = parse_board(board_spec)
    paths = sorted(
        p
        for p in glob.glob(os.path.join(folder, "*"))
        if p.lower().endswith(IMAGE_EXTENSIONS + RAW_EXTENSIONS)
    )
    if not paths:
        raise InputError(folder, "no calibration images (.png, .jpg, .tif or camera raws) found")
    objects, images, size = [], [], None
    for path in paths:
        image = read_photo(path).display()
        this = (image.shape[1], image.shape[0])
        if size is not None and this != size:
            raise InputError(
                path, f"calibration image is {this[0]}x{this[1]}, the others {size[0]}x{size[1]}"
            )
        size = this
        found = detect(image, kind, board)
        if found is not None:
            objects.append(found[0])
            images.append(found[1])
    if len(objects) < min_images:
        raise InputError(
            folder,
            f"board found in {len(objects)} of {len(paths)} images; calibration needs >= "
            f"{min_images}",
        )
    names, kept = DISTORTION_MODELS[distortion]
    flags = 0
    for name in names.split("|"):
        flags |= getattr(cv2, name.strip())
    try:
        rms, K, dist, _, _, std, _, _ = cv2.calibrateCameraExtended(
            objects, images, size, None, None, flags=flags
        )
    except cv2.error as exc:
        raise InputError(
            folder, f"calibration failed ({str(exc).strip().splitlines()[-1]})"
        ) from None
    if not np.isfinite(rms) or rms > 5.0:
        raise InputError(folder, f"calibration failed: reprojection RMS {rms:.2f} px")
    return Calibration(
        K.tolist(),
        dist.ravel()[:kept].tolist(),
        size,
        float(rms),
        std.ravel()[: 4 + kept].tolist(),
        len(objects),
        board_spec,
    )
