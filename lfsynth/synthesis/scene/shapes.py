"""Shapes, tessellated at a declared resolution into :class:`~lfsynth.core.mesh.TriMesh` meshes.

All shapes are built in their own object frame (metres) and placed with a ``world_from_object``
transform when added to a :class:`~lfsynth.synthesis.scene.model.Scene`. Texture coordinates run
from 0 to 1 with ``v`` up (the OBJ/Blender convention).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from lfsynth.core.mesh import TriMesh, load_mesh, merge
from lfsynth.synthesis.scene.textures import noise_field


@dataclass(frozen=True, eq=False)
class Shape:
    """A tessellated shape: ``kind`` and ``params`` describe it (for ``/meta/scene``), ``mesh`` is
    it."""

    kind: str
    params: dict = field(default_factory=dict)
    mesh: TriMesh | None = None

    def describe(self) -> dict:
        """JSON description: kind, parameters, triangle count and a digest of the triangles."""
        return {
            "kind": self.kind,
            **self.params,
            "triangles": int(len(self.mesh.faces)),
            "sha1": self.mesh.digest(),
        }


def _positive(name: str, value, minimum: float = 0.0) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > minimum):
        raise ValueError(f"{name} must be a finite number > {minimum:g}, got {value}")
    return value


def _segments(name: str, value, minimum: int = 1) -> int:
    if int(value) != value or int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def _grid(width: float, height: float, nu: int, nv: int, z: np.ndarray | None = None) -> TriMesh:
    """A (nu × nv)-segment grid over [-w/2, w/2] × [-h/2, h/2], normal +z, optional heights z [nv+1,
    nu+1]."""
    u = np.linspace(0.0, 1.0, nu + 1)
    v = np.linspace(0.0, 1.0, nv + 1)
    uu, vv = np.meshgrid(u, v)  # [nv+1, nu+1]
    heights = np.zeros_like(uu) if z is None else np.asarray(z, dtype=np.float64)
    vertices = np.stack([(uu - 0.5) * width, (vv - 0.5) * height, heights], axis=-1).reshape(-1, 3)
    index = np.arange((nu + 1) * (nv + 1)).reshape(nv + 1, nu + 1)
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]
    faces = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    if z is None:
        normals = np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    else:
        dz_dv, dz_du = np.gradient(heights, height / nv, width / nu)
        normals = np.stack([-dz_du, -dz_dv, np.ones_like(heights)], axis=-1).reshape(-1, 3)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return TriMesh(vertices, faces, normals, np.stack([uu, vv], -1).reshape(-1, 2))


def rectangle(width: float = 1.0, height: float = 1.0, segments: tuple[int, int] = (1, 1)) -> Shape:
    """A ``width`` × ``height`` m rectangle in the object's xy plane, centred, facing +z."""
    width, height = _positive("width", width), _positive("height", height)
    nu, nv = (_segments("segments", s) for s in segments)
    return Shape(
        "rectangle",
        {"width": width, "height": height, "segments": [nu, nv]},
        _grid(width, height, nu, nv),
    )


def box(size=(1.0, 1.0, 1.0), segments: int = 1) -> Shape:
    """An axis-aligned box of ``size`` (x, y, z) m centred on the origin, flat faces facing out."""
    sx, sy, sz = (_positive("size", s) for s in size)
    n = _segments("segments", segments)
    # (rotation taking +z to the face normal, face width, face height, offset along the normal)
    faces = [
        (np.eye(3), sx, sy, sz / 2),  # +z
        (np.diag([1.0, -1.0, -1.0]), sx, sy, sz / 2),  # -z
        (np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float).T, sz, sy, sx / 2),  # +x
        (np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]], float).T, sz, sy, sx / 2),  # -x
        (np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float).T, sx, sz, sy / 2),  # +y
        (np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float).T, sx, sz, sy / 2),  # -y
    ]
    parts = []
    for rot, w, h, offset in faces:
        m = np.eye(4)
        m[:3, :3] = rot
        m[:3, 3] = rot @ np.array([0.0, 0.0, offset])
        parts.append(_grid(w, h, n, n).transformed(m))
    mesh = merge(parts)
    return Shape(
        "box",
        {"size": [sx, sy, sz], "segments": n},
        TriMesh(mesh.vertices, mesh.faces, None, mesh.uvs),
    )


