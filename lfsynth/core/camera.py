"""The camera-grid model: a regular V×H grid of pinhole views with parallel optical axes.

Conventions (docs/conventions.md):

* Views are indexed ``(v, h)``: ``v`` is the row and grows downward, ``h`` the column and grows
  rightward; the centre is ``(cv, ch) = ((V-1)/2, (H-1)/2)``.
* Camera frames follow OpenCV: x right, y down, z forward (the viewing direction). Transforms are
  4×4 float64 matrices named ``a_from_b`` (they map coordinates in frame b to frame a).
* View ``(v, h)`` sits ``(h-ch)*bx`` to the right of and ``(v-cv)*by`` below the centre camera and
  shares its orientation. Zero disparity at the focus distance ``Zf`` comes from shifting each
  view's principal point, never from rotating cameras.
* Pixel coordinates are OpenCV's: the centre of pixel (0, 0) is at 0.0. Points are returned as
  ``(x, y)`` pairs (column, row) where they feed ``K``; image arrays are indexed ``[y, x]``.
* Disparity is in pixels per horizontal view step, positive in front of the focus plane:
  ``d = f_px * bx * (1/Z - 1/Zf)`` with ``Z`` the planar (camera-z) depth in metres. A point seen
  at centre-view pixel ``(y, x)`` appears in view ``(v, h)`` at
  ``(y - d*(by/bx)*(v-cv), x - d*(h-ch))``; with the usual square grid ``by == bx``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import shown

#: Sensor size assumed when a format gives only a focal length in pixels (HCI 2013, Stanford).
NOMINAL_SENSOR_MM = 35.0


def _identity() -> np.ndarray:
    return np.eye(4)


def _pair_of_ints(value, name: str, order: str) -> tuple[int, int]:
    """``value`` as two positive integers; ValueError naming ``name`` for anything else (3.5,
    "a", -1)."""
    try:
        items = [float(n) for n in np.asarray(value, dtype=object).ravel()]
    except (TypeError, ValueError):
        items = []
    if len(items) != 2 or not all(math.isfinite(n) and n.is_integer() and n >= 1 for n in items):
        raise ValueError(f"{name} must be two positive integers {order}, got {shown(value)}")
    return int(items[0]), int(items[1])


def apply_linear(matrix: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """``matrix`` [3, 3] applied to ``vectors`` float [..., 3] (``vectors @ matrix.T``), without
    BLAS: OpenBLAS's threads, once woken by a large product, spin for about 0.1 s and take the
    cores that a renderer or a second ground-truth thread is using."""
    return np.einsum("ij,...j->...i", matrix, vectors)


@dataclass(frozen=True, eq=False)
class CameraGrid:
    """A V×H grid of parallel pinhole cameras.

    Attributes:
        grid: ``(V, H)`` number of view rows and columns.
        resolution: ``(Y, X)`` image height and width in pixels.
        baseline_m: ``(bx, by)`` distance between neighbouring views in metres, horizontal and
            vertical.
        focal_length_mm: focal length in millimetres.
        sensor_size_mm: sensor size in millimetres along the larger image side.
        focus_distance_m: distance of the zero-disparity plane in metres; ``math.inf`` allowed.
        world_from_center: 4×4 float64 pose of the centre camera (OpenCV camera frame).
    """

    grid: tuple[int, int] = (9, 9)
    resolution: tuple[int, int] = (512, 512)
    baseline_m: tuple[float, float] = (0.05, 0.05)
    focal_length_mm: float = 50.0
    sensor_size_mm: float = 36.0
    focus_distance_m: float = math.inf
    world_from_center: np.ndarray = field(default_factory=_identity)

    def __post_init__(self) -> None:
        grid = _pair_of_ints(self.grid, "grid", "(V, H)")
        resolution = _pair_of_ints(self.resolution, "resolution", "(Y, X)")
        baseline = tuple(
            float(b) for b in np.broadcast_to(np.asarray(self.baseline_m, float), (2,))
        )
        pose = np.array(self.world_from_center, dtype=np.float64)
        if grid[0] * grid[1] > limits.MAX_VIEWS:
            raise ValueError(
                f"grid {grid[0]}x{grid[1]} (rows x columns) is {grid[0] * grid[1]} views, "
                f"more than the limit of {limits.MAX_VIEWS} (see --max-views)"
            )
        if resolution[0] * resolution[1] > limits.MAX_PIXELS:
            raise ValueError(
                f"views of {resolution[0]}x{resolution[1]} px (height x width) are "
                f"{resolution[0] * resolution[1] / 1e6:.0f} MP each, "
                f"more than the limit of {limits.MAX_PIXELS / 1e6:.0f} MP (see --max-pixels)"
            )
        if not all(math.isfinite(b) and b >= 0 for b in baseline):
            raise ValueError(f"baseline_m must be finite and >= 0, got {self.baseline_m}")
        for name in ("focal_length_mm", "sensor_size_mm"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        zf = float(self.focus_distance_m)
        if not zf > 0:  # also rejects NaN
            raise ValueError(f"focus_distance_m must be > 0 (inf allowed), got {zf}")
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError("world_from_center must be a finite 4x4 matrix")
        if not np.allclose(pose[3], [0, 0, 0, 1]) or not np.allclose(
            pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-6
        ):
            raise ValueError("world_from_center must be a rigid transform (rotation + translation)")
        pose.setflags(write=False)
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "baseline_m", baseline)
        object.__setattr__(self, "focal_length_mm", float(self.focal_length_mm))
        object.__setattr__(self, "sensor_size_mm", float(self.sensor_size_mm))
        object.__setattr__(self, "focus_distance_m", zf)
        object.__setattr__(self, "world_from_center", pose)

    # ----- sizes and centre -------------------------------------------------------------------
    @property
    def V(self) -> int:
        """Number of view rows."""
        return self.grid[0]

    @property
    def H(self) -> int:
        """Number of view columns."""
        return self.grid[1]

    @property
    def height(self) -> int:
        """Image height Y in pixels."""
        return self.resolution[0]

    @property
    def width(self) -> int:
        """Image width X in pixels."""
        return self.resolution[1]

    @property
    def center(self) -> tuple[float, float]:
        """``(cv, ch)``: the centre of the grid in view-index units (half-integers for even
        grids)."""
        return ((self.V - 1) / 2.0, (self.H - 1) / 2.0)

    @property
    def center_view(self) -> tuple[int, int]:
        """The view nearest the grid centre, ``(V//2, H//2)``; exact for odd grids."""
        return (self.V // 2, self.H // 2)

    def views(self) -> list[tuple[int, int]]:
        """All view indices ``(v, h)`` in row-major order (HCI file order ``NNN = v*H + h``)."""
        return [(v, h) for v in range(self.V) for h in range(self.H)]

    # ----- intrinsics -------------------------------------------------------------------------
    @property
    def focal_length_px(self) -> float:
        """Focal length in pixels: ``focal_length_mm * max(X, Y) / sensor_size_mm``."""
        return self.focal_length_mm * max(self.resolution) / self.sensor_size_mm

    @property
    def disparity_offset_px(self) -> tuple[float, float]:
        """Principal-point shift per view step ``(f_px*bx/Zf, f_px*by/Zf)`` in pixels (0 for
        Zf=inf)."""
        f, zf = self.focal_length_px, self.focus_distance_m
        return (f * self.baseline_m[0] / zf, f * self.baseline_m[1] / zf)

    def K(self, v: float, h: float) -> np.ndarray:
        """Intrinsic matrix of view ``(v, h)``: float64 [3, 3], OpenCV pixel convention."""
        f = self.focal_length_px
        (cv, ch), (ox, oy) = self.center, self.disparity_offset_px
        cx = (self.width - 1) / 2.0 + ox * (h - ch)
        cy = (self.height - 1) / 2.0 + oy * (v - cv)
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    def Ks(self) -> np.ndarray:
        """Intrinsics of all views: float64 [V, H, 3, 3]."""
        return np.array([[self.K(v, h) for h in range(self.H)] for v in range(self.V)])

    # ----- extrinsics -------------------------------------------------------------------------
    def center_from_camera(self, v: float, h: float) -> np.ndarray:
        """Pose of view ``(v, h)`` in the centre camera's frame: float64 [4, 4], a pure
        translation."""
        cv, ch = self.center
        pose = np.eye(4)
        pose[0, 3] = (h - ch) * self.baseline_m[0]
        pose[1, 3] = (v - cv) * self.baseline_m[1]
        return pose

    def world_from_camera(self, v: float, h: float) -> np.ndarray:
        """Pose of view ``(v, h)`` in the world: float64 [4, 4] (OpenCV camera frame)."""
        return self.world_from_center @ self.center_from_camera(v, h)

    def camera_from_world(self, v: float, h: float) -> np.ndarray:
        """Inverse of :meth:`world_from_camera`: float64 [4, 4], computed as the rigid inverse
        ``[Rᵀ, -Rᵀt]`` (no LAPACK call: OpenBLAS's threads, once woken, spin for about 0.1 s)."""
        pose = self.world_from_camera(v, h)
        out = np.eye(4)
        out[:3, :3] = pose[:3, :3].T
        out[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
        return out

    def world_from_cameras(self) -> np.ndarray:
        """Poses of all views: float64 [V, H, 4, 4]."""
        return np.array(
            [[self.world_from_camera(v, h) for h in range(self.H)] for v in range(self.V)]
        )

    # ----- depth and disparity ----------------------------------------------------------------
    def disparity_from_depth(self, depth, axis: str = "h"):
        """Disparity (px per view step) from planar depth (m): ``f_px*b*(1/Z - 1/Zf)``.

        ``axis`` picks the baseline: ``"h"`` (bx, the stored disparity) or ``"v"`` (by).
        NaN depth stays NaN; ``Z = inf`` gives ``-f_px*b/Zf``.
        """
        b = self.baseline_m[0 if axis == "h" else 1]
        with np.errstate(divide="ignore"):
            return (
                self.focal_length_px
                * b
                * (1.0 / np.asarray(depth, dtype=np.float64) - 1.0 / self.focus_distance_m)
            )

    def depth_from_disparity(self, disparity, axis: str = "h"):
        """Planar depth (m) from disparity (px per view step); the inverse of disparity_from_depth.

        Disparities at or beyond the infinite-depth value (``<= -f_px*b/Zf``) have no point in front
        of the camera: they give ``inf`` at equality and NaN beyond it.
        """
        b = self.baseline_m[0 if axis == "h" else 1]
        inv = (
            np.asarray(disparity, dtype=np.float64) / (self.focal_length_px * b)
            + 1.0 / self.focus_distance_m
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(inv < 0, np.nan, 1.0 / inv)

    # ----- projection -------------------------------------------------------------------------
    def project(self, points_world, v: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Project world points into view ``(v, h)``.

        Args:
            points_world: float [..., 3] points in world coordinates (m).
        Returns:
            ``(pixels_xy, depth)``: float64 [..., 2] pixel coordinates ``(x, y)`` (OpenCV
            convention) and float64 [...] planar depth (m). Points behind the camera get NaN pixels.
        """
        p = np.asarray(points_world, dtype=np.float64)
        camera_from_world = self.camera_from_world(v, h)
        pc = apply_linear(camera_from_world[:3, :3], p) + camera_from_world[:3, 3]
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uvw = apply_linear(self.K(v, h), pc)
            xy = uvw[..., :2] / uvw[..., 2:3]
        xy[z <= 0] = np.nan
        return xy, z

    def back_project(self, pixels_xy, depth, v: float, h: float) -> np.ndarray:
        """World points (float64 [..., 3], m) seen at ``pixels_xy`` [..., 2] with planar
        ``depth`` [...]."""
        xy = np.asarray(pixels_xy, dtype=np.float64)
        z = np.asarray(depth, dtype=np.float64)
        k = self.K(v, h)
        pc = np.stack(
            [(xy[..., 0] - k[0, 2]) / k[0, 0] * z, (xy[..., 1] - k[1, 2]) / k[1, 1] * z, z], axis=-1
        )
        pose = self.world_from_camera(v, h)
        return apply_linear(pose[:3, :3], pc) + pose[:3, 3]

    def pixel_rays(self, v: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Rays through every pixel centre of view ``(v, h)``, in world coordinates.

        Returns:
            ``(origin, directions)``: float64 [3] camera centre and float64 [Y, X, 3] directions
            scaled so that one unit along a ray is one metre of planar depth (camera-z = 1).
        """
        k = self.K(v, h)
        ys, xs = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        dirs = np.stack(
            [(xs - k[0, 2]) / k[0, 0], (ys - k[1, 2]) / k[1, 1], np.ones_like(xs)], axis=-1
        )
        pose = self.world_from_camera(v, h)
        return pose[:3, 3].copy(), apply_linear(pose[:3, :3], dirs)

    # ----- renderer parameters ----------------------------------------------------------------
    def blender_shift(self, v: float, h: float) -> tuple[float, float]:
        """Blender camera ``(shift_x, shift_y)`` for view ``(v, h)`` (fractions of the larger side).

        Blender (sensor_fit AUTO) puts the principal point at ``cx = X/2 - shift_x*S``,
        ``cy = Y/2 + shift_y*S`` in corner-origin pixels, ``S = max(X, Y)``.
        """
        k, s = self.K(v, h), max(self.resolution)
        cx, cy = k[0, 2] + 0.5, k[1, 2] + 0.5
        return ((self.width / 2.0 - cx) / s, (cy - self.height / 2.0) / s)

    def mitsuba_principal_point_offset(self, v: float, h: float) -> tuple[float, float]:
        """Mitsuba perspective sensor ``(principal_point_offset_x, _y)`` for view ``(v, h)``.

        Mitsuba puts the principal point at ``cx = X*(0.5 - offset_x)``, ``cy = Y*(0.5 - offset_y)``
        in corner-origin pixels.
        """
        k = self.K(v, h)
        return (0.5 - (k[0, 2] + 0.5) / self.width, 0.5 - (k[1, 2] + 0.5) / self.height)

    def fov_deg(self, axis: str = "x") -> float:
        """Full field of view in degrees along ``"x"``, ``"y"``, or the ``"larger"`` side."""
        n = {"x": self.width, "y": self.height, "larger": max(self.resolution)}[axis]
        return math.degrees(2.0 * math.atan(n / (2.0 * self.focal_length_px)))

    def fit_disparity(self, z_near: float, z_far: float, d_near: float, d_far: float) -> CameraGrid:
        """A copy whose baseline and focus map planar depths ``z_near`` → ``d_near`` px and
        ``z_far`` → ``d_far`` px (d_near > d_far; both axes get the same baseline).

        Solves ``f_px * b * (1/z - 1/Zf) = d`` for ``b`` and ``Zf``; a focus beyond infinity
        (``d_far > 0`` too large to reach) raises ValueError.
        """
        if not (0 < z_near < z_far) or not d_near > d_far:
            raise ValueError(
                f"need 0 < z_near < z_far and d_near > d_far, got z {z_near}..{z_far}, d "
                f"{d_near}..{d_far}"
            )
        b = (d_near - d_far) / (self.focal_length_px * (1.0 / z_near - 1.0 / z_far))
        inv_focus = 1.0 / z_near - d_near / (self.focal_length_px * b)
        if inv_focus < -1e-12:
            raise ValueError(
                f"disparities {d_near}..{d_far} px at {z_near}..{z_far} m need a focus "
                "beyond infinity"
            )
        return self.replace(
            baseline_m=(b, b), focus_distance_m=math.inf if inv_focus <= 1e-12 else 1.0 / inv_focus
        )

    # ----- comparison and serialisation -------------------------------------------------------
    def replace(self, **changes) -> CameraGrid:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)

    def isclose(self, other: CameraGrid, rtol: float = 1e-9, atol: float = 1e-12) -> bool:
        """True when both models describe the same cameras to within floating-point tolerance."""
        return (
            self.grid == other.grid
            and self.resolution == other.resolution
            and np.allclose(self.baseline_m, other.baseline_m, rtol=rtol, atol=atol)
            and math.isclose(self.focal_length_px, other.focal_length_px, rel_tol=rtol)
            and (
                self.focus_distance_m == other.focus_distance_m
                or math.isclose(self.focus_distance_m, other.focus_distance_m, rel_tol=rtol)
            )
            and np.allclose(self.world_from_center, other.world_from_center, rtol=rtol, atol=1e-9)
        )

    def to_attrs(self) -> dict:
        """The ``/camera`` group attributes of the HDF5 format (docs/format.md)."""
        return {
            "grid": np.array(self.grid, dtype=np.int64),
            "resolution": np.array(self.resolution, dtype=np.int64),
            "baseline_m": np.array(self.baseline_m, dtype=np.float64),
            "focal_length_px": self.focal_length_px,
            "focal_length_mm": self.focal_length_mm,
            "sensor_size_mm": self.sensor_size_mm,
            "focus_distance_m": self.focus_distance_m,
            "disparity_offset_px": np.array(self.disparity_offset_px, dtype=np.float64),
            "world_from_center": np.array(self.world_from_center),
        }

    @classmethod
    def from_attrs(cls, attrs: Mapping) -> CameraGrid:
        """Inverse of :meth:`to_attrs`; raises KeyError for a missing attribute and ValueError
        (naming the attribute) for one of the wrong type or shape."""

        def numbers(name: str, shape: tuple) -> np.ndarray:
            value = np.asarray(attrs[name])
            if value.dtype.kind not in "iuf" or value.shape != shape:
                raise ValueError(
                    f"{name} is {shown(value)}, expected "
                    f"{'a number' if shape == () else f'numbers of shape {shape}'}"
                )
            return value.astype(np.float64)

        grid, resolution = numbers("grid", (2,)), numbers("resolution", (2,))
        return cls(
            grid=_pair_of_ints(grid, "grid", "(V, H)"),
            resolution=_pair_of_ints(resolution, "resolution", "(Y, X)"),
            baseline_m=tuple(numbers("baseline_m", (2,)).tolist()),
            focal_length_mm=float(numbers("focal_length_mm", ())),
            sensor_size_mm=float(numbers("sensor_size_mm", ())),
            focus_distance_m=float(numbers("focus_distance_m", ())),
            world_from_center=numbers("world_from_center", (4, 4)),
        )

    # ----- HCI 2016 parameters.cfg ------------------------------------------------------------
    @classmethod
    def from_hci2016(cls, params: Mapping[str, float]) -> CameraGrid:
        """From the numeric ``parameters.cfg`` values of the HCI 4D benchmark (flat mapping).

        Needs focal_length_mm, image_resolution_x_px, image_resolution_y_px, sensor_size_mm,
        num_cams_x, num_cams_y, baseline_mm, focus_distance_m; the centre pose keys
        ``center_cam_{x,y,z}_m`` and ``center_cam_{rx,ry,rz}_rad`` (a Blender camera's location
        and XYZ Euler angles) default to 0.
        """
        b = float(params["baseline_mm"]) / 1000.0
        pose = world_from_center_from_blender(
            [float(params.get(f"center_cam_{a}_m", 0.0)) for a in "xyz"],
            [float(params.get(f"center_cam_r{a}_rad", 0.0)) for a in "xyz"],
        )
        return cls(
            grid=(int(params["num_cams_y"]), int(params["num_cams_x"])),
            resolution=(int(params["image_resolution_y_px"]), int(params["image_resolution_x_px"])),
            baseline_m=(b, b),
            focal_length_mm=float(params["focal_length_mm"]),
            sensor_size_mm=float(params["sensor_size_mm"]),
            focus_distance_m=float(params["focus_distance_m"]),
            world_from_center=pose,
        )

    def to_hci2016(self) -> dict[str, float]:
        """The numeric ``parameters.cfg`` values (flat mapping), including ``offset`` in pixels.

        Raises ValueError when the grid's baselines differ (the format has one baseline).
        """
        bx, by = self.baseline_m
        if self.V > 1 and self.H > 1 and not math.isclose(bx, by, rel_tol=1e-9):
            raise ValueError(f"HCI 2016 needs one baseline for both axes, got bx={bx} m, by={by} m")
        location, euler = blender_from_world_from_center(self.world_from_center)
        return {
            "focal_length_mm": self.focal_length_mm,
            "image_resolution_x_px": self.width,
            "image_resolution_y_px": self.height,
            "sensor_size_mm": self.sensor_size_mm,
            "num_cams_x": self.H,
            "num_cams_y": self.V,
            "baseline_mm": (bx if self.H > 1 else by) * 1000.0,
            "focus_distance_m": self.focus_distance_m,
            "center_cam_x_m": location[0],
            "center_cam_y_m": location[1],
            "center_cam_z_m": location[2],
            "center_cam_rx_rad": euler[0],
            "center_cam_ry_rad": euler[1],
            "center_cam_rz_rad": euler[2],
            "offset": self.disparity_offset_px[0],
        }

    # ----- HCI 2013 lf.h5 attributes ----------------------------------------------------------
    @classmethod
    def from_hci2013(cls, attrs: Mapping[str, float]) -> CameraGrid:
        """From the root attributes of an HCI 2013 ``lf.h5``.

        Standard variant: ``d = dH*focalLength/Z - shift`` (focalLength in pixels). Variant with a
        ``camDistance`` attribute: focalLength is the horizontal field of view in radians and
        ``d = dH*xRes/(2*tan(fov/2)) * (1/Z - 1/camDistance)``. The format has no sensor size;
        :data:`NOMINAL_SENSOR_MM` is assumed, which changes nothing in pixel units.
        """
        x_res, y_res = int(attrs["xRes"]), int(attrs["yRes"])
        bx, by = float(attrs["dH"]), float(attrs.get("dV", attrs["dH"]))
        if "camDistance" in attrs:
            f_px = x_res / (2.0 * math.tan(float(attrs["focalLength"]) / 2.0))
            zf = float(attrs["camDistance"])
        else:
            f_px = float(attrs["focalLength"])
            shift = float(attrs.get("shift", 0.0))
            zf = math.inf if shift == 0 else f_px * bx / shift
        return cls(
            grid=(int(attrs["vRes"]), int(attrs["hRes"])),
            resolution=(y_res, x_res),
            baseline_m=(abs(bx), abs(by)),
            focal_length_mm=f_px * NOMINAL_SENSOR_MM / max(x_res, y_res),
            sensor_size_mm=NOMINAL_SENSOR_MM,
            focus_distance_m=zf,
        )

    def to_hci2013(self) -> dict[str, float]:
        """Root attributes of an HCI 2013 ``lf.h5`` in the standard (focal length in px) variant."""
        return {
            "yRes": self.height,
            "xRes": self.width,
            "vRes": self.V,
            "hRes": self.H,
            "focalLength": self.focal_length_px,
            "dH": self.baseline_m[0],
            "dV": self.baseline_m[1],
            "shift": self.disparity_offset_px[0],
        }


# ----- Blender camera poses -----------------------------------------------------------------------
#: OpenCV camera frame (x right, y down, z forward) from Blender camera frame (x right, y up,
#: -z forward).
BLENDER_FROM_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])


def rotation_xyz_rad(euler_xyz) -> np.ndarray:
    """float64 [3, 3] rotation by XYZ Euler angles in radians (x first, then y, then z), as
    Blender's ``rotation_euler`` in mode ``XYZ``."""
    rx, ry, rz = (float(a) for a in euler_xyz)
    cx, sx, cy, sy, cz, sz = (
        math.cos(rx),
        math.sin(rx),
        math.cos(ry),
        math.sin(ry),
        math.cos(rz),
        math.sin(rz),
    )
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rot_z @ rot_y @ rot_x


def world_from_center_from_blender(location, euler_xyz) -> np.ndarray:
    """World pose (OpenCV camera frame) of a Blender camera at ``location`` (m) with XYZ Euler
    angles (rad)."""
    world_from_blender = np.eye(4)
    world_from_blender[:3, :3] = rotation_xyz_rad(euler_xyz)
    world_from_blender[:3, 3] = [float(c) for c in location]
    return world_from_blender @ BLENDER_FROM_OPENCV


def blender_from_world_from_center(world_from_center) -> tuple[list[float], list[float]]:
    """Inverse of :func:`world_from_center_from_blender`: ``(location, euler_xyz)``."""
    world_from_blender = np.asarray(world_from_center, dtype=np.float64) @ BLENDER_FROM_OPENCV
    r = world_from_blender[:3, :3]
    ry = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    rx = math.atan2(r[2, 1], r[2, 2])
    rz = math.atan2(r[1, 0], r[0, 0])
    return world_from_blender[:3, 3].tolist(), [rx, ry, rz]
