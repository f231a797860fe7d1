"""Camera calibration from ChArUco or chessboard images (OpenCV 4.11), saved as JSON for reuse.

Board specs: ``charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICTIONARY`` (squares) or
``chessboard:COLSxROWS:SQUARE_MM`` (inner corners).
"""
from __future__ import annotations

import glob
import json
import os
from dataclasses import asdict, dataclass

import numpy as np

from lfsynth.errors import InputError

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


@dataclass
class Calibration:
    """Pinhole intrinsics with OpenCV distortion (pixel (0, 0) centre at 0.0).

    Attributes:
        K: float64 [3, 3]; dist: float64 [5] (k1, k2, p1, p2, k3); image_size: (width, height);
        rms: reprojection RMS in px; std_intrinsics: 1-sigma of fx, fy, cx, cy, k1, k2, p1, p2, k3;
        images: number of board images used; board: the spec.
    """

    K: list
    dist: list
    image_size: tuple[int, int]
    rms: float
    std_intrinsics: list
    images: int
    board: str

    def save(self, path: str) -> str:
        from lfsynth.interop.atomic import atomic_output

        with atomic_output(path, overwrite=True, folder=False) as tmp:
            tmp.write_text(json.dumps(asdict(self), indent=1))
        return path

    @classmethod
    def load(cls, path: str) -> "Calibration":
        try:
            with open(path, encoding="utf-8") as f:
                doc = json.load(f)
            out = cls(**doc)
            assert np.asarray(out.K).shape == (3, 3) and len(out.dist) >= 4
            return out
        except (OSError, ValueError, TypeError, AssertionError) as exc:
            raise InputError(path, f"not an lfsynth calibration file ({exc})") from None


def parse_board(spec: str):
    """``(kind, board-or-pattern, object points function)`` from a board spec string."""
    import cv2

    parts = (spec or "").split(":")
    try:
        if parts[0] == "charuco":
            cols, rows = (int(n) for n in parts[1].lower().split("x"))
            square, marker = float(parts[2]) / 1000.0, float(parts[3]) / 1000.0
            dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, parts[4]))
            return "charuco", cv2.aruco.CharucoBoard((cols, rows), square, marker, dictionary)
        if parts[0] == "chessboard":
            cols, rows = (int(n) for n in parts[1].lower().split("x"))
            square = float(parts[2]) / 1000.0
            return "chessboard", ((cols, rows), square)
    except (IndexError, ValueError, AttributeError):
        pass
    raise InputError(spec or "--board", "board spec must be charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT or chessboard:COLSxROWS:SQUARE_MM")


def detect(image: np.ndarray, kind: str, board) -> tuple[np.ndarray, np.ndarray] | None:
    """(object points [N, 3], image points [N, 2]) of one board image, or None when not found."""
    import cv2

    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    grey = image if image.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)
    if grey.dtype != np.uint8:
        grey = (grey / max(1, grey.max()) * 255).astype(np.uint8)
    if kind == "charuco":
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


def calibrate(folder: str, board_spec: str, min_images: int = 4) -> Calibration:
    """Intrinsics and distortion from the board images in ``folder``."""
    import cv2

    from lfsynth.interop.images import read_image

    kind, board = parse_board(board_spec)
    paths = sorted(p for p in glob.glob(os.path.join(folder, "*")) if p.lower().endswith(IMAGE_EXTENSIONS))
    if not paths:
        raise InputError(folder, "no calibration images (.png, .jpg, .tif) found")
    objects, images, size = [], [], None
    for path in paths:
        image = read_image(path)
        this = (image.shape[1], image.shape[0])
        if size is not None and this != size:
            raise InputError(path, f"calibration image is {this[0]}x{this[1]}, the others {size[0]}x{size[1]}")
        size = this
        found = detect(image, kind, board)
        if found is not None:
            objects.append(found[0])
            images.append(found[1])
    if len(objects) < min_images:
        raise InputError(folder, f"board found in {len(objects)} of {len(paths)} images; calibration needs >= {min_images}")
    flags = cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST  # radial k1, k2: tangential terms trade off against the principal point
    try:
        rms, K, dist, _, _, std, _, _ = cv2.calibrateCameraExtended(objects, images, size, None, None, flags=flags)
    except cv2.error as exc:
        raise InputError(folder, f"calibration failed ({str(exc).strip().splitlines()[-1]})") from None
    if not np.isfinite(rms) or rms > 5.0:
        raise InputError(folder, f"calibration failed: reprojection RMS {rms:.2f} px")
    return Calibration(K.tolist(), dist.ravel()[:5].tolist(), size, float(rms), std.ravel()[:9].tolist(), len(objects), board_spec)
