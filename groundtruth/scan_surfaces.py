"""Step 4 of :mod:`.register`: the surfaces the ground truth is cast from, built from the placed
scans (point clouds cropped, thinned, cleaned, merged and meshed; holes of mesh scans closed).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lfsynth.core.errors import InputError
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.crop import cropped
from lfsynth.groundtruth.meshing import fill_holes, mesh_from_points
from lfsynth.groundtruth.register_settings import CloudSettings, RegisterSettings
from lfsynth.groundtruth.scan_noise import fit_range_noise, with_point_sigma


def build_meshes(
    scans: list[scanlib.Scan], camera, world_from_scan: np.ndarray, settings: RegisterSettings
) -> tuple[list[scanlib.Scan], list[scanlib.Scan], list[dict], list[int]]:
    """Returns the point clouds as meshed — cropped to the views (``settings.clouds.crop``;
    ``world_from_scan`` float64 [4, 4] places the first scan's frame in the light field's
    world), thinned to half the centre view's pixel footprint at their depth
    (``settings.clouds.thin``), without outliers —; the mesh surfaces for the ray caster: opaque
    clouds, each oriented towards its own scanner and with its per-point noise (:mod:`.scan_noise`,
    unless the settings fix it), merged into one Poisson mesh; transparent clouds meshed one by
    one; mesh scans with their holes closed (fills marked); the noise model fitted to each
    station that records its scanner; and the outliers removed from each scan.

    Raises:
        InputError: a cloud with fewer than 100 points in the views or left after outlier
            removal.
    """
    camera_in_scan = (
        np.linalg.inv(world_from_scan)
        @ np.append(camera.world_from_camera(*camera.center_view)[:3, 3], 1.0)
    )[:3]
    cleaned, removed = [], []
    for scan in scans:
        clean, n = (
            (scan, 0)
            if scan.is_mesh
            else _cleaned_cloud(scan, camera, world_from_scan, camera_in_scan, settings.clouds)
        )
        cleaned.append(clean)
        removed.append(n)
    meshes, models = _surfaces(cleaned, camera_in_scan, settings)
    return cleaned, meshes, models, removed


def _cleaned_cloud(
    scan: scanlib.Scan,
    camera,
    world_from_scan: np.ndarray,
    camera_in_scan: np.ndarray,
    settings: CloudSettings,
) -> tuple[scanlib.Scan, int]:
    """A point cloud as :func:`build_meshes` meshes it (cropped, thinned, without outliers,
    with normals) and the number of outliers removed."""
    kept = cropped(scan, camera, world_from_scan) if settings.crop else scan
    if len(kept.points) < 100:
        raise InputError(
            scan.path,
            f"{scan.name}: only {len(kept.points)} of its {len(scan.points)} points lie in the "
            "light field's views; is the pose (the picks) right?",
        )
    if settings.thin:
        voxel = footprint_voxel(kept.points, camera, world_from_scan)
        # else averaging gains little and coarsens the spacing Poisson's depth follows
        if scanlib.sampled_spacing(kept.points) < 0.5 * np.median(voxel):
            kept = scanlib.thinned(kept, voxel)
    clean, n = scanlib.cleaned_with_normals(kept, settings.outliers, camera_in_scan)
    if len(clean.points) < 100:
        raise InputError(
            scan.path,
            f"{scan.name}: only {len(clean.points)} points left after outlier removal",
        )
    return clean, n


def _surfaces(
    cleaned: list[scanlib.Scan], camera_in_scan: np.ndarray, settings: RegisterSettings
) -> tuple[list[scanlib.Scan], list[dict]]:
    """The mesh surfaces of :func:`build_meshes` and the noise model of each station."""
    models = []
    meshing = settings.meshing

    def prepared(scan: scanlib.Scan) -> scanlib.Scan:
        """Intensity as grey colour where it has no colours and, unless the settings fix the
        noise, per-point sigma."""
        scan = replace(scan, colors=scanlib.appearance(scan))
        if settings.truth.surface_sigma_m is not None:
            return scan
        model = fit_range_noise(scan)
        if model is not None:
            models.append({"scan": scan.path, "station": scan.station, **model.report()})
        return with_point_sigma(scan, model)

    meshes = []
    clouds = [prepared(s) for s in cleaned if not s.is_mesh and s.role == "object"]
    if clouds:
        meshes.append(
            mesh_from_points(
                scanlib.merged(clouds),
                meshing.poisson_depth,
                toward=camera_in_scan,
                threads=meshing.poisson_threads,
                viewpoint=camera_in_scan,
            )
        )
    for scan in cleaned:
        if scan.is_mesh:
            extent = float(np.linalg.norm(scan.points.max(axis=0) - scan.points.min(axis=0)))
            hole = meshing.max_hole_m if meshing.max_hole_m is not None else 0.1 * extent
            meshes.append(fill_holes(scan, hole))
        elif scan.role == "transparent":
            meshes.append(
                mesh_from_points(
                    prepared(scan),
                    meshing.poisson_depth,
                    toward=camera_in_scan,
                    threads=meshing.poisson_threads,
                )
            )
    return meshes, models


def footprint_voxel(points_scan: np.ndarray, camera, world_from_scan: np.ndarray) -> np.ndarray:
    """float64 [N] m: half the centre view's pixel footprint (depth / focal length) at each
    scan-frame point (float64 [N, 3]); points behind the camera get the largest."""
    center_from_scan = (
        np.linalg.inv(camera.world_from_camera(*camera.center_view)) @ world_from_scan
    )
    z = points_scan @ center_from_scan[2, :3] + center_from_scan[2, 3]
    z = np.where(z > 0, z, np.max(z, initial=1.0))
    return 0.5 * np.maximum(z, 1e-3) / camera.focal_length_px
