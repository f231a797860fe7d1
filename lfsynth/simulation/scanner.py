"""Synthetic scans and picks with known truth, from a rendered lfsynth light field.

The scene's objects are "scanned": their surfaces are resampled uniformly (a scanner's point
spacing, not the render's triangles), moved into a scanner frame by an unknown rigid transform,
given normal-direction noise, outliers and holes, and coloured the way a scanner's texture
camera would see them (the centre view where visible). Picks are true surface points seen in
the centre view with pixel noise. ``truth.json`` holds what registration should recover.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np

from lfsynth.core.camera import CameraGrid
from lfsynth.core.color import linear_from_srgb
from lfsynth.core.lightfield import LightField
from lfsynth.groundtruth.photometric import sample_bilinear
from lfsynth.groundtruth.picks import write_picks
from lfsynth.groundtruth.scan_formats import (
    metres_per_unit,
    scaled,
)
from lfsynth.groundtruth.scans import Scan, save_scan
from lfsynth.simulation.contract import Simulator, write_truth
from lfsynth.simulation.scanner_stations import (
    ScanFormat,
    random_rigid,
    seen_from,
    station_frame,
    station_positions,
    write_stations,
)


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, spacing_m: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Uniform random points on a triangle mesh, about one per ``spacing_m²``.

    Returns float64 [N, 3] points and [N, 3] unit face normals.
    """
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    n = max(int(round(area.sum() / spacing_m**2)), 1)
    tri = rng.choice(len(faces), n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    points = (
        (1 - s)[:, None] * a[tri] + (s * (1 - r2))[:, None] * b[tri] + (s * r2)[:, None] * c[tri]
    )
    normals = cross[tri] / np.maximum(np.linalg.norm(cross[tri], axis=1, keepdims=True), 1e-300)
    return points, normals


class ScanColours(StrEnum):
    """What the scans' points carry (``truth["colours"]``)."""

    LIGHT_FIELD = "light field"
    SCANNER = "scanner"
    INTENSITY = "intensity"


@dataclass(frozen=True)
class ScanSettings:
    """What :func:`scan_scene` simulates (see :func:`simulate_scans` for each option).

    Attributes:
        objects: scanned opaque objects (None: all but the backdrop, floor, emitters and the
            transparent ones); transparent: glass objects scanned separately.
        spacing_m, noise_m, outlier_fraction, holes, hole_radius_m: the surface sampling
            (point spacing, m), noise along the normal (m), the share of stray points, the
            number and radius (m) of holes cut.
        split: two overlapping scans; stations: > 0, that many scanner stations instead.
        picks, pick_noise_px: how many picks, and their pixel noise.
        scan_format, units, aligned: the scan files (:class:`ScanFormat`), their coordinates'
            units, and whether the stations share one frame.
        scanner_colors, intensity_only: what the points carry (:class:`ScanColours`).
    """

    objects: list[str] | None = None
    transparent: list[str] | None = None
    spacing_m: float = 1.5e-3
    noise_m: float = 2e-4
    outlier_fraction: float = 0.01
    holes: int = 3
    hole_radius_m: float = 0.015
    split: bool = False
    picks: int = 40
    pick_noise_px: float = 0.5
    seed: int = 0
    stations: int = 0
    scan_format: str = ScanFormat.PLY
    units: str = "m"
    aligned: bool = True
    scanner_colors: bool = False
    intensity_only: bool = False

    @property
    def colours(self) -> ScanColours:
        """What the points carry."""
        if self.intensity_only:
            return ScanColours.INTENSITY
        return ScanColours.SCANNER if self.scanner_colors else ScanColours.LIGHT_FIELD


def simulate_scans(
    lf_path: str,
    scene,
    out_dir: str,
    *,
    objects: list[str] | None = None,
    transparent: list[str] | None = None,
    spacing_m: float = 1.5e-3,
    noise_m: float = 2e-4,
    outlier_fraction: float = 0.01,
    holes: int = 3,
    hole_radius_m: float = 0.015,
    split: bool = False,
    picks: int = 40,
    pick_noise_px: float = 0.5,
    seed: int = 0,
    stations: int = 0,
    scan_format: str = "ply",
    units: str = "m",
    aligned: bool = True,
    scanner_colors: bool = False,
    intensity_only: bool = False,
) -> dict:
    """Write scans (``scan.ply``, or ``scan_a.ply`` + ``scan_b.ply`` with ``split``; ``glass.ply``
    for ``transparent`` objects), ``picks.csv`` and ``truth.json`` into ``out_dir``: the keyword
    form of :func:`scan_scene` (``ScanSettings(**options)``).

    Args:
        lf_path: the light field rendered from ``scene`` (its centre view colours the scans).
        scene: the :class:`lfsynth.synthesis.scene.Scene` it was rendered from.
        objects: names of the scanned opaque objects (default: all but the backdrop, floor and
            emitters, and the ``transparent`` ones).
        transparent: names of glass objects scanned separately (two-layer ground truth).
        split: two overlapping scans of the opaque objects, the second moved by a further small
            unknown transform that scan-to-scan ICP must recover.
        stations: > 0: scan the opaque objects from that many scanner stations instead
            (:func:`station_positions`), each keeping the points it sees (:func:`seen_from`)
            with noise along its rays growing with range; the stations' poses are known to the
            file, as a scanner's registered export holds them.
        scan_format: ``ply`` (one file per station, with normals), ``e57`` or ``ptx`` (all
            stations in ``scan.e57`` / ``scan.ptx`` with their scanner positions), ``pts`` (one
            file per station); only ``ply`` without ``stations``.
        units: what the scan files' coordinates are written in (``m``, ``mm``, ``cm``, ``in``;
            the picks stay in metres).
        aligned: False: every station in its own scanner frame (origin at the scanner, a
            random heading about the up direction and up to 2° of tilt), as an unregistered
            export or separate station files hold them; the picks are in the first station's
            frame and ``truth["stations"][k]["scan_from_station"]`` places station ``k``.
        scanner_colors: colours as a scanner's own camera records them (:func:`scanner_colours`:
            another exposure, white balance and tone curve than the light field's), not the
            light field's.
        intensity_only: no colours; an intensity in [0, 1] per point instead
            (:func:`return_intensity`), as a scanner without a camera records; needs an E57,
            PTX or PTS file (PLY holds no intensity).
    Returns the truth document.
    """
    settings = ScanSettings(
        objects=objects,
        transparent=transparent,
        spacing_m=spacing_m,
        noise_m=noise_m,
        outlier_fraction=outlier_fraction,
        holes=holes,
        hole_radius_m=hole_radius_m,
        split=split,
        picks=picks,
        pick_noise_px=pick_noise_px,
        seed=seed,
        stations=stations,
        scan_format=scan_format,
        units=units,
        aligned=aligned,
        scanner_colors=scanner_colors,
        intensity_only=intensity_only,
    )
    return scan_scene(lf_path, scene, out_dir, settings)


def scan_scene(lf_path: str, scene, out_dir: str, settings: ScanSettings) -> dict:
    """Simulate the scans and picks of ``scene`` (rendered as ``lf_path``) that ``settings``
    asks for into ``out_dir`` (see :func:`simulate_scans`); returns the truth document, also
    written as ``truth.json``."""
    s = settings
    rng = np.random.default_rng(s.seed)
    objects, transparent = scanned_objects(scene, s.objects, s.transparent)
    os.makedirs(out_dir, exist_ok=True)
    scanner = _Scanner(s, rng, scene, CentreView.read(lf_path))
    truth = {
        "center_from_scan": scanner.center_from_scan.tolist(),
        "scan_from_world": scanner.scan_from_world.tolist(),
        "noise_m": s.noise_m,
        "spacing_m": s.spacing_m,
        "outlier_fraction": s.outlier_fraction,
        "pick_noise_px": s.pick_noise_px,
        "objects": objects,
        "transparent": transparent,
        "scans": [],
        "units": s.units,
        "hole_radius_m": s.hole_radius_m,
    }
    if s.intensity_only and s.scan_format == ScanFormat.PLY:
        raise ValueError("intensity-only scans need a format that holds intensity (e57, ptx, pts)")
    truth["colours"] = s.colours
    if s.scan_format != ScanFormat.PLY and not s.stations:
        raise ValueError(
            f"scan format {s.scan_format!r} needs stations (the scanner positions it records)"
        )
    if s.stations:
        truth.update(scan_from_stations(scanner, objects, out_dir))
    else:
        truth.update(scan_in_one(scanner, objects, out_dir))
    if transparent:
        glass, _ = scanner.scan_of(transparent, "transparent", False)
        save_scan(scaled(glass, scanner.to_units), os.path.join(out_dir, "glass.ply"))
        truth["scans"].append({"path": "glass.ply", "role": "transparent"})
    truth["picks"] = write_true_picks(scanner, objects, os.path.join(out_dir, "picks.csv"))
    write_truth(out_dir, truth)
    return truth


def scanned_objects(
    scene, objects: list[str] | None, transparent: list[str] | None
) -> tuple[list[str], list[str]]:
    """The opaque and transparent objects to scan, checked against the scene's: ``objects``
    None means all but the backdrop, floor, emitters and the transparent ones."""
    transparent = list(transparent or [])
    names = {o.name for o in scene.objects}
    if objects is None:
        objects = [
            o.name
            for o in scene.objects
            if o.material.material_class not in ("emitter",)
            and o.name not in ("backdrop", "floor")
            and o.name not in transparent
        ]
    for name in objects + transparent:
        if name not in names:
            raise ValueError(f"scene {scene.name!r} has no object {name!r}")
    return objects, transparent


@dataclass(frozen=True)
class CentreView:
    """What the light field's centre view shows: its camera and view, the float32 [Y, X, C]
    image in [0, 1], GT depth (m), labels and edges [Y, X]."""

    camera: CameraGrid
    view: tuple[int, int]
    image: np.ndarray
    depth: np.ndarray
    labels: np.ndarray
    edges: np.ndarray

    @classmethod
    def read(cls, lf_path: str) -> CentreView:
        with LightField(lf_path) as lf:
            camera = lf.camera
            cv, ch = camera.center_view
            depth = lf.gt("depth", cv, ch)
            has_edges = "edges" in lf.gt_names()
            return cls(
                camera,
                (cv, ch),
                lf.center.astype(np.float32) / 255.0,
                depth,
                lf.gt("labels", cv, ch),
                lf.gt("edges", cv, ch) if has_edges else np.zeros(depth.shape, bool),
            )


class _Scanner:
    """One simulated scanning session: the settings, the random stream (in the order the stages
    draw from it), the scene's objects, the centre view and the scanner frame."""

    def __init__(
        self, settings: ScanSettings, rng: np.random.Generator, scene, centre: CentreView
    ) -> None:
        self.s = settings
        self.rng = rng
        self.scene = scene
        self.by_name = {o.name: o for o in scene.objects}
        self.centre = centre
        self.to_units = 1.0 / metres_per_unit(settings.units)
        self.world_from_center = centre.camera.world_from_camera(*centre.view)
        self.place(random_rigid(rng, 30.0, 0.4))

    def place(self, scan_from_world: np.ndarray) -> None:
        """Set the scanner frame (``scan_from_world``) and ``center_from_scan`` with it."""
        self.scan_from_world = scan_from_world
        self.center_from_scan = np.linalg.inv(self.world_from_center) @ np.linalg.inv(
            scan_from_world
        )

    def sampled(self, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """Points [N, 3] and normals [N, 3] sampled anew on the surfaces of ``names``."""
        pts, nrm = [], []
        for name in names:
            mesh = self.by_name[name].mesh
            p, n = sample_surface(mesh.vertices, mesh.faces, self.s.spacing_m, self.rng)
            pts.append(p)
            nrm.append(n)
        return np.concatenate(pts), np.concatenate(nrm)

    def seen_in_centre(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """float64 [N, 2] centre-view pixels of world points, and bool [N] where the centre
        view sees them (inside the image, at the GT depth there)."""
        camera, depth = self.centre.camera, self.centre.depth
        pixels, z = camera.project(points, *self.centre.view)
        x, y = (
            np.round(np.nan_to_num(pixels[:, 0])).astype(int),
            np.round(np.nan_to_num(pixels[:, 1])).astype(int),
        )
        inside = np.isfinite(z) & (x >= 0) & (y >= 0) & (x < camera.width) & (y < camera.height)
        xs, ys = np.where(inside, x, 0), np.where(inside, y, 0)
        return pixels, inside & (np.abs(depth[ys, xs] - z) < max(10 * self.s.noise_m, 2e-3))

    def holes_in(self, points: np.ndarray) -> list:
        """Hole centres on surface points the centre view sees."""
        if self.s.holes <= 0:
            return []
        seen = self.seen_in_centre(points)[1]
        if not seen.any():
            return []
        chosen = self.rng.choice(np.flatnonzero(seen), self.s.holes, replace=False)
        return [points[i].tolist() for i in chosen]

    def point_colours(self, points: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """float32 [N, 3] colours (or None) and [N] intensities (or None) of world points, as
        the scanner's texture camera sees them: bilinear colour where the centre view sees the
        point, grey elsewhere."""
        pixels, seen = self.seen_in_centre(points)
        sampled_colours = sample_bilinear(
            self.centre.image, np.nan_to_num(pixels[:, 0]), np.nan_to_num(pixels[:, 1])
        )
        colors = np.where(seen[:, None], sampled_colours, 0.5).astype(np.float32)
        if self.s.intensity_only:
            return None, return_intensity(colors)
        if self.s.scanner_colors:
            return scanner_colours(colors), None
        return colors, None

    def finished(
        self, points: np.ndarray, normals: np.ndarray, role: str, hole_centres: list
    ) -> Scan:
        """Colours as the scanner's texture camera sees them, holes cut, outliers added, in
        the scanner frame."""
        colors, intensity = self.point_colours(points)
        keep = np.ones(len(points), bool)
        for centre in hole_centres:
            keep &= np.linalg.norm(points - np.asarray(centre), axis=1) > self.s.hole_radius_m
        points, normals = points[keep], normals[keep]
        colors = None if colors is None else colors[keep]
        intensity = None if intensity is None else intensity[keep]
        n_out = int(self.s.outlier_fraction * len(points))
        if n_out:
            points, normals, colors, intensity = self.with_outliers(
                n_out, points, normals, colors, intensity
            )
        return Scan(points, normals, colors, role=role, intensity=intensity).transformed(
            self.scan_from_world
        )

    def with_outliers(self, n_out: int, points, normals, colors, intensity) -> tuple:
        """``n_out`` stray points (random normals, colours and intensities) added within the
        points' bounds padded by 10%."""
        rng = self.rng
        lo, hi = points.min(axis=0), points.max(axis=0)
        pad = 0.1 * (hi - lo)
        stray = rng.uniform(lo - pad, hi + pad, (n_out, 3))
        stray_n = rng.normal(size=(n_out, 3))
        points = np.concatenate([points, stray])
        normals = np.concatenate(
            [normals, stray_n / np.linalg.norm(stray_n, axis=1, keepdims=True)]
        )
        if colors is not None:
            colors = np.concatenate([colors, rng.random((n_out, 3)).astype(np.float32)])
        if intensity is not None:
            intensity = np.concatenate([intensity, rng.random(n_out).astype(np.float32)])
        return points, normals, colors, intensity

    def scan_of(self, names: list[str], role: str, with_holes: bool) -> tuple[Scan, list]:
        """A finished scan of the surfaces of ``names`` with normal-direction noise (and holes),
        and its hole centres."""
        points, normals = self.sampled(names)
        points = points + normals * self.rng.normal(0.0, self.s.noise_m, (len(points), 1))
        hole_centres = self.holes_in(points) if with_holes else []
        return self.finished(points, normals, role, hole_centres), hole_centres


def scan_in_one(scanner: _Scanner, objects: list[str], out_dir: str) -> dict:
    """One scan of the opaque objects (``scan.ply``), or with ``split`` two overlapping halves
    along its main axis, the second moved a little (``scan_a.ply``, ``scan_b.ply``); returns the
    truth's ``holes_world`` and ``scans``."""
    to_units = scanner.to_units
    scan, holes_world = scanner.scan_of(objects, "object", True)
    if not scanner.s.split:
        save_scan(scaled(scan, to_units), os.path.join(out_dir, "scan.ply"))
        return {"holes_world": holes_world, "scans": [{"path": "scan.ply", "role": "object"}]}
    axis = np.linalg.svd(scan.points - scan.points.mean(axis=0), full_matrices=False)[2][0]
    s = (scan.points - scan.points.mean(axis=0)) @ axis
    overlap = 0.15 * (s.max() - s.min())
    first, second = scan.select(s < overlap), scan.select(s > -overlap)
    a_from_b = random_rigid(scanner.rng, 1.0, 0.004)
    save_scan(scaled(first, to_units), os.path.join(out_dir, "scan_a.ply"))
    save_scan(
        scaled(second.transformed(np.linalg.inv(a_from_b)), to_units),
        os.path.join(out_dir, "scan_b.ply"),
    )
    scans = [
        {"path": "scan_a.ply", "role": "object"},
        {"path": "scan_b.ply", "role": "object", "scan_a_from_this": a_from_b.tolist()},
    ]
    return {"holes_world": holes_world, "scans": scans}


def scan_from_stations(scanner: _Scanner, objects: list[str], out_dir: str) -> dict:
    """Scan the opaque objects from ``stations`` scanner stations, each keeping what it sees,
    with range noise; written by :func:`write_stations`. Returns the truth's ``holes_world``,
    ``stations``, ``aligned`` and ``scans`` (and, unaligned, the first station's
    ``center_from_scan`` and ``scan_from_world``)."""
    s, rng = scanner.s, scanner.rng
    world_from_center = scanner.world_from_center
    points, normals = scanner.sampled(objects)
    truth = {"holes_world": scanner.holes_in(points)}
    occluders = [o for o in scanner.scene.objects if o.material.material_class != "emitter"]
    up = -world_from_center[:3, 1]  # camera y points down
    positions = station_positions(
        points.mean(axis=0), world_from_center[:3, 3], up, s.stations, rng
    )
    station_from_world = [station_frame(origin, up, rng) for origin in positions]
    if not s.aligned:  # the picks' frame is the first station's
        scanner.place(station_from_world[0])
        truth["center_from_scan"] = scanner.center_from_scan.tolist()
        truth["scan_from_world"] = scanner.scan_from_world.tolist()
    scan_from_world = scanner.scan_from_world
    station_scans, scan_from_station = [], []
    for k, origin in enumerate(positions):
        if k:  # every station samples the surface anew, as a scanner does
            points, normals = scanner.sampled(objects)
        seen = seen_from(origin, points, normals, occluders)
        rays = points[seen] - origin
        ranges = np.linalg.norm(rays, axis=1, keepdims=True)
        # range noise along the ray, growing with range (noise_m at 2 m)
        normal = rng.normal(0.0, 1.0, (int(seen.sum()), 1))
        noisy = points[seen] + rays / ranges * normal * s.noise_m * ranges / 2.0
        scan = scanner.finished(noisy, normals[seen], "object", truth["holes_world"])
        scan = replace(
            scan,
            origin=scan_from_world[:3, :3] @ origin + scan_from_world[:3, 3],
            station=f"station {k}",
        )
        placed = np.eye(4) if s.aligned else scan_from_world @ np.linalg.inv(station_from_world[k])
        station_scans.append(scan.transformed(np.linalg.inv(placed)))
        scan_from_station.append(placed)
    truth["stations"] = [
        {"origin_world": o.tolist(), "points": len(sc.points), "scan_from_station": t.tolist()}
        for o, sc, t in zip(positions, station_scans, scan_from_station)
    ]
    truth["aligned"] = s.aligned
    truth["scans"] = write_stations(out_dir, station_scans, s.scan_format, s.units)
    return truth


def write_true_picks(scanner: _Scanner, objects: list[str], path: str) -> dict:
    """Write ``picks`` true points of the scanned opaque objects seen in the centre view, away
    from edges, at pixels with ``pick_noise_px`` noise (points in the scanner frame); returns
    the truth's ``picks`` entry."""
    centre = scanner.centre
    camera, depth = centre.camera, centre.depth
    label_of = {o.name: o.label for o in scanner.scene.objects}
    wanted = np.isin(centre.labels, [label_of[n] for n in objects]) & np.isfinite(depth)
    ys, xs = np.nonzero(wanted & ~centre.edges)
    rng = scanner.rng
    chosen = rng.choice(len(ys), min(scanner.s.picks, len(ys)), replace=False)
    pixels = np.stack([xs[chosen], ys[chosen]], axis=1).astype(np.float64)
    world = camera.back_project(pixels, depth[ys[chosen], xs[chosen]], *centre.view)
    scan_from_world = scanner.scan_from_world
    points = world @ scan_from_world[:3, :3].T + scan_from_world[:3, 3]
    noisy = pixels + rng.normal(0.0, scanner.s.pick_noise_px, pixels.shape)
    write_picks(path, noisy, points)
    return {"count": int(len(chosen)), "true_pixels": pixels.tolist()}


#: The simulated scanner camera: exposure, white balance (R, G, B gains) and tone-curve gamma.
SCANNER_CAMERA = {"exposure": 1.5, "white_balance": (0.8, 1.0, 1.3), "gamma": 1.0 / 1.6}


def scanner_colours(srgb: np.ndarray) -> np.ndarray:
    """float32 [N, 3] colours a scanner's own camera records of surface points the light field
    shows as ``srgb`` [N, 3] in [0, 1]: linear light times :data:`SCANNER_CAMERA`'s exposure and
    white balance, clipped, under its power-law tone curve instead of sRGB."""
    linear = linear_from_srgb(np.asarray(srgb, np.float32))
    cam = SCANNER_CAMERA
    return (
        np.clip(linear * cam["exposure"] * np.asarray(cam["white_balance"], np.float32), 0.0, 1.0)
        ** cam["gamma"]
    ).astype(np.float32)


def return_intensity(srgb: np.ndarray) -> np.ndarray:
    """float32 [N] return intensity in [0, 1] of surface points the light field shows as
    ``srgb`` [N, 3]: a laser's return follows the surface's reflectance at its own wavelength,
    modelled as the linear luminance, compressed (``0.1 + 0.8 · Y^0.7``)."""
    luminance = linear_from_srgb(np.asarray(srgb, np.float32)) @ np.array(
        [0.2126, 0.7152, 0.0722], np.float32
    )
    return (0.1 + 0.8 * np.clip(luminance, 0.0, 1.0) ** 0.7).astype(np.float32)


def _simulate(scene, out_dir: str, *, lf_path: str, **options) -> dict:
    """:func:`simulate_scans` in the contract's argument order."""
    return simulate_scans(lf_path, scene, out_dir, **options)


SIMULATOR = Simulator(
    "scanner",
    "laser scans of a rendered scene's objects and picks, in an unknown frame",
    (
        "scan.ply|scan_a.ply, scan_b.ply|scan_K.ply|scan_K.pts|scan.e57|scan.ptx",
        "glass.ply",
        "picks.csv",
        "truth.json",
    ),
    _simulate,
)
