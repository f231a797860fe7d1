"""Layer 1: the image seen through mirrors and glass, and the EPI slope of that image.

Where a pixel's first hit is a mirror or glass, its ray is followed along the specular path
(reflection about the interpolated shading normal; refraction by Snell's law at every interface
of thick glass, entering and leaving, with total internal reflection; straight through a thin
pane) to the first opaque surface point P. Layer-1 disparity is the rate at which P's image
moves per view step — the slope of its line in the EPI, which is what a depth estimator sees.
It is computed exactly with ray differentials (Igehy's transfer, reflection and refraction of
differentials, extended to the curvature of the interpolated normal field): the path is
differentiated with respect to the pixel ``(u, v)`` and to the camera position ``(δx, δy)``;
keeping P fixed while the camera moves gives ``∂(u, v)/∂(δx, δy)``. Horizontally

    d1 = -bx · ∂u/∂δx - f·bx/Zf        (px per horizontal view step, lfsynth convention)

and vertically ``-bx · ∂v/∂δy - f·bx/Zf`` (in the same units, so that the two agree for a
stigmatic image). For a diffuse point this is ``f·bx·(1/Z - 1/Zf)``; for a planar mirror or a
thin pane it is the disparity of the unfolded path's end point, exactly. Layer-1 depth is the
depth this horizontal disparity implies. Layer 1 is invalid where the path escapes, exceeds
:data:`MAX_BOUNCES` specular bounces, ends where the image is not a point (a caustic: the path's
Jacobian is singular), or implies no depth in front of the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

#: Most specular interactions (reflections, refractions) followed per path.
MAX_BOUNCES = 8
#: Condition number of the path's pixel Jacobian beyond which the image is not a point.
MAX_CONDITION = 1e6
#: Paths followed at a time (bounds the memory of the [N, 4, 3] temporaries, about 6 MB each).
CHUNK = 65536

#: The four parameters the path is differentiated by: pixel u, pixel v, camera δx, camera δy.
PIXEL_U, PIXEL_V, CAMERA_X, CAMERA_Y = range(4)


@dataclass
class _Paths:
    """Specular paths being followed, N of them: ``origin`` and unit ``direction`` float64 [N, 3]
    (world, m), their derivatives ``d_origin``, ``d_direction`` float64 [N, 4, 3] by the four
    parameters (per px for u, v; per m for δx, δy), ``medium`` int64 [N] (the thick-glass
    surface the path is inside, -1 = air) and ``pixel`` int64 [N] (the row of its pixel)."""

    origin: np.ndarray
    direction: np.ndarray
    d_origin: np.ndarray
    d_direction: np.ndarray
    medium: np.ndarray
    pixel: np.ndarray

    def take(self, keep: np.ndarray) -> _Paths:
        return _taken(self, keep)


def layer1(
    caster, camera, v: int, h: int, origin: np.ndarray, dirs: np.ndarray, hits
) -> dict[str, np.ndarray]:
    """Layer 1 of view ``(v, h)`` for rays ``origin + t·dirs`` (dirs [N, 3] with camera-z 1, the
    pixel-centre rays of :meth:`CameraGrid.pixel_rays`) whose first hits are ``hits``.

    Returns float64 [N] ``disparity``, ``disparity_vertical`` (px per view step, NaN where
    invalid), ``depth`` (m, planar, NaN where invalid) and bool [N] ``valid``.
    """
    n = len(dirs)
    out = {
        "disparity": np.full(n, np.nan),
        "disparity_vertical": np.full(n, np.nan),
        "depth": np.full(n, np.nan),
        "valid": np.zeros(n, bool),
    }
    surface = np.where(hits.hit, hits.surface, 0)
    start = np.flatnonzero(hits.hit & caster.is_specular[surface])
    if len(start) == 0:
        return out
    f = camera.focal_length_px
    R = camera.world_from_camera(v, h)[:3, :3]
    slope = np.full((len(start), 2), np.nan)  # [∂u/∂δx, ∂v/∂δy] per specular pixel
    for first in range(0, len(start), CHUNK):  # chunks bound the [N, 4, 3] temporaries
        rows = start[first : first + CHUNK]
        slope[first : first + CHUNK] = _slopes(
            caster, R, f, origin, dirs[rows], hits.surface[rows], hits.face[rows]
        )
    shift = (
        f * camera.baseline_m[0] / camera.focus_distance_m
    )  # principal-point shift per view step
    bx = camera.baseline_m[0]
    d1 = -bx * slope[:, 0] - shift
    d1v = -bx * slope[:, 1] - shift
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = -f / slope[:, 0]  # = depth_from_disparity(d1), also where bx = 0
    valid = np.isfinite(slope).all(axis=1) & np.isfinite(depth) & (depth > 0)
    out["disparity"][start] = np.where(valid, d1, np.nan)
    out["disparity_vertical"][start] = np.where(valid, d1v, np.nan)
    out["depth"][start] = np.where(valid, depth, np.nan)
    out["valid"][start] = valid
    return out


def _slopes(
    caster,
    R: np.ndarray,
    f: float,
    origin: np.ndarray,
    raw: np.ndarray,
    surface: np.ndarray,
    face: np.ndarray,
) -> np.ndarray:
    """float64 [N, 2]: ``∂u/∂δx`` and ``∂v/∂δy`` of the images of the end points of the specular
    paths of camera rays ``raw`` [N, 3] (camera orientation ``R``, focal length ``f`` px) whose
    first hits are ``surface``/``face``; NaN where a path has no layer 1."""
    n = len(raw)
    length = np.sqrt(_dot(raw, raw))
    unit = raw / length[:, None]
    d_raw = np.zeros((n, 4, 3))
    d_raw[:, PIXEL_U] = R[:, 0] / f
    d_raw[:, PIXEL_V] = R[:, 1] / f
    paths = _Paths(
        origin=np.broadcast_to(np.asarray(origin, np.float64), (n, 3)).copy(),
        direction=unit,
        d_origin=np.zeros((n, 4, 3)),
        d_direction=_tangent(unit, d_raw) / length[:, None, None],
        medium=np.full(n, -1, np.int64),
        pixel=np.arange(n),
    )
    paths.d_origin[:, CAMERA_X] = R[:, 0]
    paths.d_origin[:, CAMERA_Y] = R[:, 1]
    offset = np.zeros((n, 3))
    slope = np.full((n, 2), np.nan)
    for bounce in range(MAX_BOUNCES + 1):
        if bounce == 0:  # the camera rays' first hits, known already
            hit = _Hit.at(caster, paths.origin, paths.direction, surface, face)
        else:
            hit = _Hit.cast(caster, paths, offset)
        alive = hit.surface >= 0  # a path that escapes has no layer 1
        specular = alive & caster.is_specular[np.maximum(hit.surface, 0)]
        if not alive.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            x, dx = _transfer(paths, hit)
        ends = alive & ~specular
        if ends.any():
            slope[paths.pixel[ends]] = _image_motion(dx[ends], hit.geometric[ends])
        if bounce == MAX_BOUNCES or not specular.any():
            break
        paths, hit, x, dx = paths.take(specular), hit.take(specular), x[specular], dx[specular]
        paths, offset = _scatter(caster, paths, hit, x, dx)
    return slope


def _taken(rows, keep: np.ndarray):
    """A copy of the dataclass ``rows`` (arrays of N rows each) with the rows ``keep`` only."""
    return type(rows)(*(getattr(rows, f.name)[keep] for f in fields(rows)))


# ----- one interaction ---------------------------------------------------------------------------
@dataclass
class _Hit:
    """Where paths meet a surface: distance along the unit direction, surface, global face,
    barycentric (u, v) and the unit geometric normal facing the incoming path — all recomputed
    in float64 from the triangle Embree found (its float32 distance only picks the triangle),
    measured from the path's own origin, not from the offset the cast started at."""

    t: np.ndarray
    surface: np.ndarray
    face: np.ndarray
    uv: np.ndarray
    geometric: np.ndarray

    def take(self, keep: np.ndarray) -> _Hit:
        return _taken(self, keep)

    @classmethod
    def at(
        cls,
        caster,
        origin: np.ndarray,
        direction: np.ndarray,
        surface: np.ndarray,
        face: np.ndarray,
    ) -> _Hit:
        """Exact hits of rays ``origin + t·direction`` with the given triangles (``surface`` -1:
        a miss, kept as such)."""
        face = caster.global_face(surface, face)
        table = caster.face_tables
        p0 = table.p0[face]
        normal = table.normal[face]
        facing = _dot(normal, direction)
        normal = normal * np.where(facing > 0, -1.0, 1.0)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = _dot(p0 - origin, normal) / _dot(direction, normal)
        uv = np.einsum("nij,nj->ni", table.barycentric[face], origin + t[:, None] * direction - p0)
        surface = np.where(table.degenerate[face] | ~np.isfinite(t), -1, surface)
        return cls(t, surface, face, uv, normal)

    @classmethod
    def cast(cls, caster, paths: _Paths, offset: np.ndarray) -> _Hit:
        """The next surfaces of ``paths``, cast from their origins moved by ``offset`` (off the
        surface they leave) and measured from the origins themselves."""
        hits = caster.cast(paths.origin + offset, paths.direction, normals=False)
        hit = cls.at(caster, paths.origin, paths.direction, hits.surface, hits.face)
        hit.surface[~(hit.t > 0)] = -1  # the surface just left, found again: no valid path
        return hit