def sphere(radius: float = 0.5, segments: tuple[int, int] = (32, 64)) -> Shape:
    """A UV sphere of ``radius`` m: ``segments`` = (latitude bands, longitude sectors), smooth
    normals."""
    radius = _positive("radius", radius)
    n_lat, n_lon = (
        _segments("segments[0]", segments[0], 2),
        _segments("segments[1]", segments[1], 3),
    )
    theta = np.linspace(0.0, math.pi, n_lat + 1)  # from the +z pole
    phi = np.linspace(0.0, 2 * math.pi, n_lon + 1)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    ring = np.sin(tt)
    ring[[0, -1]] = 0.0  # the poles exactly on the axis: no cracks between their copies
    normals = np.stack([ring * np.cos(pp), ring * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
    uvs = np.stack([pp / (2 * math.pi), 1.0 - tt / math.pi], -1).reshape(-1, 2)
    index = np.arange((n_lat + 1) * (n_lon + 1)).reshape(n_lat + 1, n_lon + 1)
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    quads = [
        np.stack([a, b, c], -1)[:-1],
        np.stack([a, c, d], -1)[1:],
    ]  # skip degenerate pole triangles
    faces = np.concatenate([q.reshape(-1, 3) for q in quads])
    return Shape(
        "sphere",
        {"radius": radius, "segments": [n_lat, n_lon]},
        TriMesh(normals * radius, faces, normals, uvs),
    )


def spherical_cap(
    radius: float = 1.0, aperture_deg: float = 30.0, segments: tuple[int, int] = (32, 64)
) -> Shape:
    """A dish: the part of a sphere of ``radius`` m within ``aperture_deg`` of its +z pole, the
    pole at the origin and the sphere's centre at z = -radius; smooth (exact) normals point out
    of the sphere, so the dish is convex towards +z and concave towards -z."""
    radius = _positive("radius", radius)
    aperture = math.radians(_positive("aperture_deg", aperture_deg))
    if aperture >= math.pi:
        raise ValueError(f"aperture_deg must be below 180, got {aperture_deg}")
    n_lat, n_lon = (
        _segments("segments[0]", segments[0], 1),
        _segments("segments[1]", segments[1], 3),
    )
    theta = np.linspace(0.0, aperture, n_lat + 1)
    phi = np.linspace(0.0, 2 * math.pi, n_lon + 1)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    ring = np.sin(tt)
    ring[0] = 0.0
    normals = np.stack([ring * np.cos(pp), ring * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
    uvs = np.stack([pp / (2 * math.pi), tt / aperture], -1).reshape(-1, 2)
    index = np.arange((n_lat + 1) * (n_lon + 1)).reshape(n_lat + 1, n_lon + 1)
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    faces = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1)[1:].reshape(-1, 3)]
    )
    vertices = normals * radius - np.array([0.0, 0.0, radius])
    return Shape(
        "spherical_cap",
        {"radius": radius, "aperture_deg": float(aperture_deg), "segments": [n_lat, n_lon]},
        TriMesh(vertices, faces, normals, uvs),
    )


def cylinder(
    radius: float = 0.5, height: float = 1.0, segments: int = 64, caps: bool = True
) -> Shape:
    """A cylinder of ``radius`` m around the z axis from z = -height/2 to +height/2, smooth side."""
    radius, height = _positive("radius", radius), _positive("height", height)
    n = _segments("segments", segments, 3)
    phi = np.linspace(0.0, 2 * math.pi, n + 1)
    ring = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], -1)
    z = np.array([0.0, 0.0, 1.0])
    side_v = np.concatenate([ring * radius - z * height / 2, ring * radius + z * height / 2])
    side_n = np.concatenate([ring, ring])
    side_uv = np.concatenate(
        [
            np.stack([phi / (2 * math.pi), np.zeros_like(phi)], -1),
            np.stack([phi / (2 * math.pi), np.ones_like(phi)], -1),
        ]
    )
    i = np.arange(n)
    top = i + n + 1
    side_f = np.concatenate([np.stack([i, i + 1, top + 1], -1), np.stack([i, top + 1, top], -1)])
    parts = [TriMesh(side_v, side_f, side_n, side_uv)]
    if caps:
        for sign in (1.0, -1.0):
            centre = np.array([[0.0, 0.0, sign * height / 2]])
            rim = ring[:-1] * radius + centre
            vertices = np.concatenate([centre, rim])
            k = np.arange(n)
            faces = np.stack([np.zeros(n, int), 1 + k, 1 + (k + 1) % n], -1)
            if sign < 0:
                faces = faces[:, ::-1]
            uv = np.concatenate([[[0.5, 0.5]], 0.5 + 0.5 * ring[:-1, :2]])
            parts.append(TriMesh(vertices, faces, np.tile([0.0, 0.0, sign], (n + 1, 1)), uv))
    mesh = merge(parts)
    return Shape(
        "cylinder", {"radius": radius, "height": height, "segments": n, "caps": bool(caps)}, mesh
    )


