"""Ingest a gantry capture: calibration, stage rotation, rectification, streaming into lfsynth HDF5.

One view at a time is read, remapped and written (``LightFieldWriter``), so memory does not grow
with the number of views and an interrupted ingest resumes where it stopped. Photos may be 8-bit
sRGB, 16-bit or camera raws (:mod:`.photos`); linear ones are rectified in linear light and
stored twice: ``/views_linear`` (float32, the photo's linear scale) and ``/views`` (sRGB-encoded
uint8 of the same).
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from lfsynth.capture.calibrate import Calibration, calibrate, detect, parse_board
from lfsynth.capture.photos import Encoding, photo_size, read_photo
from lfsynth.capture.rectify import (
    dense_match,
    normalized,
    stage_from_camera,
    translation_direction,
)
from lfsynth.capture.rig import Rig, load_rig
from lfsynth.core import limits
from lfsynth.core.camera import NOMINAL_SENSOR_MM, CameraGrid
from lfsynth.core.color import srgb_from_linear
from lfsynth.core.errors import InputError
from lfsynth.core.images import to_uint8
from lfsynth.core.job import LightFieldJob


def _direction_pairs(rig: Rig):
    """View pairs for the stage directions: the ends of the first, middle and last rows
    (horizontal) and columns (vertical) — the widest baselines condition the estimate best."""
    rows = sorted({0, rig.rows // 2, rig.rows - 1})
    cols = sorted({0, rig.cols // 2, rig.cols - 1})
    horizontal = [((v, 0), (v, rig.cols - 1)) for v in rows] if rig.cols > 1 else []
    vertical = [((0, h), (rig.rows - 1, h)) for h in cols] if rig.rows > 1 else []
    return horizontal, vertical


def stage_axes_from_board(rig: Rig, calib: Calibration) -> tuple[np.ndarray, dict]:
    """stage_from_camera from the board seen at several stage positions: PnP gives each camera
    centre in the board frame; their fit against the grid indices gives the stage axes."""
    import cv2

    K, dist = np.asarray(calib.K, float), np.asarray(calib.dist, float)
    kind, board = parse_board(rig.board or calib.board)
    centres, rotations, index = [], [], []
    cv, ch = (rig.rows - 1) / 2, (rig.cols - 1) / 2
    for (v, h), path in sorted(rig.stage_board.items()):
        found = detect(read_photo(path).display(), kind, board)
        if found is None:
            raise InputError(path, "board not found in this stage-board image")
        ok, rvec, tvec = cv2.solvePnP(found[0], found[1], K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise InputError(path, "board pose could not be estimated")
        R = cv2.Rodrigues(rvec)[0]  # camera_from_board
        centres.append(-R.T @ tvec.ravel())
        rotations.append(R)
        index.append((h - ch, v - cv))
    index = np.asarray(index, float)
    if len(centres) < 3 or np.linalg.matrix_rank(index) < (
        2 if rig.rows > 1 and rig.cols > 1 else 1
    ):
        raise InputError(
            rig.path, "[stage_board] needs >= 3 positions spanning both grid directions"
        )
    design = np.concatenate([np.ones((len(index), 1)), index], axis=1)
    coef, *_ = np.linalg.lstsq(
        design, np.asarray(centres), rcond=None
    )  # c0, a_x, a_y (board frame)
    u, _, vt = np.linalg.svd(sum(rotations))
    camera_from_board = u @ vt
    x_axis = camera_from_board @ coef[1]
    y_axis = camera_from_board @ coef[2] if rig.rows > 1 else None
    fit = np.asarray(centres) - design @ coef
    info = {
        "stage_board_step_m": [float(np.linalg.norm(coef[1])), float(np.linalg.norm(coef[2]))],
        "stage_board_fit_rms_m": float(np.sqrt(np.mean(fit**2))),
    }
    return stage_from_camera(x_axis, y_axis), info


def _stage_rotation(rig: Rig, calib: Calibration, horizontal, vertical, image) -> tuple:
    """stage_from_camera [3, 3], the residuals of the two direction estimates (None where the
    rotation was given or measured on the board) and the board's diagnostics."""
    K, dist = np.asarray(calib.K, float), np.asarray(calib.dist, float)

    def rays(pairs):
        out = []
        for a, b in pairs:
            pa, pb = dense_match(image(a), image(b))
            out.append((normalized(pa, K, dist), normalized(pb, K, dist)))
        return out

    if rig.stage_from_camera is not None:
        return np.asarray(rig.stage_from_camera, float), None, None, {}
    if rig.stage_board:
        rotation, board_info = stage_axes_from_board(rig, calib)
        return rotation, None, None, board_info
    # from parallax alone: the roll is well determined, yaw and pitch only weakly
    try:
        t_h, residual_h = (
            translation_direction(rays(horizontal), 0)
            if horizontal
            else (np.array([1.0, 0, 0]), 0.0)
        )
        t_v, residual_v = translation_direction(rays(vertical), 1) if vertical else (None, 0.0)
    except ValueError as exc:
        raise InputError(rig.path, f"cannot estimate the stage rotation: {exc}") from None
    return stage_from_camera(t_h, t_v), residual_h, residual_v, {}