def _transfer(paths: _Paths, hit: _Hit) -> tuple[np.ndarray, np.ndarray]:
    """Hit points float64 [N, 3] and their derivatives [N, 4, 3] (transfer of the differentials
    to the surface's tangent plane: ∂t = -((∂o + t∂d)·n)/(d·n))."""
    x = paths.origin + hit.t[:, None] * paths.direction
    moved = paths.d_origin + hit.t[:, None, None] * paths.d_direction
    dt = (
        -np.einsum("nqj,nj->nq", moved, hit.geometric)
        / _dot(paths.direction, hit.geometric)[:, None]
    )
    return x, moved + dt[:, :, None] * paths.direction[:, None, :]


def _image_motion(dx: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """float64 [N, 2]: ``∂u/∂δx`` and ``∂v/∂δy`` keeping the end point fixed, from its
    derivatives [N, 4, 3] in the tangent plane of ``normal``; NaN where the pixel Jacobian is
    singular (a caustic: the image is not a point)."""
    t1, t2 = _tangent_basis(normal)
    proj = np.stack(
        [np.einsum("nqj,nj->nq", dx, t1), np.einsum("nqj,nj->nq", dx, t2)], axis=1
    )  # [N, 2, 4]
    A = proj[:, :, [PIXEL_U, PIXEL_V]]
    B = proj[:, :, [CAMERA_X, CAMERA_Y]]
    bad = ~(_condition2(A) < MAX_CONDITION)
    inverse, _ = _inverse2(A)
    motion = -np.matmul(inverse, B)  # [N, 2 (u, v), 2 (δx, δy)]
    out = np.stack([motion[:, 0, 0], motion[:, 1, 1]], axis=1)
    out[bad] = np.nan
    return out


def _scatter(
    caster, paths: _Paths, hit: _Hit, x: np.ndarray, dx: np.ndarray
) -> tuple[_Paths, np.ndarray]:
    """The paths leaving specular hits — reflected (mirrors, total internal reflection),
    refracted (thick glass) or passed straight (thin panes), with their differentials — and the
    offsets [N, 3] their next cast starts at (off the surface, to the side they leave to).

    With ``c = -d·n`` (n facing the incoming path) the reflection is ``d + 2c n``; the
    refraction with ``eta = n_from / n_to`` (air outside every glass object) is
    ``eta d + (eta c - √k) n``, ``k = 1 - eta²(1 - c²)`` (total internal reflection where k < 0).
    Both are differentiated through d, n and c."""
    d, dd = paths.direction, paths.d_direction
    n, dn = _shading(caster, hit, x, dx, d)
    ior = caster.ior[hit.surface]
    thick, thin = caster.is_thick[hit.surface], caster.is_thin[hit.surface]
    leaving = thick & (paths.medium == hit.surface)
    eta = np.where(leaving, ior, 1.0 / ior)  # every glass object sits in air
    c = -_dot(d, n)
    dc = -(np.einsum("nqj,nj->nq", dd, n) + np.einsum("nj,nqj->nq", d, dn))  # [N, 4]
    k = 1.0 - eta**2 * (1.0 - c**2)
    refract = (thick & (k >= 0))[:, None]
    reflect = (caster.is_mirror[hit.surface] | (thick & (k < 0)))[:, None]
    new_d, new_dd = d, dd
    if refract.any():  # computed for every path, kept where it applies (cheaper than gathering)
        root = np.sqrt(np.maximum(k, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            droot = np.where(root > 0, eta**2 * c / root, 0.0)[:, None] * dc
        scale = eta * c - root
        refracted = (
            eta[:, None, None] * dd
            + (eta[:, None] * dc - droot)[:, :, None] * n[:, None, :]
            + scale[:, None, None] * dn
        )
        new_d = np.where(refract, eta[:, None] * d + scale[:, None] * n, new_d)
        new_dd = refracted if refract.all() else np.where(refract[:, :, None], refracted, new_dd)
    if reflect.any():
        reflected = dd + 2.0 * (dc[:, :, None] * n[:, None, :] + c[:, None, None] * dn)
        new_d = np.where(reflect, d + 2.0 * c[:, None] * n, new_d)
        new_dd = reflected if reflect.all() else np.where(reflect[:, :, None], reflected, new_dd)
    eps = caster.epsilon
    # reflections stay on the side the path came from, refractions continue on the far side,
    # a thin pane is passed straight
    offset = np.where(
        reflect,
        eps * hit.geometric,
        np.where(refract, -eps * hit.geometric, np.where(thin[:, None], eps * d, 0.0)),
    )
    medium = np.where(refract[:, 0], np.where(leaving, -1, hit.surface), paths.medium)
    norm = np.sqrt(_dot(new_d, new_d))
    new_d = new_d / norm[:, None]
    return _Paths(
        x, new_d, dx, _tangent(new_d, new_dd / norm[:, None, None]), medium, paths.pixel
    ), offset


def _shading(
    caster, hit: _Hit, x: np.ndarray, dx: np.ndarray, d: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unit shading normal [N, 3] facing the incoming direction ``d`` and its derivatives
    [N, 4, 3]: the normal interpolated from the triangle's corner normals,
    ``N = n0 + u (n1 - n0) + v (n2 - n0)``, differentiated through the barycentrics' gradient
    on the triangle (the curvature of the normal field; zero for flat triangles)."""
    table = caster.face_tables
    u, w = hit.uv[:, :1], hit.uv[:, 1:]
    N = table.n0[hit.face] + u * table.dn1[hit.face] + w * table.dn2[hit.face]
    size = np.sqrt(_dot(N, N))
    sign = np.where(_dot(N, d) > 0, -1.0, 1.0) / size
    n = N * sign[:, None]
    curved = table.curved[hit.face]
    if not curved.any():  # flat triangles: a constant normal
        return n, np.zeros_like(dx)
    dN = np.matmul(dx, np.swapaxes(table.dN_dx[hit.face], 1, 2))  # [N, 4, 3]
    dn = _tangent(n, dN * sign[:, None, None])
    return n, dn


@dataclass(frozen=True)
class FaceTables:
    """Per-triangle geometry for specular paths (float64, one row per global face): the first
    corner ``p0`` [F, 3], the unit normal [F, 3], ``barycentric`` [F, 2, 3] (``(u, v) =
    barycentric @ (x - p0)`` for a point x on the triangle), the corner normal ``n0`` and its
    differences to the others ``dn1``, ``dn2`` [F, 3], ``dN_dx`` [F, 3, 3] (the interpolated
    normal's derivative along the triangle), ``degenerate`` [F] (no area) and ``curved`` [F]
    (corner normals that differ)."""

    p0: np.ndarray
    normal: np.ndarray
    barycentric: np.ndarray
    n0: np.ndarray
    dn1: np.ndarray
    dn2: np.ndarray
    dN_dx: np.ndarray
    degenerate: np.ndarray
    curved: np.ndarray

    @classmethod
    def build(cls, corners: np.ndarray, corner_normals: np.ndarray) -> FaceTables:
        """From the triangles' corners [F, 3, 3] and corner normals [F, 3, 3]."""
        p0 = corners[:, 0]
        E = np.stack([corners[:, 1] - p0, corners[:, 2] - p0], axis=2)  # [F, 3, 2]
        normal = np.cross(E[:, :, 0], E[:, :, 1])
        area = np.sqrt(_dot(normal, normal))
        normal = normal / np.maximum(area, 1e-300)[:, None]
        Et = np.swapaxes(E, 1, 2)
        inverse, det = _inverse2(np.matmul(Et, E))
        barycentric = np.matmul(inverse, Et)  # [F, 2, 3]
        n = corner_normals.astype(np.float64)
        dn1, dn2 = n[:, 1] - n[:, 0], n[:, 2] - n[:, 0]
        dN_dx = (
            dn1[:, :, None] * barycentric[:, None, 0, :]
            + dn2[:, :, None] * barycentric[:, None, 1, :]
        )
        curved = np.abs(dN_dx).max(axis=(1, 2)) > 0
        return cls(
            p0, normal, barycentric, n[:, 0], dn1, dn2, dN_dx, ~(area > 0) | (det == 0), curved
        )


# ----- small vector helpers ----------------------------------------------------------------------
def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of [N, 3] arrays."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _inverse2(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverses of 2×2 matrices ``M`` [N, 2, 2] in closed form (faster than LAPACK for many
    tiny systems) and their determinants [N]; rows with a zero determinant get zeros."""
    a, b, c, d = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
    det = a * d - b * c
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(det != 0, 1.0 / det, 0.0)
    inverse = np.empty_like(M)
    inverse[:, 0, 0], inverse[:, 0, 1], inverse[:, 1, 0], inverse[:, 1, 1] = (
        d * scale,
        -b * scale,
        -c * scale,
        a * scale,
    )
    return inverse, det


def _condition2(M: np.ndarray) -> np.ndarray:
    """Condition numbers σ_max / σ_min of 2×2 matrices [N, 2, 2] (inf where singular)."""
    gram_trace = (M**2).sum(axis=(1, 2))
    det = np.abs(M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0])
    root = np.sqrt(np.maximum(gram_trace**2 - 4.0 * det**2, 0.0))
    big = np.sqrt((gram_trace + root) / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(det > 0, big * big / det, np.inf)


def _tangent(unit: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``(I - u uᵀ) d`` for unit vectors ``unit`` [N, 3] and derivatives ``d`` [N, 4, 3]: the
    derivative of a normalised vector (divide by the length before normalising)."""
    return d - np.einsum("nqj,nj->nq", d, unit)[:, :, None] * unit[:, None, :]


def _tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors [N, 3] spanning the plane orthogonal to each unit ``normal``."""
    helper = np.where(
        np.abs(normal[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
    )
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(normal, t1)
