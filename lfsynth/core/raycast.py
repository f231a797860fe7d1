"""The ground-truth ray caster: exact per-pixel depth, normals, labels, materials, edges and the
second depth layer (mirror reflections, glass transmission), on Open3D's RaycastingScene (Embree).

Ground truth never comes from a renderer: this module intersects the camera model's exact
pixel-centre rays (:meth:`lfsynth.core.camera.CameraGrid.pixel_rays`) with the same world-space
triangles the renderers draw. The registration stage reuses it for real scans.

Layer 1 (docs/rendering.md, the ground-truth definitions; :mod:`lfsynth.core.specular`): where the
first hit is a mirror or glass, the specular path is followed to the first opaque surface, and
layer-1 disparity is the EPI slope of that point's image — exactly what a double-orientation
estimator sees, for curved mirrors and thick glass too.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property, lru_cache

import numpy as np

from lfsynth.core import schema
from lfsynth.core.camera import CameraGrid, apply_linear
from lfsynth.core.mesh import TriMesh
from lfsynth.core.specular import FaceTables, layer1

#: Default relative inverse-depth deviation inside a pixel footprint that marks an edge pixel.
EDGE_THRESHOLD = 1e-2
#: Default number of sub-rays per pixel side for the edge test.
EDGE_SUBSAMPLES = 3


class Optics(StrEnum):
    """How light leaves a surface, for layer 1 (lfsynth.core.specular): opaque surfaces end a
    specular path; mirrors reflect; thick glass refracts (a closed mesh); thin panes pass light
    straight."""

    OPAQUE = "opaque"
    MIRROR = "mirror"
    THICK = "thick"
    THIN = "thin"


#: The values of :class:`Optics`, in order.
OPTICS = tuple(o.value for o in Optics)


@dataclass(frozen=True, eq=False)
class Surface:
    """A triangle mesh in world coordinates with its label, material class name and optics.

    ``optics`` is an :class:`Optics` (or its value; default: ``mirror`` for the mirror class,
    ``thin`` for glass, else ``opaque``); ``ior`` the index of refraction of thick glass.
    """

    mesh: TriMesh
    label: int
    material_class: str = "diffuse"
    name: str = ""
    optics: Optics | str = ""
    ior: float = 1.0

    def __post_init__(self):
        if not self.optics:
            object.__setattr__(
                self,
                "optics",
                {"mirror": Optics.MIRROR, "glass": Optics.THIN}.get(
                    self.material_class, Optics.OPAQUE
                ),
            )
        if self.optics not in OPTICS:
            raise ValueError(f"optics must be one of {OPTICS}, got {self.optics!r}")
        object.__setattr__(self, "optics", Optics(self.optics))
        if not (np.isfinite(self.ior) and self.ior > 0):
            raise ValueError(
                f"{self.name or 'surface'}: the index of refraction must be a positive number, "
                f"got {self.ior}"
            )


@dataclass(frozen=True, eq=False)
class Hits:
    """First hits of N rays. Misses have ``t = inf`` and ``surface = -1``.

    Attributes:
        t: float64 [N] hit distance in units of the ray direction's length.
        surface: int64 [N] index of the surface hit.
        face: int64 [N] triangle index within that surface.
        normal: float32 [N, 3] (or None when not asked for) unit shading normal (interpolated
            vertex normals where the mesh has them), turned to face the incoming ray; NaN for
            misses.
        geometric_normal: float32 [N, 3] unit triangle normal facing the incoming ray.
        barycentric: float32 [N, 2] weights (u, v) of the triangle's second and third corner
            at the hit (the first has 1 - u - v), when normals were asked for.
    """

    t: np.ndarray
    surface: np.ndarray
    face: np.ndarray
    normal: np.ndarray
    geometric_normal: np.ndarray
    barycentric: np.ndarray | None = None

    @property
    def hit(self) -> np.ndarray:
        return self.surface >= 0


class RayCaster:
    """Cast rays against a set of surfaces (Open3D RaycastingScene, float32 like the renderers).

    Args:
        surfaces: the meshes to intersect, in world coordinates.
        material_classes: the class names whose index ``/gt/material`` stores.
    """

    def __init__(self, surfaces: list[Surface], material_classes=schema.MATERIAL_CLASSES):
        import open3d as o3d

        if not surfaces:
            raise ValueError("the ray caster needs at least one surface")
        self.surfaces = list(surfaces)
        self.material_classes = tuple(material_classes)
        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene()
        self._by_geometry = {}
        for i, s in enumerate(self.surfaces):
            gid = self._scene.add_triangles(
                o3d.core.Tensor(s.mesh.vertices.astype(np.float32)),
                o3d.core.Tensor(s.mesh.faces.astype(np.uint32)),
            )
            self._by_geometry[int(gid)] = i
        n_geo = max(self._by_geometry) + 2
        self._surface_of_geometry = np.full(n_geo, -1, np.int64)  # last entry: INVALID_ID → -1
        for gid, i in self._by_geometry.items():
            self._surface_of_geometry[gid] = i
        self.labels = np.array([s.label for s in self.surfaces], np.uint16)
        self.classes = np.array(
            [self.material_classes.index(s.material_class) for s in self.surfaces], np.uint8
        )
        optics = np.array([s.optics for s in self.surfaces])
        self.is_mirror, self.is_thick, self.is_thin = (
            optics == kind for kind in (Optics.MIRROR, Optics.THICK, Optics.THIN)
        )
        self.is_specular = self.is_mirror | self.is_thick | self.is_thin
        self.ior = np.array([s.ior for s in self.surfaces], np.float64)
        # All triangles' normals in one table (global face index = face offset of its surface +
        # face): the triangle normal and the three corner normals (= triangle normal when flat).
        counts = [len(s.mesh.faces) for s in self.surfaces]
        self._face_offset = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self._face_normals = np.concatenate([s.mesh.face_normals for s in self.surfaces]).astype(
            np.float32
        )
        self.corner_normals = np.concatenate(
            [
                s.mesh.normals[s.mesh.faces]
                if s.mesh.normals is not None
                else np.repeat(s.mesh.face_normals[:, None], 3, 1)
                for s in self.surfaces
            ]
        ).astype(np.float32)
        lo = np.min([s.mesh.bounds()[0] for s in self.surfaces], axis=0)
        hi = np.max([s.mesh.bounds()[1] for s in self.surfaces], axis=0)
        #: offset (m) of secondary ray origins off a surface: 1e-6 of the scene's size
        self.epsilon = 1e-6 * max(float(np.linalg.norm(hi - lo)), 1.0)

    @classmethod
    def from_scene(cls, scene) -> RayCaster:
        """A caster for every object of a scene: anything with ``surfaces()`` (a list of
        :class:`Surface`) and ``material_classes``, such as
        :class:`lfsynth.synthesis.scene.Scene`."""
        return cls(scene.surfaces(), scene.material_classes)

    def global_face(self, surface: np.ndarray, face: np.ndarray) -> np.ndarray:
        """int64 [N]: the index into the caster's face tables of ``face`` of ``surface``."""
        return self._face_offset[np.maximum(surface, 0)] + face

    @cached_property
    def face_tables(self):
        """Per-triangle geometry of the specular paths (:class:`lfsynth.core.specular.FaceTables`),
        built once, on the first layer-1 view."""
        corners = np.concatenate([s.mesh.vertices[s.mesh.faces] for s in self.surfaces]).astype(
            np.float64
        )
        return FaceTables.build(corners, self.corner_normals)

    @property
    def label_names(self) -> dict[int, str]:
        return {s.label: s.name for s in self.surfaces}

    # ----- casting ---------------------------------------------------------------------------
    def _surface_index(self, geometry_ids: np.ndarray) -> np.ndarray:
        ids = geometry_ids.astype(np.int64)
        ids[ids >= len(self._surface_of_geometry) - 1] = len(self._surface_of_geometry) - 1
        return self._surface_of_geometry[ids]

    def cast(self, origins: np.ndarray, directions: np.ndarray, normals: bool = True) -> Hits:
        """First hits of rays ``origins + t * directions`` (float [N, 3] each; origins may be [3]).

        ``normals=False`` skips the normals (left None), for rays whose hits need only t and
        surface.
        """
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        origins = np.broadcast_to(np.asarray(origins, dtype=np.float64), directions.shape)
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        out = self._scene.cast_rays(self._o3d.core.Tensor(rays))
        t = out["t_hit"].numpy().astype(np.float64)
        surface = self._surface_index(out["geometry_ids"].numpy())
        hit = surface >= 0
        face = np.where(hit, out["primitive_ids"].numpy().astype(np.int64), 0)
        if not normals:
            return Hits(t, surface, face, None, None)
        uv = out["primitive_uvs"].numpy()
        global_face = np.where(hit, self._face_offset[np.maximum(surface, 0)] + face, 0)
        corners = np.take(self.corner_normals, global_face, axis=0)  # float32 [N, 3, 3]
        weights = np.empty((len(t), 3), np.float32)
        weights[:, 1:] = uv
        weights[:, 0] = 1.0 - uv[:, 0] - uv[:, 1]
        normal = np.einsum("nk,nkj->nj", weights, corners)
        normal /= np.maximum(np.sqrt(np.einsum("nj,nj->n", normal, normal)), 1e-30)[:, None]
        geometric = np.take(self._face_normals, global_face, axis=0)
        # turn both normals to face the incoming ray (the GT convention: towards the camera)
        d32 = directions.astype(np.float32)
        geometric *= np.where(
            np.einsum("nj,nj->n", geometric, d32) > 0, np.float32(-1), np.float32(1)
        )[:, None]
        normal *= np.where(np.einsum("nj,nj->n", normal, d32) > 0, np.float32(-1), np.float32(1))[
            :, None
        ]
        normal[~hit] = np.nan
        geometric[~hit] = np.nan
        return Hits(t, surface, face, normal, geometric, uv)

    def view(
        self,
        camera: CameraGrid,
        v: int,
        h: int,
        *,
        second_layer: bool = True,
        edges: bool = True,
        edge_subsamples: int = EDGE_SUBSAMPLES,
        edge_threshold: float = EDGE_THRESHOLD,
        indices: bool = False,
    ) -> dict[str, np.ndarray]:
        """Ground truth of view ``(v, h)`` at exact pixel-centre rays.

        Returns a dict of [Y, X] arrays: ``depth`` float32 planar z (m, NaN = no surface),
        ``normals`` float32 [Y, X, 3] unit camera-frame normals facing the camera, ``labels``
        uint16 (0 = none), ``material`` uint8 class index, ``edges`` bool (when ``edges``), and
        with ``second_layer`` layer 1 (:mod:`lfsynth.core.specular`): ``layer1_disparity``,
        ``layer1_disparity_vertical`` float32 px per view step, ``layer1_depth`` float32 m (NaN
        where there is no second layer) and ``layer1_valid`` bool; and with ``indices`` the int64
        ``surface`` (-1 = none) and ``face`` hit by each pixel's ray.
        """
        Y, X = camera.resolution
        origin, dirs = camera.pixel_rays(v, h)
        dirs = dirs.reshape(-1, 3)
        hits = self.cast(origin, dirs)
        depth = hits.t  # directions have camera-z = 1: t is planar depth
        hit = hits.hit
        camera_from_world = camera.camera_from_world(v, h)[:3, :3]
        out = {
            "depth": np.where(hit, depth, np.nan).astype(np.float32).reshape(Y, X),
            "normals": apply_linear(camera_from_world.astype(np.float32), hits.normal).reshape(
                Y, X, 3
            ),
            "labels": np.where(hit, self.labels[hits.surface], 0).astype(np.uint16).reshape(Y, X),
            "material": np.where(hit, self.classes[hits.surface], 0).astype(np.uint8).reshape(Y, X),
        }
        if indices:
            out["surface"] = hits.surface.reshape(Y, X)
            out["face"] = hits.face.reshape(Y, X)
        if second_layer:
            for key, value in layer1(self, camera, v, h, origin, dirs, hits).items():
                out[f"layer1_{key}"] = (
                    value if value.dtype == bool else value.astype(np.float32)
                ).reshape(Y, X)
        if edges:
            out["edges"] = self._edges(
                camera, v, h, out["depth"], out["labels"], edge_subsamples, edge_threshold
            )
        return out

    def _edges(
        self,
        camera: CameraGrid,
        v: int,
        h: int,
        depth: np.ndarray,
        labels: np.ndarray,
        k: int,
        threshold: float,
    ) -> np.ndarray:
        """bool [Y, X]: the pixel footprint holds more than one depth cue.

        Candidates are pixels whose 3×3 neighbourhood mixes labels or hit/miss, or whose inverse
        depth is not locally planar; for them k×k sub-rays spanning the footprint (corners and
        borders included, so a boundary between two pixels is always seen by one of them) decide:
        an edge when they mix hits and misses, or when their inverse depths deviate from a plane
        (exact for planar surfaces, near-exact across creases) by more than ``threshold`` relative.
        Objects that touch (a box on the floor) are one depth cue at the contact line.
        """
        Y, X = depth.shape
        inv = np.where(np.isfinite(depth), 1.0 / np.where(np.isfinite(depth), depth, 1.0), 0.0)
        pad_l = np.pad(labels, 1, mode="edge")
        pad_i = np.pad(inv, 1, mode="edge")
        candidate = np.zeros((Y, X), bool)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                candidate |= pad_l[1 + dy : 1 + dy + Y, 1 + dx : 1 + dx + X] != labels
        second_x = np.abs(pad_i[1:-1, :-2] - 2 * inv + pad_i[1:-1, 2:])
        second_y = np.abs(pad_i[:-2, 1:-1] - 2 * inv + pad_i[2:, 1:-1])
        candidate |= np.maximum(second_x, second_y) > threshold * np.maximum(inv, 1e-12)
        ys, xs = np.nonzero(candidate)
        edges = np.zeros((Y, X), bool)
        if len(ys) == 0:
            return edges
        design, solve = _plane_fit(k)
        ox, oy = design[:, 1], design[:, 2]  # [k*k] sub-ray offsets (px)
        px = np.stack([xs[:, None] + ox, ys[:, None] + oy], axis=-1)  # [n, k*k, 2]
        origin = camera.world_from_camera(v, h)[:3, 3]
        dirs = camera.back_project(px, np.ones(px.shape[:2]), v, h) - origin
        sub = self.cast(origin, dirs.reshape(-1, 3), normals=False)
        sub_hit = sub.hit.reshape(len(ys), k * k)
        sub_inv = np.where(sub.hit, 1.0 / np.where(sub.hit, sub.t, 1.0), np.nan).reshape(
            len(ys), k * k
        )
        mixed = np.any(sub_hit != sub_hit[:, :1], axis=1)
        # least-squares plane in (ox, oy) through the sub-ray inverse depths; max residual
        values = np.nan_to_num(sub_inv)  # [n, k*k]
        fit = np.einsum("pk,nk->np", solve, values)  # [n, 3]; einsum, not BLAS (see apply_linear)
        residual = np.abs(values - np.einsum("kp,np->nk", design, fit)).max(axis=1)
        scale = np.nanmax(np.abs(np.nan_to_num(sub_inv, nan=0.0)), axis=1)
        bumpy = residual > threshold * np.maximum(scale, 1e-12)
        edges[ys, xs] = mixed | bumpy
        return edges

    def views(self, camera: CameraGrid, views=None, workers: int | None = None, **options):
        """Yield ``((v, h), gt)`` for ``views`` (default all, row-major), computed ``workers`` at a
        time in threads (Embree and large numpy operations release the GIL); options as
        :meth:`view`."""
        views = list(camera.views() if views is None else views)
        workers = workers or min(4, os.cpu_count() or 1)
        if self.is_specular.any():
            self.face_tables  # noqa: B018 - built once here, not by every thread at once
        with ThreadPoolExecutor(max_workers=workers) as pool:
            yield from zip(views, pool.map(lambda vh: self.view(camera, *vh, **options), views))


@lru_cache(maxsize=8)
def _plane_fit(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The design matrix [k*k, 3] of a plane ``a + b·ox + c·oy`` over the k×k sub-ray offsets
    and its pseudo-inverse [3, k*k] (the least-squares fit)."""
    offsets = np.linspace(-0.5, 0.5, k) if k > 1 else np.zeros(1)
    oy, ox = (a.ravel() for a in np.meshgrid(offsets, offsets, indexing="ij"))
    design = np.stack([np.ones_like(ox), ox, oy], axis=1)
    return design, np.linalg.pinv(design)
