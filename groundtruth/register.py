"""Register scans to a light field and write its ground truth: the ``groundtruth register`` job.

The steps, each a function of this module:

1. :func:`read_inputs`: the scans (every station of an E57/PTX, in metres) and the checked
   picks.
2. The pose of the light field's centre view in the first scan's frame, from the picks
   (:func:`.pose.estimate_pose`).
3. :func:`align_stations`: every further opaque scan placed onto the first (the file's
   registration checked, ICP, or global registration; a pose graph over the overlaps; gated, see
   :mod:`.stations`), computed on thinned copies without outliers and applied to the scans.
4. :func:`build_meshes`: point clouds cropped to what the views see (:mod:`.crop`), thinned
   to half the views' pixel footprint at each point's depth (finer detail no view resolves),
   without outliers, each oriented towards its scanner with its per-point noise, merged and
   meshed (Poisson at the depth the point spacing supports, hole fills marked); holes of mesh
   scans closed.
5. :func:`refine_pose`: optionally automatic correspondences from the rendered scan (pose
   re-estimated) and photometric refinement.
6. The ground truth of every view (:mod:`.render`) with its uncertainty, written into a copy of
   the light field (:func:`write_groundtruth`).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from lfsynth.core import schema
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.crop import cropped
from lfsynth.groundtruth.meshing import fill_holes, mesh_from_points
from lfsynth.groundtruth.picks import Picks, check_picks, read_picks
from lfsynth.groundtruth.pose import estimate_pose, finish_pose
from lfsynth.groundtruth.scan_formats import load_scans
from lfsynth.groundtruth.scan_noise import fit_range_noise, with_point_sigma
from lfsynth.groundtruth.scan_truth import (
    BAND_PX,
    MATERIAL_CLASSES,
    MAX_INCIDENCE_DEG,
    ScanCaster,
    Uncertainty,
)
from lfsynth.groundtruth.stations import Gates, register_stations

GT_NAMES = schema.REGISTERED_GT_NAMES  # deprecated name


@dataclass(frozen=True)
class RegisterSettings:
    """Settings of :func:`register` (the CLI flags of ``lfsynth groundtruth register``).

    Attributes:
        method: pose estimator, ``pycolmap`` or ``opencv``.
        max_error_px: RANSAC inlier threshold of the pose.
        auto: add automatic correspondences (rendered scan ↔ centre view) and re-estimate.
        refine: ``none`` or ``photometric``.
        outliers: point-cloud outlier removal, ``statistical``, ``radius``, ``density`` or ``none``.
        align: place further opaque scans onto the first (:mod:`.stations`); False: take
            them as they are.
        min_overlap: least fraction of a placed scan's points that must overlap the scans
            placed before it (:class:`.stations.Gates`).
        crop: crop point clouds to what the views see before meshing (:mod:`.crop`).
        thin: average point clouds on voxels of half the centre view's pixel footprint at
            their depth before meshing (:func:`.scans.thinned`).
        poisson_depth: octree depth of Poisson meshing (None: from the point spacing).
        poisson_threads: threads of the Poisson solve (None: every core for more than a
            million points, else one; one gives the same bits on every run:
            :func:`.meshing._poisson`).
        max_hole_m: holes of mesh scans up to this size (m) are closed by marked triangles
            (None: a tenth of the scan's extent).
        band_px, max_incidence_deg: validity mask (see :mod:`.render`).
        intrinsics_std: 1-sigma (fx, fy, cx, cy) px; None: from the light field's calibration
            (``/meta/provenance`` of a gantry capture), else zero.
        surface_sigma_m: scan noise along the normal; None: measured on the scans.
        coverage: ``all`` views or ``center`` only.
        units: what the scans' coordinates are in (``m``, ``mm``, ``cm``, ``in``).
    """

    method: str = "pycolmap"
    max_error_px: float = 4.0
    auto: bool = False
    refine: str = "none"
    outliers: str = "statistical"
    align: bool = True
    min_overlap: float = Gates.min_fitness
    crop: bool = True
    thin: bool = True
    poisson_depth: int | None = None
    poisson_threads: int | None = None
    max_hole_m: float | None = None
    band_px: int = BAND_PX
    max_incidence_deg: float = MAX_INCIDENCE_DEG
    intrinsics_std: tuple | None = None
    surface_sigma_m: float | None = None
    coverage: str = "all"
    units: str = "m"


def _combine(a: Picks, b: Picks) -> Picks:
    return Picks(
        np.concatenate([a.pixels, b.pixels]),
        np.concatenate([a.points, b.points]),
        a.names + b.names,
        a.path,
    )


def register(
    lf_path: str,
    scan_specs: list[tuple[str, str]],
    picks_path: str,
    out: str,
    settings: RegisterSettings = RegisterSettings(),
    *,
    overwrite: bool = False,
    log=None,
    on_view=None,
) -> dict:
    """Register ``scan_specs`` (``(path, role)``, role ``object`` or ``transparent``; the picks'
    3-D points are in the first scan's frame) to the light field ``lf_path`` and write it with
    the registered ground truth to ``out``. Returns the report (also in ``/meta/provenance``
    under ``groundtruth``; the timings in its ``job`` entry).

    Raises:
        InputError: the output may not be written; unreadable light field, scans or picks; too
            few, degenerate or outside picks.
    """
    from lfsynth.core.job import LightFieldJob

    say = log or (lambda message: None)
    if not scan_specs:
        raise InputError(lf_path, "no scan given (--scan)")
    if settings.coverage not in ("all", "center"):
        raise ValueError(f"coverage must be 'all' or 'center', got {settings.coverage!r}")
    if settings.refine not in ("none", "photometric"):
        raise ValueError(f"unknown refinement {settings.refine!r} (none, photometric)")
    job = LightFieldJob(
        out,
        inputs=[lf_path, picks_path, *(path for path, _ in scan_specs)],
        overwrite=overwrite,
        command="groundtruth register",
    )
    with LightField(lf_path) as lf:
        with job.timed("read"):
            camera = lf.camera
            view = lf.center
            if view.shape[-1] == 1:
                view = np.repeat(view, 3, axis=-1)
            loaded, picks = read_inputs(scan_specs, picks_path, camera, settings)
        K = camera.K(*camera.center_view)
        with job.timed("pose"):
            pose = estimate_pose(
                picks, K, camera.resolution, settings.method, settings.max_error_px
            )
        say(
            f"pose from {len(picks)} picks ({settings.method}): reprojection RMS {pose.rms_px:.3f} px, {int(pose.inliers.sum())} inliers"
        )
        camera_in_scan = np.linalg.inv(pose.center_from_scan)[:3, 3]
        with job.timed("align"):
            placed, alignments = align_stations(loaded, camera_in_scan, settings, say)
        with job.timed("mesh"):
            world_from_scan = camera.world_from_camera(*camera.center_view) @ pose.center_from_scan
            cleaned, meshes, noise_models, removed = build_meshes(
                placed, camera, world_from_scan, settings
            )
            del placed
            sigma = settings.surface_sigma_m
            if sigma is None:
                sigma = max(scanlib.noise_sigma(s.points) for s in cleaned)
        say(
            f"meshed {len(meshes)} surface(s): {sum(len(m.faces) for m in meshes)} triangles, {sum(int(m.filled.sum()) for m in meshes)} hole fills; scan noise {sigma * 1e3:.3f} mm"
        )
        pose, report_auto, report_photo = refine_pose(
            pose, picks, view, meshes, cleaned, camera, settings, job, say, lf.view
        )

        intrinsics_std = settings.intrinsics_std
        if intrinsics_std is None:
            intrinsics_std = tuple(
                ((lf.meta("provenance") or {}).get("calibration") or {}).get(
                    "std_intrinsics", [0.0] * 4
                )[:4]
            )
        uncertainty = Uncertainty(
            pose.center_from_scan,
            pose.covariance,
            tuple(float(s) for s in intrinsics_std),
            float(sigma),
        )
        world_from_scan = camera.world_from_camera(*camera.center_view) @ pose.center_from_scan
        caster = ScanCaster(meshes, world_from_scan)
        report = {
            "input": os.path.abspath(lf_path),
            "scans": [
                {
                    "path": s.path,
                    "station": s.station,
                    "role": s.role,
                    "points": int(len(s.points)),
                    "points_meshed": int(len(c.points)),
                    "outliers_removed": n,
                }
                for s, c, n in zip(loaded, cleaned, removed)
            ],
            "picks": {"path": picks.path, "count": len(picks)},
            "pose": pose.report(),
            "alignment": alignments,
            "automatic": report_auto,
            "photometric": report_photo,
            "surface_sigma_m": float(sigma),
            "range_noise": noise_models,
            "intrinsics_std_px": list(uncertainty.intrinsics_std),
            "world_from_scan": world_from_scan.tolist(),
            "settings": {
                k: (list(v) if isinstance(v, tuple) else v) for k, v in settings.__dict__.items()
            },
            "validity": {
                "band_px": settings.band_px,
                "max_incidence_deg": settings.max_incidence_deg,
            },
        }
        job.provenance.update(lf.meta("provenance") or {})
        if "job" in job.provenance:  # how the capture itself was made
            job.provenance["source_job"] = job.provenance.pop("job")
        job.provenance["groundtruth"] = report
        with job.timed("groundtruth"):
            fractions = write_groundtruth(lf, job, caster, uncertainty, report, settings, on_view)
    report.update(fractions)
    report["timings_s"] = {**job.timings, "total_s": sum(job.timings.values())}
    return report


def read_inputs(
    scan_specs, picks_path: str, camera, settings: RegisterSettings
) -> tuple[list[scanlib.Scan], Picks]:
    """The scans as read (one per station, metres) and the checked picks.

    Raises:
        InputError: an unreadable scan or picks file, a transparent first scan, picks outside
            the image, or a scan of fewer than 100 points.
    """
    loaded = [scan for path, role in scan_specs for scan in load_scans(path, role, settings.units)]
    if loaded[0].role == "transparent":
        raise InputError(
            loaded[0].path,
            "the first scan holds the picks' frame and must be an opaque object scan",
        )
    for scan in loaded:
        if len(scan.points) < 100:
            raise InputError(scan.path, f"{scan.name}: only {len(scan.points)} points")
    picks = read_picks(picks_path)
    check_picks(picks, camera.resolution)
    return loaded, picks


#: About how many points of each station the station registration keeps (:func:`registration_voxel`).
REGISTRATION_POINTS = 300_000
#: Points of a station registration averages into each point it keeps, at most: a random share
#: of a denser station goes in (the averages only steady the fit; sorting every point into its
#: voxel cost seconds a station).
REGISTRATION_SHARE = 4


def align_stations(
    scans: list[scanlib.Scan], camera_in_scan: np.ndarray, settings: RegisterSettings, say
) -> tuple[list[scanlib.Scan], list[dict]]:
    """The scans with every further opaque one placed in the first scan's frame, and one report
    per placed scan. The placements (:func:`.stations.register_stations`; ``camera_in_scan``
    float64 [3] orients the normals of scans without a scanner position) are computed on copies
    thinned to :func:`registration_voxel` (from a random share of the points where a station
    has more than :data:`REGISTRATION_SHARE` for each point it keeps) and without outliers,
    then applied to the scans.

    Raises:
        InputError: a scan that cannot be registered (names it and its overlap).
    """
    objects = [i for i, s in enumerate(scans) if s.role == "object"]
    if not settings.align or len(objects) < 2:
        return scans, []
    rng = np.random.default_rng(0)
    copies = []
    for i in objects:
        scan = scans[i]
        if not scan.is_mesh:  # positions only: registration estimates its own normals
            scan = replace(scan, normals=None, colors=None, intensity=None, sigma=None)
            if (
                len(scan.points) > REGISTRATION_SHARE * REGISTRATION_POINTS
            ):  # a random share, a few points to each voxel of the grid below
                scan = scan.select(
                    np.flatnonzero(
                        rng.random(len(scan.points))
                        < REGISTRATION_SHARE * REGISTRATION_POINTS / len(scan.points)
                    )
                )
        copies.append(scan)
    voxel = registration_voxel(copies)
    copies = [
        s if s.is_mesh else scanlib.remove_outliers(scanlib.thinned(s, voxel), settings.outliers)[0]
        for s in copies
    ]
    by_file = [
        s.origin is not None and any(t.path == s.path for t in copies[:k])
        for k, s in enumerate(copies)
    ]
    placements = register_stations(
        copies,
        camera_in_scan,
        Gates(min_fitness=settings.min_overlap),
        registered_by_file=by_file,
        say=say,
    )
    placed = list(scans)
    for i, placement in zip(objects, placements):
        if not np.array_equal(
            placement.reference_from_station, np.eye(4)
        ):  # stations a file registers mostly stay
            placed[i] = scans[i].transformed(placement.reference_from_station)
    return placed, [p.report(s) for s, p in zip(copies[1:], placements[1:])]


def registration_voxel(scans: list[scanlib.Scan], most_points: int = REGISTRATION_POINTS) -> float:
    """The voxel (m) station registration works on: the first scan's median point spacing
    (:func:`.scans.sampled_spacing`), coarsened to 1/1500 of its extent, and further until the
    largest point cloud keeps about ``most_points`` (:func:`.scans.voxel_for`): millions of
    points add nothing to a rigid fit, and every step of the registration is linear in them or
    worse."""
    reference = scans[0].points
    sample = reference[
        np.random.default_rng(0).choice(len(reference), min(len(reference), 200000), replace=False)
    ]
    finest = max(scanlib.sampled_spacing(reference), scanlib.extent(sample) / 1500.0)
    clouds = [s.points for s in scans if not s.is_mesh]  # meshes are registered as they are
    return scanlib.voxel_for(max(clouds, key=len), most_points, finest) if clouds else finest


def photometric_views(lf_views, camera) -> dict[tuple[int, int], np.ndarray]:
    """``{(v, h): uint8 [Y, X, 3]}``: the centre and the corner views that photometric
    refinement aligns with (``lf_views(v, h)`` reads one)."""
    V, H = camera.grid
    keys = dict.fromkeys([camera.center_view, (0, 0), (0, H - 1), (V - 1, 0), (V - 1, H - 1)])
    views = {}
    for key in keys:
        image = lf_views(*key)
        views[key] = np.repeat(image, 3, axis=-1) if image.shape[-1] == 1 else image
    return views


def refine_pose(
    pose,
    picks: Picks,
    view,
    meshes,
    cleaned,
    camera,
    settings: RegisterSettings,
    job,
    say,
    lf_views,
):
    """Automatic correspondences (against the centre ``view``) and photometric refinement
    (against the views ``lf_views(v, h)`` reads, :func:`photometric_views`), as the settings
    ask: the refined :class:`.pose.Pose` and the two reports (None when not run)."""
    K = camera.K(*camera.center_view)
    world_from_center = camera.world_from_camera(*camera.center_view)
    report_auto = report_photo = None
    used = picks  # the correspondences behind the current pose
    if settings.auto:
        from lfsynth.groundtruth.autopick import auto_correspondences

        with job.timed("auto"):
            for attempt in range(2):
                caster = ScanCaster(meshes, world_from_center @ pose.center_from_scan)
                auto = auto_correspondences(
                    view, caster, meshes, camera, world_from_center @ pose.center_from_scan
                )
                if len(auto) < 12:
                    say(
                        f"automatic correspondences: only {len(auto)} matches, kept the pose from {'the picks' if attempt == 0 else 'the first round'}"
                    )
                    break
                used = _combine(picks, auto)
                pose = estimate_pose(
                    used, K, camera.resolution, settings.method, settings.max_error_px
                )
        report_auto = {
            "matches": len(auto),
            "inliers": int(pose.inliers.sum()),
            "rms_px": pose.rms_px,
        }
        say(
            f"pose with {len(auto)} automatic correspondences: RMS {pose.rms_px:.3f} px, {int(pose.inliers.sum())} inliers"
        )
    if settings.refine == "photometric":
        from lfsynth.groundtruth.photometric import refine_photometric

        with job.timed("photometric"):
            caster = ScanCaster(meshes, world_from_center @ pose.center_from_scan)
            refined, report_photo = refine_photometric(
                photometric_views(lf_views, camera),
                caster,
                meshes,
                [s for s in cleaned if s.role == "object"],
                camera,
                pose.center_from_scan,
            )
            # the geometric covariance stays (conservative); residuals are those of the refined pose
            pose = replace(
                finish_pose(
                    refined,
                    used.pixels,
                    used.points,
                    K,
                    pose.inliers,
                    pose.method + " + photometric",
                ),
                covariance=pose.covariance,
                sigma_px=pose.sigma_px,
            )
        say(f"photometric refinement: reprojection RMS of the picks {pose.rms_px:.3f} px")
    return pose, report_auto, report_photo


def write_groundtruth(
    lf: LightField,
    job,
    caster: ScanCaster,
    uncertainty: Uncertainty,
    report: dict,
    settings: RegisterSettings,
    on_view,
) -> dict:
    """Write the light field with the registered GT (the job's skeleton); returns the valid
    fractions. The next view's GT is cast in a worker thread while this one is written."""
    camera = lf.camera
    cv, ch = camera.center_view
    per_view = settings.coverage == "all"
    two_layer = caster.two_layer
    cast = lambda v, h: caster.view(
        camera, v, h, uncertainty, settings.band_px, settings.max_incidence_deg
    )  # noqa: E731
    valid_fraction, hits = [], []

    def measured(gt: dict) -> dict:
        valid_fraction.append(float(gt["valid"].mean()))
        hits.append(float(np.isfinite(gt["depth"]).mean()))
        return gt

    with job.writer(
        camera,
        gt=GT_NAMES if per_view else (),
        reference_gt=() if per_view else GT_NAMES,
        layers=(1,) if two_layer and per_view else (),
        reference_layers=(1,) if two_layer and not per_view else (),
        channels=lf.shape[-1],
        linear_dtype=lf.file["views_linear"].dtype if "views_linear" in lf.file else None,
        source=lf.source,
        scene=lf.scene,
        category=lf.category,
        meta={k: doc for k in ("scene", "render") if (doc := lf.meta(k))},
        label_names=caster.label_names,
        material_classes=MATERIAL_CLASSES,
        fingerprint={
            "input": report["input"],
            "scans": report["scans"],
            "picks": report["picks"],
            "settings": report["settings"],
            "world_from_scan": report["world_from_scan"],
        },
    ) as writer:
        if not per_view and writer.reference_pending:
            gt = measured(cast(cv, ch))
            writer.write_reference_gt(layers=gt.pop("layers", None), **gt)
        pending = writer.pending()
        with ThreadPoolExecutor(max_workers=1) as pool:
            ahead = pool.submit(cast, *pending[0]) if per_view and pending else None
            for i, (v, h) in enumerate(pending):
                linear = lf.view_linear(v, h)
                if per_view:
                    gt = measured(ahead.result())
                    if i + 1 < len(pending):
                        ahead = pool.submit(cast, *pending[i + 1])
                    writer.write_view(
                        v, h, lf.view(v, h), linear=linear, layers=gt.pop("layers", None), **gt
                    )
                else:
                    writer.write_view(v, h, lf.view(v, h), linear=linear)
                if on_view is not None:
                    on_view(v, h)
        fractions = {}
        if valid_fraction:
            fractions = {
                "valid_fraction_mean": float(np.mean(valid_fraction)),
                "valid_fraction_of_hits": float(np.sum(valid_fraction) / max(np.sum(hits), 1e-12)),
            }
        report.update(fractions)
    return fractions


def build_meshes(
    scans: list[scanlib.Scan], camera, world_from_scan: np.ndarray, settings: RegisterSettings
) -> tuple[list[scanlib.Scan], list[scanlib.Scan], list[dict], list[int]]:
    """Returns the point clouds as meshed — cropped to the views (``settings.crop``;
    ``world_from_scan`` float64 [4, 4] places the first scan's frame in the light field's
    world), thinned to half the centre view's pixel footprint at their depth
    (``settings.thin``), without outliers —; the mesh surfaces for the ray caster: opaque
    clouds, each oriented towards its own scanner and with its per-point noise (:mod:`.noise`,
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
        if scan.is_mesh:
            cleaned.append(scan)
            removed.append(0)
            continue
        kept = cropped(scan, camera, world_from_scan) if settings.crop else scan
        if len(kept.points) < 100:
            raise InputError(
                scan.path,
                f"{scan.name}: only {len(kept.points)} of its {len(scan.points)} points lie in the light field's views; is the pose (the picks) right?",
            )
        if settings.thin:
            voxel = footprint_voxel(kept.points, camera, world_from_scan)
            if scanlib.sampled_spacing(kept.points) < 0.5 * np.median(
                voxel
            ):  # else averaging gains little and coarsens the spacing Poisson's depth follows
                kept = scanlib.thinned(kept, voxel)
        clean, n = scanlib.cleaned_with_normals(kept, settings.outliers, camera_in_scan)
        if len(clean.points) < 100:
            raise InputError(
                scan.path,
                f"{scan.name}: only {len(clean.points)} points left after outlier removal",
            )
        cleaned.append(clean)
        removed.append(n)
    models = []

    def prepared(scan: scanlib.Scan) -> scanlib.Scan:
        """Intensity as grey colour where it has no colours and, unless the settings fix the
        noise, per-point sigma."""
        scan = replace(scan, colors=scanlib.appearance(scan))
        if settings.surface_sigma_m is not None:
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
                settings.poisson_depth,
                toward=camera_in_scan,
                threads=settings.poisson_threads,
                viewpoint=camera_in_scan,
            )
        )
    for scan in cleaned:
        if scan.is_mesh:
            extent = float(np.linalg.norm(scan.points.max(axis=0) - scan.points.min(axis=0)))
            meshes.append(
                fill_holes(
                    scan, settings.max_hole_m if settings.max_hole_m is not None else 0.1 * extent
                )
            )
        elif scan.role == "transparent":
            meshes.append(
                mesh_from_points(
                    prepared(scan),
                    settings.poisson_depth,
                    toward=camera_in_scan,
                    threads=settings.poisson_threads,
                )
            )
    return cleaned, meshes, models, removed


def footprint_voxel(points_scan: np.ndarray, camera, world_from_scan: np.ndarray) -> np.ndarray:
    """float64 [N] m: half the centre view's pixel footprint (depth / focal length) at each
    scan-frame point (float64 [N, 3]); points behind the camera get the largest."""
    center_from_scan = (
        np.linalg.inv(camera.world_from_camera(*camera.center_view)) @ world_from_scan
    )
    z = points_scan @ center_from_scan[2, :3] + center_from_scan[2, 3]
    z = np.where(z > 0, z, np.max(z, initial=1.0))
    return 0.5 * np.maximum(z, 1e-3) / camera.focal_length_px
