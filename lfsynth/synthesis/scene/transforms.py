"""4×4 rigid/similarity transforms for placing objects and cameras (``a_from_b`` names)."""

from __future__ import annotations

import math

import numpy as np

from lfsynth.core.camera import rotation_xyz_rad


def rotation_xyz(rotate_deg) -> np.ndarray:
    """float64 [3, 3] rotation by XYZ Euler angles in degrees (x first, then y, then z)."""
    return rotation_xyz_rad([math.radians(float(a)) for a in rotate_deg])


def transform(translate=(0.0, 0.0, 0.0), rotate_deg=(0.0, 0.0, 0.0), scale=1.0) -> np.ndarray:
    """``world_from_object``: scale (scalar or per axis), then rotate (XYZ Euler, degrees), then
    translate (m)."""
    s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    if not np.all(np.isfinite(s)) or np.any(s == 0):
        raise ValueError(f"scale must be finite and non-zero, got {scale}")
    m = np.eye(4)
    m[:3, :3] = rotation_xyz(rotate_deg) @ np.diag(s)
    m[:3, 3] = np.asarray(translate, dtype=np.float64)
    return m


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``world_from_camera`` of a camera at ``eye`` looking at ``target``, OpenCV frame.

    The camera's z axis points at the target, its y axis (image down) is opposite to ``up``
    projected onto the image plane, x = y × z points to the image right.
    """
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    if np.linalg.norm(z) == 0:
        raise ValueError("look_at: eye and target coincide")
    z /= np.linalg.norm(z)
    y = -(up - np.dot(up, z) * z)
    if np.linalg.norm(y) < 1e-9:
        raise ValueError("look_at: up is parallel to the viewing direction")
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m
