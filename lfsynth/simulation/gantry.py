"""Synthetic gantry captures with known truth, rendered with the Mitsuba backend.

The camera is tilted against the stage by a known small rotation, its lens distorts with a known
OpenCV model, the stage positions jitter; ChArUco board images are rendered through the same
lens. The folder looks exactly like a real capture (images + rig.toml + calibration/), with
``truth.json`` beside it. Photos are 8-bit sRGB PNGs, 16-bit linear TIFFs or DNG raws (a Bayer
mosaic of the linear render, 12-bit levels, read back through LibRaw like any camera's raw).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.core.color import linear_from_srgb, srgb_from_linear
from lfsynth.core.images import write_image
from lfsynth.simulation.contract import Simulator, write_truth
from lfsynth.synthesis.render.mitsuba import MitsubaRenderer
from lfsynth.synthesis.scene import Scene, lights, materials, shapes, textures, transform
from lfsynth.synthesis.scene.transforms import rotation_xyz

BOARD = "charuco:7x5:40:30:DICT_5X5_100"


def distort_image(
    ideal: np.ndarray, K_ideal: np.ndarray, K: np.ndarray, dist: np.ndarray, size: tuple[int, int]
) -> np.ndarray:
    """The distorted image (width, height = ``size``) of a lens (K, dist) from an ideal pinhole
    render with camera matrix ``K_ideal`` (larger canvas): every distorted pixel samples the ideal
    image where its undistorted ray lands."""
    import cv2

    W, H = size
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = cv2.undistortPoints(
        np.stack([xs.ravel(), ys.ravel()], -1).reshape(-1, 1, 2), K, dist
    ).reshape(-1, 2)
    map_x = (K_ideal[0, 0] * rays[:, 0] + K_ideal[0, 2]).reshape(H, W).astype(np.float32)
    map_y = (K_ideal[1, 1] * rays[:, 1] + K_ideal[1, 2]).reshape(H, W).astype(np.float32)
    return cv2.remap(ideal, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


class PhotoFormat(StrEnum):
    """Photo formats the simulator writes: 8-bit sRGB PNG, 16-bit linear TIFF, DNG raw."""

    PNG = "png"
    TIFF16 = "tiff16"
    DNG = "dng"


#: Each photo format's file extension.
PHOTO_FORMATS = {PhotoFormat.PNG: ".png", PhotoFormat.TIFF16: ".tif", PhotoFormat.DNG: ".dng"}
#: Levels of the simulated raws (12-bit sensor).
DNG_BLACK, DNG_WHITE = 256, 4095
#: XYZ -> linear sRGB (IEC 61966-2-1): the simulated sensor's colour matrix (its primaries are
#: sRGB's).
XYZ_TO_LINEAR_SRGB = (
    (3.2406, -1.5372, -0.4986),
    (-0.9689, 1.8758, 0.0415),
    (0.0557, -0.2040, 1.0570),
)


def write_photo(path_stem: str, linear: np.ndarray, photo_format: str) -> str:
    """Write the float [Y, X, 3] linear image as a photo; returns the file name written."""
    path = path_stem + PHOTO_FORMATS[photo_format]
    if photo_format == PhotoFormat.PNG:
        write_image(path, srgb_from_linear(linear))
    elif photo_format == PhotoFormat.TIFF16:
        write_image(path, np.round(np.clip(linear, 0.0, 1.0) * 65535.0).astype(np.uint16))
    else:
        write_dng(path, linear)
    return os.path.basename(path)


def write_dng(path: str, linear: np.ndarray) -> str:
    """A DNG raw of the float [Y, X, 3] linear image (even sizes): an RGGB Bayer mosaic at
    :data:`DNG_BLACK` … :data:`DNG_WHITE`, neutral white balance, the colour matrix of a sensor
    with sRGB primaries (tifffile; the DNG 1.4 tags LibRaw needs)."""
    import tifffile

    Y, X = linear.shape[:2]
    pattern = ((0, 1), (1, 2))  # R G / G B
    mosaic = np.zeros((Y, X), np.uint16)
    span = DNG_WHITE - DNG_BLACK
    for dy in range(2):
        for dx in range(2):
            mosaic[dy::2, dx::2] = np.round(
                DNG_BLACK + np.clip(linear[dy::2, dx::2, pattern[dy][dx]], 0.0, 1.0) * span
            ).astype(np.uint16)
    matrix = [
        part
        for value in np.ravel(XYZ_TO_LINEAR_SRGB)
        for part in (int(round(value * 10000)), 10000)
    ]
    tags = [
        (50706, "B", 4, (1, 4, 0, 0), True),  # DNGVersion
        (50708, "s", 0, "lfsynth simulated gantry camera", True),  # UniqueCameraModel
        (33421, "H", 2, (2, 2), True),  # CFARepeatPatternDim
        (33422, "B", 4, (0, 1, 1, 2), True),  # CFAPattern: RGGB
        (50714, "H", 1, (DNG_BLACK,), True),  # BlackLevel
        (50717, "H", 1, (DNG_WHITE,), True),  # WhiteLevel
        (50721, "2i", 9, tuple(matrix), True),  # ColorMatrix1 (XYZ -> camera)
        (50778, "H", 1, (21,), True),  # CalibrationIlluminant1: D65
        (50728, "2I", 3, (1, 1, 1, 1, 1, 1), True),  # AsShotNeutral
    ]
    tifffile.imwrite(path, mosaic, photometric=32803, extratags=tags, subfiletype=0)
    return path


def board_scene(distance: float, pose_deg, offset) -> Scene:
    """The ChArUco :data:`BOARD` (diffuse, lit by a white environment) ``distance`` m in front
    of the camera, rotated by ``pose_deg`` (XYZ, facing the camera at zero) and moved by
    ``offset`` (m, x and y)."""
    import cv2

    kind, cols_rows, square, marker, name = BOARD.split(":")
    cols, rows = (int(n) for n in cols_rows.split("x"))
    board = cv2.aruco.CharucoBoard(
        (cols, rows),
        float(square) / 1000,
        float(marker) / 1000,
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)),
    )
    px = 80
    image = board.generateImage((cols * px, rows * px), marginSize=0)
    texture = textures.Texture(
        linear_from_srgb(np.repeat(image[..., None], 3, 2)) * 0.9 + 0.02,
        {"kind": "charuco", "board": BOARD},
    )
    width, height = cols * float(square) / 1000, rows * float(square) / 1000
    scene = Scene("board")
    scene.add(
        "board",
        shapes.rectangle(width, height),
        materials.Diffuse(texture),
        transform(
            translate=(offset[0], offset[1], distance),
            rotate_deg=(180.0 + pose_deg[0], pose_deg[1], pose_deg[2]),
        ),
    )
    scene.add_light(lights.ConstantEnvironment((1.0, 1.0, 1.0)))
    return scene


@dataclass(frozen=True)
class GantryOptics:
    """The simulated camera's optics: the ideal pinhole render on a larger ``canvas`` (camera
    matrix ``K_canvas``) resampled through the real lens (``K``, OpenCV ``dist``) into photos of
    ``size`` (width, height)."""

    canvas: CameraGrid
    K_canvas: np.ndarray
    K: np.ndarray
    dist: np.ndarray
    size: tuple[int, int]

    def photo(self, linear: np.ndarray) -> np.ndarray:
        """The distorted float [Y, X, 3] photo of a float [Y', X', ≥3] canvas render."""
        return distort_image(linear[..., :3], self.K_canvas, self.K, self.dist, self.size)


def gantry_optics(ideal: CameraGrid, dist) -> GantryOptics:
    """The optics of a camera whose ideal pinhole model is ``ideal`` (its focal length and
    resolution) and whose lens has the OpenCV coefficients ``dist``: the canvas has a margin of
    12% of the larger side all round, so that the distorted photo samples inside it."""
    H, W = ideal.resolution
    margin = int(0.12 * max(W, H))
    f = ideal.focal_length_px
    K = np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]])
    canvas = ideal.replace(
        grid=(1, 1),
        resolution=(H + 2 * margin, W + 2 * margin),
        sensor_size_mm=ideal.sensor_size_mm * max(W + 2 * margin, H + 2 * margin) / max(W, H),
    )
    return GantryOptics(canvas, canvas.K(0, 0), K, np.array(dist, float), (W, H))


def simulate_gantry(
    scene: Scene,
    out_dir: str,
    grid=(5, 5),
    resolution=(240, 320),
    spp: int = 16,
    tilt_deg=(0.8, -1.2, 0.6),
    dist=(-0.06, 0.015, 0.0005, -0.0004, 0.0),
    jitter_mm: float = 0.0,
    boards: int = 14,
    seed: int = 0,
    photo_format: str = "png",
    distortion_model: str = "radial",
    stage_board: bool = True,
) -> dict:
    """Render a capture of ``scene`` into ``out_dir``; returns the truth (also ``truth.json``).

    The ideal rig is ``scene.camera`` with ``grid`` and ``resolution`` (parallel, stage-aligned,
    no shift); the real camera is rotated by ``tilt_deg`` (XYZ, camera frame) against it.

    Args:
        dist: the lens's OpenCV coefficients (5, 8 for the rational model, 12 with thin prism).
        photo_format: ``png`` (8-bit sRGB), ``tiff16`` (16-bit linear) or ``dng`` (raw): a
            :class:`PhotoFormat`.
        distortion_model: what the manifest asks calibration to fit (``[calibration]
            distortion``).
        stage_board: also photograph the board from stage positions (``[stage_board]``); False
            leaves the stage orientation to the parallax of the views.
    """
    photo_format = PhotoFormat(photo_format)
    os.makedirs(os.path.join(out_dir, "calibration"), exist_ok=True)
    rng = np.random.default_rng(seed)
    ideal = scene.camera.replace(
        grid=tuple(grid), resolution=tuple(resolution), focus_distance_m=float("inf")
    )
    optics = gantry_optics(ideal, dist)
    tilt = np.eye(4)
    # center_from_real: the real camera's axes in the ideal frame
    tilt[:3, :3] = rotation_xyz(tilt_deg)
    shoot = _Shooter(out_dir, optics, photo_format)
    positions = write_views(shoot, scene, ideal, tilt, spp, seed, jitter_mm, rng)
    write_boards(shoot, boards, spp, rng)
    stage_views = write_stage_boards(shoot, ideal, tilt, spp) if stage_board else []
    manifest = rig_manifest(
        ideal, photo_format, positions if jitter_mm else None, distortion_model, stage_views
    )
    with open(os.path.join(out_dir, "rig.toml"), "w", encoding="utf-8") as f:
        f.write(manifest)
    truth = {
        "K": optics.K.tolist(),
        "dist": optics.dist.tolist(),
        "photo_format": photo_format,
        "tilt_deg": list(tilt_deg),
        "jitter_mm": jitter_mm,
        "positions_mm": positions,
        "ideal_camera": {k: np.asarray(val).tolist() for k, val in ideal.to_attrs().items()},
        "scene": scene.name,
        "board": BOARD,
    }
    write_truth(out_dir, truth)
    return truth


@dataclass(frozen=True)
class _Shooter:
    """Writes the photos of one simulated capture: renders through the optics, in one format."""

    out_dir: str
    optics: GantryOptics
    photo_format: PhotoFormat

    def shoot(self, linear: np.ndarray, *parts: str) -> str:
        """Write the photo of a canvas render at ``out_dir/parts`` (no extension); returns the
        file name written."""
        stem = os.path.join(self.out_dir, *parts)
        return write_photo(stem, self.optics.photo(linear), self.photo_format)


def write_views(
    shoot: _Shooter,
    scene: Scene,
    ideal: CameraGrid,
    tilt: np.ndarray,
    spp: int,
    seed: int,
    jitter_mm: float,
    rng: np.random.Generator,
) -> list[list[float]]:
    """Photograph ``scene`` from every stage position of ``ideal`` (jittered by ``jitter_mm``,
    the camera tilted by ``tilt``) as ``view_NNN``; returns the stage positions (mm, x then y)
    per view, jitter included."""
    canvas = shoot.optics.canvas
    renderer = MitsubaRenderer(scene, canvas, spp=spp)
    positions = []
    for index, (v, h) in enumerate(ideal.views()):
        jitter = rng.normal(0.0, jitter_mm / 1000.0, 2) if jitter_mm else np.zeros(2)
        pose = ideal.world_from_camera(v, h).copy()
        pose[:3, 3] += pose[:3, :3] @ np.array([jitter[0], jitter[1], 0.0])
        pose = pose @ tilt
        linear = renderer.render_camera(
            canvas.replace(world_from_center=pose), 0, 0, seed * 10007 + index
        )
        shoot.shoot(linear, f"view_{index:03d}")
        positions.append(
            [
                ((h - ideal.center[1]) * ideal.baseline_m[0] + jitter[0]) * 1000,
                ((v - ideal.center[0]) * ideal.baseline_m[1] + jitter[1]) * 1000,
            ]
        )
    return positions


def write_boards(shoot: _Shooter, boards: int, spp: int, rng: np.random.Generator) -> None:
    """Photograph the calibration board in ``boards`` random poses (0.35-0.55 m away, tilted up
    to 30°, covering the corners) as ``calibration/board_NN``."""
    board_camera = shoot.optics.canvas.replace(world_from_center=np.eye(4))
    W, H = shoot.optics.size
    f = shoot.optics.K[0, 0]
    for i in range(boards):
        distance = float(rng.uniform(0.35, 0.55))
        reach = 0.35 * distance * W / f  # keep the board in view while covering the corners
        bs = board_scene(
            distance,
            rng.uniform(-30, 30, 3) * [1, 1, 0.4],
            rng.uniform(-reach, reach, 2) * [1, H / W],
        )
        linear = MitsubaRenderer(bs, board_camera, spp=spp).render_view(0, 0, i)
        shoot.shoot(linear, "calibration", f"board_{i:02d}")


def write_stage_boards(
    shoot: _Shooter, ideal: CameraGrid, tilt: np.ndarray, spp: int
) -> list[list]:
    """Photograph the board 0.6 m in front of the centre camera from the stage's corners and
    centre (it fixes the stage axes) as ``stage_board/board_V_H``; returns ``[v, h, name]`` per
    photo."""
    canvas = shoot.optics.canvas
    centre_from_world = np.linalg.inv(ideal.world_from_center)
    stage_renderer = MitsubaRenderer(board_scene(0.6, (0.0, 0.0, 0.0), (0.0, 0.0)), canvas, spp=spp)
    stage_views = []
    V, Hn = ideal.grid
    for v, h in sorted({(0, 0), (0, Hn - 1), (V - 1, 0), (V - 1, Hn - 1), ideal.center_view}):
        os.makedirs(os.path.join(shoot.out_dir, "stage_board"), exist_ok=True)
        # board scene: centre-camera frame
        pose = centre_from_world @ ideal.world_from_camera(v, h) @ tilt
        linear = stage_renderer.render_camera(
            canvas.replace(world_from_center=pose), 0, 0, 7 + v * Hn + h
        )
        name = "stage_board/" + shoot.shoot(linear, "stage_board", f"board_{v}_{h}")
        stage_views.append([v, h, name])
    return stage_views


def rig_manifest(
    ideal: CameraGrid,
    photo_format: str,
    positions: list | None,
    distortion_model: str,
    stage_views: list,
) -> str:
    """The ``rig.toml`` of a simulated capture: the grid, the image pattern (with measured
    ``positions`` where the stage jittered), the calibration folder and board, and the stage
    board's views (none: no ``[stage_board]`` table)."""
    V, Hn = ideal.grid
    step = f"[{ideal.baseline_m[0] * 1000:.6f}, {ideal.baseline_m[1] * 1000:.6f}]"
    return (
        f'[grid]\nrows = {V}\ncols = {Hn}\nstep_mm = {step}\norder = "row-major"\n\n'
        f'[images]\npattern = "view_{{index:03d}}{PHOTO_FORMATS[photo_format]}"\n'
        + (f"positions_mm = {json.dumps(positions)}\n" if positions is not None else "")
        + f'\n[calibration]\nfolder = "calibration"\nboard = "{BOARD}"\n'
        f'distortion = "{distortion_model}"\n'
        + (f"\n[stage_board]\nviews = {json.dumps(stage_views)}\n" if stage_views else "")
    )


SIMULATOR = Simulator(
    "gantry",
    "a gantry capture: tilted, distorted photos, board images and a rig manifest",
    ("view_NNN.png|.tif|.dng", "calibration/", "stage_board/", "rig.toml", "truth.json"),
    simulate_gantry,
)
