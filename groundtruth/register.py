"""Register scans to a light field and write its ground truth: the ``groundtruth register`` job.

The steps, each a function of this module (or of the module named, re-exported here; the
settings of each step are in :mod:`.register_settings`):

1. :func:`read_inputs`: the scans (every station of an E57/PTX, in metres) and the checked
   picks.
2. The pose of the light field's centre view in the first scan's frame, from the picks
   (:func:`.pose.estimate_pose`).
3. :func:`align_stations` (:mod:`.station_alignment`): every further opaque scan placed onto
   the first (the file's registration checked, ICP, or global registration; a pose graph over
   the overlaps; gated, see :mod:`.stations`), computed on thinned copies without outliers and
   applied to the scans.
4. :func:`build_meshes` (:mod:`.scan_surfaces`): point clouds cropped to what the views see
   (:mod:`.crop`), thinned to half the views' pixel footprint at each point's depth (finer
   detail no view resolves), without outliers, each oriented towards its scanner with its
   per-point noise, merged and meshed (Poisson at the depth the point spacing supports, hole
   fills marked); holes of mesh scans closed.
5. :func:`refine_pose`: optionally automatic correspondences from the rendered scan (pose
   re-estimated) and photometric refinement.
6. The ground truth of every view (:mod:`.scan_truth`) with its uncertainty, written into a
   copy of the light field (:func:`write_groundtruth`).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from lfsynth.core import schema
from lfsynth.core.errors import InputError
from lfsynth.core.job import LightFieldJob
from lfsynth.core.lightfield import LightField
from lfsynth.groundtruth import scans as scanlib
from lfsynth.groundtruth.autopick import auto_correspondences
from lfsynth.groundtruth.photometric import refine_photometric
from lfsynth.groundtruth.picks import Picks, check_picks, read_picks
from lfsynth.groundtruth.pose import estimate_pose, finish_pose
from lfsynth.groundtruth.register_settings import (
    CloudSettings,
    MeshSettings,
    PoseSettings,
    RefineMode,
    RefineSettings,
    RegisterSettings,
    StationSettings,
    TruthSettings,
    TruthViews,
    coverage,
    refine_mode,
)
from lfsynth.groundtruth.scan_formats import load_scans
from lfsynth.groundtruth.scan_surfaces import build_meshes, footprint_voxel
from lfsynth.groundtruth.scan_truth import ScanCaster, Uncertainty
from lfsynth.groundtruth.station_alignment import (
    REGISTRATION_POINTS,
    REGISTRATION_SHARE,
    align_stations,
    registration_voxel,
)

GT_NAMES = schema.REGISTERED_GT_NAMES  # deprecated alias of schema.REGISTERED_GT_NAMES
#: The settings :func:`register` runs with when given none.
DEFAULT_SETTINGS = RegisterSettings()

#: The settings of each stage, re-exported from :mod:`.register_settings`.
__all__ = [
    "CloudSettings",
    "TruthViews",
    "MeshSettings",
    "PoseSettings",
    "RefineMode",
    "RefineSettings",
    "RegisterSettings",
    "StationSettings",
    "TruthSettings",
    "REGISTRATION_POINTS",
    "REGISTRATION_SHARE",
    "align_stations",
    "build_meshes",
    "footprint_voxel",
    "photometric_views",
    "read_inputs",
    "refine_pose",
    "register",
    "registration_voxel",
    "write_groundtruth",
]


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
    settings: RegisterSettings = DEFAULT_SETTINGS,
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
    say = log or (lambda message: None)
    if not scan_specs:
        raise InputError(lf_path, "no scan given (--scan)")
    coverage(settings.truth.coverage)
    refine_mode(settings.refinement.mode)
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
        pose = _picks_pose(picks, camera, settings, job, say)
        camera_in_scan = np.linalg.inv(pose.center_from_scan)[:3, 3]
        with job.timed("align"):
            placed, alignments = align_stations(loaded, camera_in_scan, settings, say)
        with job.timed("mesh"):
            world_from_scan = camera.world_from_camera(*camera.center_view) @ pose.center_from_scan
            cleaned, meshes, noise_models, removed = build_meshes(
                placed, camera, world_from_scan, settings
            )
            del placed
            sigma = _surface_sigma(cleaned, settings)
        say(
            f"meshed {len(meshes)} surface(s): {sum(len(m.faces) for m in meshes)} triangles, "
            f"{sum(int(m.filled.sum()) for m in meshes)} hole fills; scan noise {sigma * 1e3:.3f} "
            "mm"
        )
        pose, report_auto, report_photo = refine_pose(
            pose, picks, view, meshes, cleaned, camera, settings, job, say, lf.view
        )
        uncertainty = Uncertainty(
            pose.center_from_scan,
            pose.covariance,
            _intrinsics_std(lf, settings),
            float(sigma),
        )
        world_from_scan = camera.world_from_camera(*camera.center_view) @ pose.center_from_scan
        caster = ScanCaster(meshes, world_from_scan)
        report = _report(
            lf_path, loaded, cleaned, removed, picks, pose, settings, uncertainty, world_from_scan
        )
        report.update(
            alignment=alignments,
            automatic=report_auto,
            photometric=report_photo,
            range_noise=noise_models,
        )
        _record_provenance(job, lf, report)
        with job.timed("groundtruth"):
            fractions = write_groundtruth(lf, job, caster, uncertainty, report, settings, on_view)
    report.update(fractions)
    report["timings_s"] = {**job.timings, "total_s": sum(job.timings.values())}
    return report


def _surface_sigma(cleaned: list[scanlib.Scan], settings: RegisterSettings) -> float:
    """The scan noise along the normal (m): the setting's, else the largest measured on the
    cleaned scans."""
    sigma = settings.truth.surface_sigma_m
    if sigma is None:
        sigma = max(scanlib.noise_sigma(s.points) for s in cleaned)
    return sigma


def _report(
    lf_path, loaded, cleaned, removed, picks, pose, settings, uncertainty, world_from_scan
) -> dict:
    """The job's report (its ``alignment``, ``automatic``, ``photometric`` and ``range_noise``
    entries left as None, for :func:`register` to fill in their places)."""
    return {
        "input": os.path.abspath(lf_path),
        "scans": _scans_report(loaded, cleaned, removed),
        "picks": {"path": picks.path, "count": len(picks)},
        "pose": pose.report(),
        "alignment": None,
        "automatic": None,
        "photometric": None,
        "surface_sigma_m": uncertainty.surface_sigma_m,
        "range_noise": None,
        "intrinsics_std_px": list(uncertainty.intrinsics_std),
        "world_from_scan": world_from_scan.tolist(),
        "settings": settings.flat(),
        "validity": {
            "band_px": settings.truth.band_px,
            "max_incidence_deg": settings.truth.max_incidence_deg,
        },
    }


def _picks_pose(picks: Picks, camera, settings: RegisterSettings, job, say):
    """The :class:`.pose.Pose` of the centre view from the picks alone (timed as ``pose``)."""
    K = camera.K(*camera.center_view)
    with job.timed("pose"):
        pose = estimate_pose(
            picks, K, camera.resolution, settings.pose.method, settings.pose.max_error_px
        )
    say(
        f"pose from {len(picks)} picks ({settings.pose.method}): reprojection RMS "
        f"{pose.rms_px:.3f} px, {int(pose.inliers.sum())} inliers"
    )
    return pose


def _intrinsics_std(lf: LightField, settings: RegisterSettings) -> tuple[float, ...]:
    """1-sigma (fx, fy, cx, cy) px: the settings', else the light field's calibration
    (``/meta/provenance``), else zero."""
    intrinsics_std = settings.truth.intrinsics_std
    if intrinsics_std is None:
        intrinsics_std = tuple(
            ((lf.meta("provenance") or {}).get("calibration") or {}).get(
                "std_intrinsics", [0.0] * 4
            )[:4]
        )
    return tuple(float(s) for s in intrinsics_std)


def _scans_report(loaded, cleaned, removed) -> list[dict]:
    """One entry of the report per scan as read: its file, station, role and points."""
    return [
        {
            "path": s.path,
            "station": s.station,
            "role": s.role,
            "points": int(len(s.points)),
            "points_meshed": int(len(c.points)),
            "outliers_removed": n,
        }
        for s, c, n in zip(loaded, cleaned, removed)
    ]


def _record_provenance(job, lf: LightField, report: dict) -> None:
    """The job's provenance: the light field's, its capture job as ``source_job``, and the
    registration ``report`` under ``groundtruth``."""
    job.provenance.update(lf.meta("provenance") or {})
    if "job" in job.provenance:  # how the capture itself was made
        job.provenance["source_job"] = job.provenance.pop("job")
    job.provenance["groundtruth"] = report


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
    report_auto = report_photo = None
    used = picks  # the correspondences behind the current pose
    if settings.refinement.auto:
        with job.timed("auto"):
            pose, used, report_auto = _auto_pose(pose, picks, view, meshes, camera, settings, say)
        say(
            f"pose with {report_auto['matches']} automatic correspondences: RMS {pose.rms_px:.3f} "
            f"px, {int(pose.inliers.sum())} inliers"
        )
    if settings.refinement.mode == RefineMode.PHOTOMETRIC:
        with job.timed("photometric"):
            pose, report_photo = _photometric_pose(pose, used, meshes, cleaned, camera, lf_views)
        say(f"photometric refinement: reprojection RMS of the picks {pose.rms_px:.3f} px")
    return pose, report_auto, report_photo


def _auto_pose(pose, picks: Picks, view, meshes, camera, settings: RegisterSettings, say):
    """(pose, correspondences behind it, report): up to two rounds of automatic
    correspondences from the scan rendered at the current pose, each added to the picks and
    the pose re-estimated; a round of fewer than 12 matches keeps the pose it started from."""
    K = camera.K(*camera.center_view)
    world_from_center = camera.world_from_camera(*camera.center_view)
    used = picks
    for attempt in range(2):
        caster = ScanCaster(meshes, world_from_center @ pose.center_from_scan)
        auto = auto_correspondences(
            view, caster, meshes, camera, world_from_center @ pose.center_from_scan
        )
        if len(auto) < 12:
            say(
                f"automatic correspondences: only {len(auto)} matches, kept the pose from "
                f"{'the picks' if attempt == 0 else 'the first round'}"
            )
            break
        used = _combine(picks, auto)
        pose = estimate_pose(
            used, K, camera.resolution, settings.pose.method, settings.pose.max_error_px
        )
    report = {"matches": len(auto), "inliers": int(pose.inliers.sum()), "rms_px": pose.rms_px}
    return pose, used, report


def _photometric_pose(pose, used: Picks, meshes, cleaned, camera, lf_views):
    """(pose, report): the pose refined photometrically against :func:`photometric_views`,
    its residuals those of the correspondences ``used``; the geometric covariance stays
    (conservative)."""
    K = camera.K(*camera.center_view)
    world_from_center = camera.world_from_camera(*camera.center_view)
    caster = ScanCaster(meshes, world_from_center @ pose.center_from_scan)
    refined, report = refine_photometric(
        photometric_views(lf_views, camera),
        caster,
        meshes,
        [s for s in cleaned if s.role == "object"],
        camera,
        pose.center_from_scan,
    )
    finished = finish_pose(
        refined, used.pixels, used.points, K, pose.inliers, pose.method + " + photometric"
    )
    return replace(finished, covariance=pose.covariance, sigma_px=pose.sigma_px), report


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
    per_view = settings.truth.coverage == TruthViews.ALL
    valid_fraction, hits = [], []

    def cast(v: int, h: int) -> dict:
        return caster.view(
            camera, v, h, uncertainty, settings.truth.band_px, settings.truth.max_incidence_deg
        )

    def measured(gt: dict) -> dict:
        valid_fraction.append(float(gt["valid"].mean()))
        hits.append(float(np.isfinite(gt["depth"]).mean()))
        return gt

    with job.writer(camera, **_writer_options(lf, caster, report, per_view)) as writer:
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


def _writer_options(lf: LightField, caster: ScanCaster, report: dict, per_view: bool) -> dict:
    """The keywords of the job's writer: the registered GT of every view (``per_view``) or of
    the reference view, what the light field carries over, the fingerprint of the inputs."""
    names = schema.REGISTERED_GT_NAMES
    two_layer = caster.two_layer
    return {
        "gt": names if per_view else (),
        "reference_gt": () if per_view else names,
        "layers": (1,) if two_layer and per_view else (),
        "reference_layers": (1,) if two_layer and not per_view else (),
        "channels": lf.shape[-1],
        "linear_dtype": lf.file["views_linear"].dtype if "views_linear" in lf.file else None,
        "source": lf.source,
        "scene": lf.scene,
        "category": lf.category,
        "meta": {k: doc for k in ("scene", "render") if (doc := lf.meta(k))},
        "label_names": caster.label_names,
        "material_classes": schema.SCAN_MATERIAL_CLASSES,
        "fingerprint": {
            "input": report["input"],
            "scans": report["scans"],
            "picks": report["picks"],
            "settings": report["settings"],
            "world_from_scan": report["world_from_scan"],
        },
    }