def _stage_step(rig: Rig) -> tuple[float, float]:
    """The stage step (m): the manifest's, or the mean of the measured positions' steps."""
    step = rig.step_m
    if rig.positions_m is None:
        return step
    xs = np.array([[rig.positions_m[(v, h)][0] for h in range(rig.cols)] for v in range(rig.rows)])
    ys = np.array([[rig.positions_m[(v, h)][1] for h in range(rig.cols)] for v in range(rig.rows)])
    return (
        float(np.mean(np.diff(xs, axis=1))) if rig.cols > 1 else step[0],
        float(np.mean(np.diff(ys, axis=0))) if rig.rows > 1 else step[1],
    )


def _orientation_source(rig: Rig) -> str:
    """Where the stage orientation came from: the manifest, the stage board, or parallax."""
    if rig.stage_from_camera is not None:
        return "manifest"
    return "stage_board" if rig.stage_board else "parallax"


def estimate_rig(rig: Rig, calib: Calibration) -> tuple[CameraGrid, np.ndarray, dict]:
    """The rectified camera grid, stage_from_camera and diagnostics of a capture."""
    K, dist = np.asarray(calib.K, float), np.asarray(calib.dist, float)
    horizontal, vertical = _direction_pairs(rig)
    cache: dict = {}

    def image(vh):
        if vh not in cache:
            cache[vh] = read_photo(rig.files[vh], rig.encoding).display()
        return cache[vh]

    rotation, residual_h, residual_v, board_info = _stage_rotation(
        rig, calib, horizontal, vertical, image
    )
    W, H = calib.image_size
    f = float((K[0, 0] + K[1, 1]) / 2)
    step = _stage_step(rig)
    base = CameraGrid(
        grid=(rig.rows, rig.cols),
        resolution=(H, W),
        baseline_m=step,
        focal_length_mm=f * NOMINAL_SENSOR_MM / max(W, H),
        sensor_size_mm=NOMINAL_SENSOR_MM,
    )
    focus = rig.focus_m
    median_disparity = None
    if horizontal:
        (a, b) = horizontal[len(horizontal) // 2]
        pa, pb = dense_match(image(a), image(b))
        ra, rb = (normalized(p, K, dist) @ rotation.T for p in (pa, pb))
        d = f * (ra[:, 0] / ra[:, 2] - rb[:, 0] / rb[:, 2]) / (b[1] - a[1])  # px per view step
        median_disparity = float(np.median(d)) if len(d) else None
    if focus is None:
        focus = (
            base.focal_length_px * step[0] / median_disparity
            if median_disparity and median_disparity > 0
            else math.inf
        )
    camera = base.replace(focus_distance_m=focus)
    info = {
        **board_info,
        "orientation_from": _orientation_source(rig),
        "stage_from_camera": rotation.tolist(),
        "tilt_deg": float(np.degrees(np.arccos(np.clip(rotation[2, 2], -1, 1)))),
        "direction_residual": [residual_h, residual_v],
        "median_disparity_px_at_infinity_focus": median_disparity,
    }
    return camera, rotation, info


def qa_residuals(views: dict, camera: CameraGrid) -> dict:
    """Residual parallax across the stage axes of the rectified centre views, from dense flow on
    textured pixels: vertical disparity between horizontal neighbours and horizontal disparity
    between vertical neighbours (signed median, median |.| and RMS, px)."""
    cv, ch = camera.center_view
    out = {}
    for name, other, axis in (
        ("vertical_disparity_horizontal_pairs", (cv, ch + 1), 1),
        ("horizontal_disparity_vertical_pairs", (cv + 1, ch), 0),
    ):
        if other not in views:
            continue
        pa, pb = dense_match(views[(cv, ch)], views[other])
        if len(pa) < 8:
            continue
        err = pb[:, axis] - pa[:, axis]
        out[name] = {
            "median_px": float(np.median(err)),
            "median_abs_px": float(np.median(np.abs(err))),
            "rms_px": float(np.sqrt(np.mean(err**2))),
            "samples": int(len(err)),
        }
    return out


def _calibration(rig: Rig, calibration: str | None) -> Calibration:
    """The calibration: the file given, the manifest's file, or one computed from its folder."""
    if calibration is not None:
        return Calibration.load(calibration)
    if rig.calibration_file is not None:
        return Calibration.load(rig.calibration_file)
    if rig.calibration_folder is not None:
        return calibrate(rig.calibration_folder, rig.board, distortion=rig.distortion)
    raise InputError(
        rig.path,
        "no calibration: give --calibration or [calibration] file/folder in the manifest",
    )


def _check_photo_sizes(rig: Rig, calib: Calibration) -> None:
    """InputError unless all photos (from their headers) have one size, the calibration's,
    and together stay within the pixel limit."""
    size = tuple(calib.image_size)
    sizes = {}
    for _, path in sorted(rig.files.items()):
        sizes[path] = photo_size(path)
    first = sizes[rig.files[min(rig.files)]]
    limits.check_total_pixels(rig.path, sum(w * h for w, h in sizes.values()), len(sizes), "photos")
    for path, this in sizes.items():
        if this != first:
            raise InputError(
                path,
                f"image is {this[0]}x{this[1]}, the others {first[0]}x{first[1]} (mixed image "
                "sizes)",
            )
    if first != size:
        raise InputError(
            rig.files[min(rig.files)],
            f"images are {first[0]}x{first[1]}, the calibration is for {size[0]}x{size[1]}",
        )


def _view_intrinsics(rig: Rig, camera: CameraGrid, v: int, h: int) -> np.ndarray:
    """K [3, 3] of rectified view (v, h); a measured stage position off the nominal grid is
    compensated exactly at the focus distance."""
    Kv = camera.K(v, h).copy()
    if rig.positions_m is not None and math.isfinite(camera.focus_distance_m):
        nx = (h - (rig.cols - 1) / 2) * camera.baseline_m[0]
        ny = (v - (rig.rows - 1) / 2) * camera.baseline_m[1]
        px, py = rig.positions_m[(v, h)]
        x0 = np.mean([p[0] for p in rig.positions_m.values()])
        y0 = np.mean([p[1] for p in rig.positions_m.values()])
        Kv[0, 2] += camera.focal_length_px * ((px - x0) - nx) / camera.focus_distance_m
        Kv[1, 2] += camera.focal_length_px * ((py - y0) - ny) / camera.focus_distance_m
    return Kv


def _qa(writer, kept: dict, camera: CameraGrid, rig: Rig) -> dict:
    """:func:`qa_residuals` of the centre view and its right and lower neighbours (read back
    from the file where a resumed ingest wrote them before), warning above 0.1 px."""
    cv, ch = camera.center_view
    for vh in ((cv, ch), (cv, ch + 1), (cv + 1, ch)):
        if vh not in kept and 0 <= vh[0] < camera.V and 0 <= vh[1] < camera.H:
            kept[vh] = writer.read_view(*vh)
    qa = qa_residuals(kept, camera)
    for name, values in qa.items():
        if abs(values["median_px"]) > 0.1:
            warnings.warn(
                f"{rig.path}: residual {name.replace('_', ' ')} is {values['median_px']:+.2f} "
                "px; check the calibration and the stage-board images"
            )
    return qa


def ingest(
    rig_path: str, out: str, calibration: str | None = None, overwrite: bool = False, on_view=None
) -> tuple[str, dict]:
    """Rectify a gantry capture into ``out`` (lfsynth HDF5); returns (path, provenance)."""
    import cv2

    rig = load_rig(rig_path)
    job = LightFieldJob(
        out,
        inputs=[
            rig.path,
            calibration,
            rig.calibration_file,
            rig.calibration_folder,
            *rig.files.values(),
        ],
        overwrite=overwrite,
        command="capture gantry",
    )
    calib = _calibration(rig, calibration)
    _check_photo_sizes(rig, calib)
    camera, rotation, info = estimate_rig(rig, calib)
    K, dist = np.asarray(calib.K, float), np.asarray(calib.dist, float)
    provenance = {
        "format": "gantry",
        "source": rig.path,
        "calibration": calib.__dict__,
        "rig": {"rows": rig.rows, "cols": rig.cols, "step_m": list(rig.step_m), "order": rig.order},
        **info,
    }
    job.provenance.update(provenance)
    kept = {}
    cv, ch = camera.center_view
    first_photo = read_photo(rig.files[min(rig.files)], rig.encoding)
    linear = first_photo.encoding == Encoding.LINEAR
    provenance["encoding"] = str(first_photo.encoding)
    provenance["bit_depth"] = int(first_photo.image.dtype.itemsize * 8)
    job.provenance.update(provenance)
    with job.writer(
        camera,
        source="gantry",
        scene=os.path.splitext(os.path.basename(rig.path))[0],
        category="capture",
        linear_dtype=np.float32 if linear else None,
    ) as writer:
        for v, h in writer.pending():
            photo = read_photo(rig.files[(v, h)], rig.encoding)
            if photo.encoding != first_photo.encoding:
                raise InputError(
                    rig.files[(v, h)],
                    f"is {photo.encoding}-encoded ({photo.image.dtype}), the first photo "
                    f"{first_photo.encoding} ({first_photo.image.dtype}); set [images] encoding",
                )
            raw = photo.linear() if linear else photo.image
            map_x, map_y = cv2.initUndistortRectifyMap(
                K,
                dist,
                rotation,
                _view_intrinsics(rig, camera, v, h),
                (camera.width, camera.height),
                cv2.CV_32FC1,
            )
            view = cv2.remap(raw, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
            if linear:  # rectified in linear light; /views is its sRGB encoding
                rectified, view = view, srgb_from_linear(view)
                writer.write_view(v, h, view, linear=rectified)
            else:
                view = to_uint8(view, rig.files[(v, h)])
                writer.write_view(v, h, view)
            if (v, h) in ((cv, ch), (cv, ch + 1), (cv + 1, ch)):
                kept[(v, h)] = view
            if on_view is not None:
                on_view(v, h)
        provenance["qa"] = _qa(writer, kept, camera, rig)
        job.provenance["qa"] = provenance["qa"]
    return job.out, provenance
