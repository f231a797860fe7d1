"""Triangle meshes: the one geometry representation every renderer and the ray caster share.

Every shape of :mod:`lfsynth.synthesis.scene.shapes` is tessellated into a :class:`TriMesh` at a
declared resolution, so Mitsuba, Blender and :mod:`lfsynth.core.raycast` all see exactly the same
triangles.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np

from lfsynth.core.errors import InputError


@dataclass(frozen=True, eq=False)
class TriMesh:
    """An indexed triangle mesh.

    Attributes:
        vertices: float64 [N, 3] positions in metres.
        faces: int64 [F, 3] vertex indices, counter-clockwise seen from the front.
        normals: float64 [N, 3] unit vertex normals for smooth shading, or None (flat).
        uvs: float64 [N, 2] texture coordinates in [0, 1] (u right, v up), or None.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None

    def __post_init__(self) -> None:
        vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
            raise ValueError(f"vertices must be [N, 3] with N > 0, got shape {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError(f"faces must be [F, 3] with F > 0, got shape {faces.shape}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError(f"face indices must lie in 0..{len(vertices) - 1}")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("vertices must be finite")
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)
        for name, width in (("normals", 3), ("uvs", 2)):
            value = getattr(self, name)
            if value is not None:
                value = np.ascontiguousarray(value, dtype=np.float64)
                if value.shape != (len(vertices), width):
                    raise ValueError(
                        f"{name} must be [{len(vertices)}, {width}], got {value.shape}"
                    )
                object.__setattr__(self, name, value)

    @property
    def face_normals(self) -> np.ndarray:
        """float64 [F, 3] unit normals of the triangles (right-hand rule on ``faces``)."""
        a, b, c = (self.vertices[self.faces[:, i]] for i in range(3))
        n = np.cross(b - a, c - a)
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def transformed(self, world_from_object: np.ndarray) -> TriMesh:
        """The mesh with its vertices (and normals) mapped by a 4×4 transform."""
        m = np.asarray(world_from_object, dtype=np.float64)
        vertices = self.vertices @ m[:3, :3].T + m[:3, 3]
        faces = self.faces
        normals = None
        if self.normals is not None:
            normals = self.normals @ np.linalg.inv(m[:3, :3])  # inverse transpose, row vectors
            normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
        if np.linalg.det(m[:3, :3]) < 0:  # a mirroring transform flips the winding
            faces = faces[:, ::-1]
        return TriMesh(vertices, faces, normals, self.uvs)

    def digest(self) -> str:
        """First 16 hex digits of the SHA-1 of vertices, faces, normals and uvs (identifies the
        geometry)."""
        h = hashlib.sha1()
        for array in (self.vertices, self.faces, self.normals, self.uvs):
            h.update(b"-" if array is None else array.tobytes())
        return h.hexdigest()[:16]

    def open_edges(self, tolerance: float = 1e-6) -> int:
        """How many edges belong to one triangle only, once vertices at the same position (within
        ``tolerance`` of the mesh's size) are welded: 0 for a closed surface. Copies of a vertex
        along a texture seam or at a sphere's pole do not open a mesh."""
        scale = max(float(np.ptp(self.vertices, axis=0).max()), 1e-300)
        keys = np.round(self.vertices / (tolerance * scale)).astype(np.int64)
        _, weld = np.unique(keys, axis=0, return_inverse=True)
        faces = weld.reshape(-1)[self.faces]
        faces = faces[
            (faces[:, 0] != faces[:, 1])
            & (faces[:, 1] != faces[:, 2])
            & (faces[:, 0] != faces[:, 2])
        ]
        edges = np.sort(
            np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1
        )
        _, counts = np.unique(edges, axis=0, return_counts=True)
        return int(np.sum(counts == 1))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lo, hi)``, float64 [3] each."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def merge(meshes: list[TriMesh]) -> TriMesh:
    """One mesh holding all triangles of ``meshes`` (normals/uvs kept only when all have them)."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])[:-1]
    normals = uvs = None
    if all(m.normals is not None for m in meshes):
        normals = np.concatenate([m.normals for m in meshes])
    if all(m.uvs is not None for m in meshes):
        uvs = np.concatenate([m.uvs for m in meshes])
    return TriMesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.faces + o for m, o in zip(meshes, offsets)]),
        normals,
        uvs,
    )


def load_mesh(path: str | os.PathLike) -> TriMesh:
    """Read a PLY or OBJ triangle mesh with Open3D (vertex normals and uvs kept when present).

    Raises:
        InputError: the file is missing, of another type, unreadable or holds no triangles.
    """
    import open3d as o3d

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "mesh file not found")
    if os.path.splitext(path)[1].lower() not in (".ply", ".obj"):
        raise InputError(path, "mesh must be a .ply or .obj file")
    mesh = o3d.io.read_triangle_mesh(path, enable_post_processing=False, print_progress=False)
    vertices = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.triangles)
    if len(vertices) == 0 or len(faces) == 0:
        raise InputError(path, "no triangles could be read")
    normals = np.asarray(mesh.vertex_normals) if mesh.has_vertex_normals() else None
    uvs = None
    if mesh.has_triangle_uvs():
        # Open3D stores uvs per triangle corner; keep them per vertex where they are consistent.
        corner_uv = np.asarray(mesh.triangle_uvs).reshape(-1, 3, 2)
        per_vertex = np.zeros((len(vertices), 2))
        per_vertex[faces.ravel()] = corner_uv.reshape(-1, 2)
        if np.allclose(per_vertex[faces], corner_uv, atol=1e-6):
            uvs = per_vertex
    try:
        return TriMesh(vertices, faces, normals, uvs)
    except ValueError as exc:
        raise InputError(path, str(exc)) from None
