"""The HCI 4D benchmark toolkit's scores of an HCI 2016 folder, computed independently of lfsynth.

Written from the toolkit's published behaviour (its evaluation of a submission, as
docs/estimators.md, "The benchmark protocol", states it), not from lfsynth's code: the folder
is read as the toolkit reads it (``parameters.cfg`` by ``configparser``, PFM and PNG files by
OpenCV's readers, masks by their file names at the resolution each metric is scored at, a
missing mask failing the scene), the estimate brought to high resolution by
``scipy.ndimage.zoom(est, 10.0, order=0)``, derivatives for bumpiness by scikit-image's Scharr
filters, and NaN and inf as plain IEEE arithmetic leaves them. Nothing here imports lfsynth.

The folder is taken for the stratified scene its cfg's ``[meta] stratified``, its own name or its
cfg's ``[meta] scene`` names (what the toolkit would do with the folder named so), else for a
photorealistic scene.
"""

from __future__ import annotations

import configparser
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage, signal
from skimage.filters import scharr_h, scharr_v

HIGH = 10.0
STRATIFIED = ("backgammon", "dots", "pyramids", "stripes")
STRATIFIED_HIGH_GENERAL = ("backgammon", "dots", "stripes")


class Folder:
    """An HCI 2016 scene folder as the toolkit reads it."""

    def __init__(self, path):
        self.path = Path(path)
        cfg = configparser.ConfigParser()
        cfg.read(self.path / "parameters.cfg")
        self.width = int(cfg.get("intrinsics", "image_resolution_x_px"))
        self.height = int(cfg.get("intrinsics", "image_resolution_y_px"))
        self.focal_mm = float(cfg.get("intrinsics", "focal_length_mm"))
        self.sensor_mm = float(cfg.get("intrinsics", "sensor_size_mm"))
        self.baseline_mm = float(cfg.get("extrinsics", "baseline_mm"))
        self.focus_m = float(cfg.get("extrinsics", "focus_distance_m"))
        named = [cfg.get("meta", "stratified", fallback=""), self.path.name]
        named.append(cfg.get("meta", "scene", fallback=""))
        self.kind = next((n for n in named if n in STRATIFIED), "")

    def pfm(self, name: str) -> np.ndarray:
        return cv2.imread(str(self.path / name), cv2.IMREAD_UNCHANGED)

    def gt(self, scale: float) -> np.ndarray:
        return self.pfm("gt_disp_lowres.pfm" if scale == 1 else "gt_disp_highres.pfm")

    def mask(self, name: str, scale: float, binary: bool = True) -> np.ndarray:
        path = self.path / f"{name}_{'lowres' if scale == 1 else 'highres'}.png"
        if not path.is_file():
            raise FileNotFoundError(path)
        data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        data = data if data.ndim == 2 else data[..., 0]
        return data != 0 if binary else data

    def has_mask(self, name: str, scale: float) -> bool:
        return (self.path / f"{name}_{'lowres' if scale == 1 else 'highres'}.png").is_file()

    def border(self, scale: float) -> np.ndarray:
        off = int(15 * scale)
        h, w = int(self.height * scale), int(self.width * scale)
        mask = np.zeros((h, w), bool)
        mask[off : h - off, off : w - off] = True
        return mask

    def depth(self, disparity: np.ndarray) -> np.ndarray:
        q = self.baseline_mm * self.focal_mm * max(self.width, self.height)
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / (1000.0 * self.sensor_mm * disparity / q + 1.0 / self.focus_m)


def _pct(flags, mask) -> float:
    n = int(mask.sum())
    return 100.0 * int((flags & mask).sum()) / n if n else float("nan")


def badpix(algo, gt, mask, t):
    with np.errstate(invalid="ignore"):
        return _pct(np.abs(gt - algo) > t, mask)


def mse(algo, gt, mask):
    keep = mask & np.isfinite(algo) & np.isfinite(gt)
    return 100.0 * float(np.mean((gt[keep] - algo[keep]) ** 2)) if keep.any() else float("nan")


def q25(algo, gt, mask):
    with np.errstate(invalid="ignore"):
        e = 100.0 * np.abs(gt - algo)
    values = np.sort(e[mask & np.isfinite(e) & np.isfinite(algo)])
    return float(values[int(values.size * 25 / 100.0)]) if values.size else float("nan")


