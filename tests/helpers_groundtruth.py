"""What tests/test_groundtruth_register.py measures with: registered ground truth against the
renderer's ground truth, the simulated scan holes, and the pose against the true one."""

from __future__ import annotations

import numpy as np

from lfsynth.core.lightfield import LightField
from lfsynth.groundtruth.pose import project


def compare_depth(lf_path, out_path, truth, names):
    """Per-pixel comparison with the renderer's GT over all views. Surface pixels: the truth
    sees a scanned object there, and not inside a simulated scan hole (no data to register)."""
    stats = {"valid": 0, "surface": 0, "rel": [], "inside_2sigma": []}
    with LightField(lf_path) as a, LightField(out_path) as b:
        labels = [k for k, v in a.label_names.items() if v in names]
        for v, h in a.camera.views():
            true = a.gt("depth", v, h)
            surface = np.isin(a.gt("labels", v, h), labels) & np.isfinite(true)
            ys, xs = np.nonzero(surface)
            world = a.camera.back_project(np.stack([xs, ys], 1).astype(float), true[ys, xs], v, h)
            for centre in truth.get("holes_world", []):
                inside = np.linalg.norm(world - centre, axis=1) < truth["hole_radius_m"]
                surface[ys[inside], xs[inside]] = False
            valid = b.gt("valid", v, h) & surface
            err = np.abs(b.gt("depth", v, h)[valid] - true[valid])
            stats["valid"] += valid.sum()
            stats["surface"] += surface.sum()
            stats["rel"].append(err / true[valid])
            stats["inside_2sigma"].append(err <= 2 * b.gt("depth_sigma", v, h)[valid])
    rel, inside = np.concatenate(stats["rel"]), np.concatenate(stats["inside_2sigma"])
    return (
        stats["valid"] / stats["surface"],
        float(np.median(rel)),
        float(inside.mean()),
        float(np.max(rel)),
    )


def hole_pixels(lf_path, truth):
    """bool [Y, X] centre-view pixels well inside the simulated scan holes."""
    with LightField(lf_path) as lf:
        cam = lf.camera
        cv, ch = cam.center_view
        true = lf.gt("depth", cv, ch)
    centres = np.array(truth["holes_world"])
    pixels, z = cam.project(centres, cv, ch)
    ys, xs = np.mgrid[0 : cam.height, 0 : cam.width]
    mask = np.zeros(true.shape, bool)
    for (x0, y0), zz in zip(pixels, z):
        r = 0.6 * truth["hole_radius_m"] * cam.focal_length_px / zz
        mask |= ((xs - x0) ** 2 + (ys - y0) ** 2 < r**2) & (np.abs(true - zz) < 0.01)
    return mask


def reprojection_offsets(lf_path, center_from_scan, true_pose):
    """float64 [N, 2] px: where ``center_from_scan`` projects the visible scanned surface of the
    centre view (true points taken to the scan frame by ``true_pose``) minus its true pixels."""
    with LightField(lf_path) as lf:
        cam = lf.camera
        cv, ch = cam.center_view
        depth = lf.gt("depth", cv, ch)
        ys, xs = np.nonzero(np.isfinite(depth) & (lf.gt("labels", cv, ch) > 1))
    center_from_world = np.linalg.inv(cam.world_from_camera(cv, ch))
    world = cam.back_project(np.stack([xs, ys], 1).astype(float), depth[ys, xs], cv, ch)
    scan_from_center = np.linalg.inv(true_pose)
    scan_points = (
        world @ center_from_world[:3, :3].T + center_from_world[:3, 3]
    ) @ scan_from_center[:3, :3].T + scan_from_center[:3, 3]
    return project(scan_points, center_from_scan, cam.K(cv, ch)) - np.stack([xs, ys], 1)