def heightfield(heights, width: float = 1.0, height: float = 1.0) -> Shape:
    """A relief over a ``width`` × ``height`` m rectangle: ``heights`` float [R, C] in metres along
    +z.

    Row 0 of ``heights`` is at y = -height/2, column 0 at x = -width/2; one vertex per sample.
    """
    z = np.asarray(heights, dtype=np.float64)
    if z.ndim != 2 or min(z.shape) < 2 or not np.all(np.isfinite(z)):
        raise ValueError(
            f"heights must be a finite [R, C] array with R, C >= 2, got shape {z.shape}"
        )
    width, height = _positive("width", width), _positive("height", height)
    mesh = _grid(width, height, z.shape[1] - 1, z.shape[0] - 1, z)
    params = {
        "width": width,
        "height": height,
        "samples": list(z.shape),
        "z_range": [float(z.min()), float(z.max())],
    }
    return Shape("heightfield", params, mesh)


def relief(
    width: float = 1.0,
    height: float = 1.0,
    amplitude: float = 0.02,
    feature_m: float = 0.1,
    segments: int = 128,
    seed: int = 0,
) -> Shape:
    """A smooth random relief: band-limited noise of ``amplitude`` m (peak) with features of
    ``feature_m``."""
    n = _segments("segments", segments, 2)
    field_ = noise_field(
        (n + 1, n + 1),
        cells=max(1.0, max(width, height) / _positive("feature_m", feature_m)),
        octaves=2,
        seed=seed,
    )
    shape = heightfield(float(amplitude) * (2.0 * field_ - 1.0), width, height)
    params = {
        "width": float(width),
        "height": float(height),
        "amplitude": float(amplitude),
        "feature_m": float(feature_m),
        "segments": n,
        "seed": int(seed),
    }
    return Shape("relief", params, shape.mesh)


def mesh_file(path: str | os.PathLike, smooth: bool = True) -> Shape:
    """A triangle mesh read from a PLY or OBJ file (``smooth=False`` drops its vertex normals)."""
    mesh = load_mesh(path)
    if not smooth and mesh.normals is not None:
        mesh = TriMesh(mesh.vertices, mesh.faces, None, mesh.uvs)
    return Shape("mesh", {"path": os.fspath(path), "smooth": bool(smooth)}, mesh)


def triangles(mesh: TriMesh, kind: str = "mesh", **params) -> Shape:
    """A shape from an in-memory mesh (e.g. generated by a scene script)."""
    return Shape(kind, params, mesh)