def bumpiness(algo, gt, mask):
    diff = (algo - gt).astype(np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        dx, dy = scharr_v(diff), scharr_h(diff)
        norm = np.sqrt(
            scharr_v(dx) ** 2 + scharr_h(dx) ** 2 + scharr_h(dy) ** 2 + scharr_v(dy) ** 2
        )
        b = np.clip(norm, 0.0, 0.05)
    keep = mask & np.isfinite(b)
    return 100.0 * float(b[keep].sum()) / int(keep.sum()) if keep.any() else float("nan")


def normals(folder: Folder, depth: np.ndarray) -> np.ndarray:
    h, w = depth.shape
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    k = 0.5 * folder.sensor_mm / folder.focal_mm
    points = (cols / (h - 1) * k * depth, rows / (w - 1) * k * depth, depth)
    kernel = np.array([[3.0, 10.0, 3.0], [0.0, 0.0, 0.0], [-3.0, -10.0, -3.0]]) / 64.0
    with np.errstate(invalid="ignore", over="ignore"):
        a = np.stack([signal.convolve2d(p, kernel, "same", "wrap") for p in points], -1)
        b = np.stack([signal.convolve2d(p, kernel.T, "same", "wrap") for p in points], -1)
        c = np.cross(a, b)
        return c / np.linalg.norm(c, axis=-1, keepdims=True)


def mae(folder: Folder, algo, gt, mask):
    with np.errstate(invalid="ignore"):
        cosine = np.sum(normals(folder, folder.depth(algo)) * normals(folder, folder.depth(gt)), -1)
        angle = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    values = angle[mask & np.isfinite(algo) & np.isfinite(angle)]
    return float(np.median(values)) if values.size else float("nan")


def scores(folder_path, estimate: np.ndarray) -> dict[str, float]:
    """Every metric id the toolkit scores for the folder, of the low-resolution ``estimate``
    (float32 [H, W], px)."""
    folder = Folder(folder_path)
    out: dict[str, float] = {}
    for scale in (1.0, HIGH):
        algo = estimate if scale == 1 else ndimage.zoom(estimate, scale, order=0)
        gt = folder.gt(scale)
        border = folder.border(scale)
        general_high = folder.kind in STRATIFIED_HIGH_GENERAL
        if (scale == HIGH) == general_high:
            out["mse_100"] = mse(algo, gt, border)
            for t, key in ((0.01, "badpix_0010"), (0.03, "badpix_0030"), (0.07, "badpix_0070")):
                out[key] = badpix(algo, gt, border, t)
            out["q_25_100"] = q25(algo, gt, border)
        scorer = _STRATIFIED.get(folder.kind, _photorealistic)
        out.update(scorer(folder, algo, gt, border, scale))
    return out


def _photorealistic(folder, algo, gt, border, scale) -> dict:
    out = {}
    if scale == HIGH:
        with np.errstate(invalid="ignore"):
            for name, key, flags in (
                ("mask_discontinuities", "discontinuities_0070", np.abs(gt - algo) > 0.07),
                ("mask_fine_surrounding", "fine_fattening_0150", (gt - algo) < -0.15),
                ("mask_fine", "fine_thinning_0150", (gt - algo) > 0.15),
            ):
                if folder.has_mask(name, scale):
                    out[key] = _pct(flags, folder.mask(name, scale) & border)
        return out
    for name, suffix in (("mask_planes", "planes"), ("mask_smooth_surfaces", "contin_surfaces")):
        if folder.has_mask(name, scale):
            mask = folder.mask(name, scale) & border
            out[f"bumpiness_{suffix}_100_0050"] = bumpiness(algo, gt, mask)
            out[f"mae_{suffix}"] = mae(folder, algo, gt, mask)
    return out


def _backgammon(folder, algo, gt, border, scale) -> dict:
    if scale != HIGH:
        return {}
    fg = gt[:, int(14 * scale)][:, None]
    bg = gt[:, gt.shape[1] - 11][:, None]
    fat = folder.mask("mask_foreground_fattening", scale) & border
    thin = folder.mask("mask_foreground_thinning", scale) & border
    with np.errstate(invalid="ignore"):
        return {
            "backgammon_fattening_0070": _pct(algo > 0.5 * (fg + gt), fat),
            "backgammon_thinning_0070": _pct(algo < 0.5 * (bg + gt), thin),
        }


def _pyramids(folder, algo, gt, border, scale) -> dict:
    if scale != 1:
        return {}
    slanted = (
        folder.mask("mask_sphere_in", scale)
        | folder.mask("mask_sphere_out", scale)
        | folder.mask("mask_pyramids", scale)
    )
    return {
        "bumpiness_slanted_100_0050": bumpiness(algo, gt, slanted & border),
        "bumpiness_parallel_100_0050": bumpiness(
            algo, gt, folder.mask("mask_plane", scale) & border
        ),
    }


def _dots(folder, algo, gt, border, scale) -> dict:
    if scale != HIGH:
        return {}
    out = {"background_mse_100": mse(algo, gt, folder.mask("mask_background", scale) & border)}
    boxes = folder.mask("mask_boxes", scale, binary=False)
    dots = folder.mask("mask_dots_by_size", scale, binary=False)
    box_ids = [b for b in np.unique(boxes) if b != 0]
    n_dots = len([d for d in np.unique(dots) if 0 < d < 9])
    missed = 0
    for box in box_ids:
        for k in range(1, n_dots + 1):
            pixels = (dots == k) & (boxes == box)
            with np.errstate(invalid="ignore"):
                bad = _pct(np.abs(gt - algo) > 0.4, pixels)
            missed += not bad < 50  # NaN (no pixels) or >= 50 %: missed
    total = n_dots * len(box_ids)
    out["missed_dots_50_0400"] = 100.0 * missed / total if total else float("nan")
    return out


def _stripes(folder, algo, gt, border, scale) -> dict:
    if scale != HIGH:
        return {}
    return {
        key: badpix(algo, gt, folder.mask(name, scale) & border, 0.07)
        for name, key in (
            ("mask_low_texture", "low_texture_0070"),
            ("mask_high_contrast", "dark_stripes_0070"),
            ("mask_low_contrast", "bright_stripes_0070"),
        )
    }


_STRATIFIED = {"backgammon": _backgammon, "pyramids": _pyramids, "dots": _dots, "stripes": _stripes}
