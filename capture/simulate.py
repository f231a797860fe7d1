"""Synthetic gantry captures with known truth, rendered with the Mitsuba backend.

The camera is tilted against the stage by a known small rotation, its lens distorts with a known
OpenCV model, the stage positions jitter; ChArUco board images are rendered through the same
lens. The folder looks exactly like a real capture (images + rig.toml + calibration/), with
``truth.json`` beside it.
"""
from __future__ import annotations

import json
import os

import numpy as np

from lfsynth.color import srgb_from_linear
from lfsynth.interop.images import write_image
from lfsynth.scene import Scene, lights, materials, shapes, textures, transform
from lfsynth.scene.transforms import rotation_xyz

BOARD = "charuco:7x5:40:30:DICT_5X5_100"


def distort_image(ideal: np.ndarray, K_ideal: np.ndarray, K: np.ndarray, dist: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The distorted image (width, height = ``size``) of a lens (K, dist) from an ideal pinhole
    render with camera matrix ``K_ideal`` (larger canvas): every distorted pixel samples the ideal
    image where its undistorted ray lands."""
    import cv2

    W, H = size
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = cv2.undistortPoints(np.stack([xs.ravel(), ys.ravel()], -1).reshape(-1, 1, 2), K, dist).reshape(-1, 2)
    map_x = (K_ideal[0, 0] * rays[:, 0] + K_ideal[0, 2]).reshape(H, W).astype(np.float32)
    map_y = (K_ideal[1, 1] * rays[:, 1] + K_ideal[1, 2]).reshape(H, W).astype(np.float32)
    return cv2.remap(ideal, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def board_scene(distance: float, pose_deg, offset) -> Scene:
    import cv2

    from lfsynth.color import linear_from_srgb

    kind, cols_rows, square, marker, name = BOARD.split(":")
    cols, rows = (int(n) for n in cols_rows.split("x"))
    board = cv2.aruco.CharucoBoard((cols, rows), float(square) / 1000, float(marker) / 1000, cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)))
    px = 80
    image = board.generateImage((cols * px, rows * px), marginSize=0)
    texture = textures.Texture(linear_from_srgb(np.repeat(image[..., None], 3, 2)) * 0.9 + 0.02, {"kind": "charuco", "board": BOARD})
    width, height = cols * float(square) / 1000, rows * float(square) / 1000
    scene = Scene("board")
    scene.add("board", shapes.rectangle(width, height), materials.Diffuse(texture), transform(translate=(offset[0], offset[1], distance), rotate_deg=(180.0 + pose_deg[0], pose_deg[1], pose_deg[2])))
    scene.add_light(lights.ConstantEnvironment((1.0, 1.0, 1.0)))
    return scene


def simulate_gantry(scene: Scene, out_dir: str, grid=(5, 5), resolution=(240, 320), spp: int = 16, tilt_deg=(0.8, -1.2, 0.6), dist=(-0.06, 0.015, 0.0005, -0.0004, 0.0), jitter_mm: float = 0.0, boards: int = 14, seed: int = 0) -> dict:
    """Render a capture of ``scene`` into ``out_dir``; returns the truth (also ``truth.json``).

    The ideal rig is ``scene.camera`` with ``grid`` and ``resolution`` (parallel, stage-aligned,
    no shift); the real camera is rotated by ``tilt_deg`` (XYZ, camera frame) against it.
    """
    from lfsynth.render.mitsuba import MitsubaRenderer

    os.makedirs(os.path.join(out_dir, "calibration"), exist_ok=True)
    rng = np.random.default_rng(seed)
    ideal = scene.camera.replace(grid=tuple(grid), resolution=tuple(resolution), focus_distance_m=float("inf"))
    H, W = ideal.resolution
    margin = int(0.12 * max(W, H))
    f = ideal.focal_length_px
    K = np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]])
    dist = np.array(dist, float)
    canvas = ideal.replace(grid=(1, 1), resolution=(H + 2 * margin, W + 2 * margin), sensor_size_mm=ideal.sensor_size_mm * max(W + 2 * margin, H + 2 * margin) / max(W, H))
    K_canvas = canvas.K(0, 0)
    tilt = np.eye(4)
    tilt[:3, :3] = rotation_xyz(tilt_deg)  # center_from_real: the real camera's axes in the ideal frame
    renderer = MitsubaRenderer(scene, canvas, spp=spp)
    positions = []
    for index, (v, h) in enumerate(ideal.views()):
        jitter = rng.normal(0.0, jitter_mm / 1000.0, 2) if jitter_mm else np.zeros(2)
        pose = ideal.world_from_camera(v, h).copy()
        pose[:3, 3] += pose[:3, :3] @ np.array([jitter[0], jitter[1], 0.0])
        pose = pose @ tilt
        linear = renderer.render_camera(canvas.replace(world_from_center=pose), 0, 0, seed * 10007 + index)
        image = srgb_from_linear(distort_image(linear[..., :3], K_canvas, K, dist, (W, H)))
        write_image(os.path.join(out_dir, f"view_{index:03d}.png"), image)
        positions.append([((h - ideal.center[1]) * ideal.baseline_m[0] + jitter[0]) * 1000, ((v - ideal.center[0]) * ideal.baseline_m[1] + jitter[1]) * 1000])
    board_camera = canvas.replace(world_from_center=np.eye(4))
    for i in range(boards):
        distance = float(rng.uniform(0.35, 0.55))
        reach = 0.35 * distance * W / f  # keep the board in view while covering the corners
        bs = board_scene(distance, rng.uniform(-30, 30, 3) * [1, 1, 0.4], rng.uniform(-reach, reach, 2) * [1, H / W])
        linear = MitsubaRenderer(bs, board_camera, spp=spp).render_view(0, 0, i)
        write_image(os.path.join(out_dir, "calibration", f"board_{i:02d}.png"), srgb_from_linear(distort_image(linear[..., :3], K_canvas, K, dist, (W, H))))
    # the board photographed from stage positions (corners and centre): it fixes the stage axes
    os.makedirs(os.path.join(out_dir, "stage_board"), exist_ok=True)
    centre_from_world = np.linalg.inv(ideal.world_from_center)
    stage_scene = board_scene(0.6, (0.0, 0.0, 0.0), (0.0, 0.0))
    stage_renderer = MitsubaRenderer(stage_scene, canvas, spp=spp)
    stage_views = []
    V, Hn = ideal.grid
    for v, h in sorted({(0, 0), (0, Hn - 1), (V - 1, 0), (V - 1, Hn - 1), ideal.center_view}):
        pose = centre_from_world @ ideal.world_from_camera(v, h) @ tilt  # board scene: centre-camera frame
        linear = stage_renderer.render_camera(canvas.replace(world_from_center=pose), 0, 0, 7 + v * Hn + h)
        name = f"stage_board/board_{v}_{h}.png"
        write_image(os.path.join(out_dir, name), srgb_from_linear(distort_image(linear[..., :3], K_canvas, K, dist, (W, H))))
        stage_views.append([v, h, name])
    manifest = (
        f'[grid]\nrows = {V}\ncols = {Hn}\nstep_mm = [{ideal.baseline_m[0] * 1000:.6f}, {ideal.baseline_m[1] * 1000:.6f}]\norder = "row-major"\n\n'
        f'[images]\npattern = "view_{{index:03d}}.png"\n' + (f"positions_mm = {json.dumps(positions)}\n" if jitter_mm else "")
        + f'\n[calibration]\nfolder = "calibration"\nboard = "{BOARD}"\n'
        + f"\n[stage_board]\nviews = {json.dumps(stage_views)}\n"
    )
    with open(os.path.join(out_dir, "rig.toml"), "w", encoding="utf-8") as f:
        f.write(manifest)
    truth = {"K": K.tolist(), "dist": dist.tolist(), "tilt_deg": list(tilt_deg), "jitter_mm": jitter_mm, "positions_mm": positions, "ideal_camera": {k: np.asarray(val).tolist() for k, val in ideal.to_attrs().items()}, "scene": scene.name, "board": BOARD}
    with open(os.path.join(out_dir, "truth.json"), "w", encoding="utf-8") as f:
        json.dump(truth, f, indent=1)
    return truth
