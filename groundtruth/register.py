"""Register scans to a light field and write its ground truth: the ``groundtruth register`` job.

Order of work: read the light field and the scans → clean point clouds (outlier removal) →
pose from the picks → align further scans to the first (point-to-plane ICP) and merge point
clouds → mesh them (Poisson, hole fills marked) or close the holes of mesh scans → optionally
automatic correspondences from the rendered scan (pose re-estimated) and photometric
refinement → ground truth of every view (:mod:`.render`) into a copy of the light field.
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from lfsynth.errors import InputError
from lfsynth.lightfield import LightField

from . import scans as scanlib
from .meshing import fill_holes, mesh_from_points
from .align import align_scan
from .picks import Picks, check_picks, read_picks
from .pose import estimate_pose, finish_pose
from .render import BAND_PX, MATERIAL_CLASSES, MAX_INCIDENCE_DEG, ScanCaster, Uncertainty

GT_NAMES = ("depth", "disparity", "valid", "edges", "normals", "labels", "material", "depth_sigma")


@dataclass(frozen=True)
class RegisterSettings:
    """Settings of :func:`register` (the CLI flags of ``lfsynth groundtruth register``).

    Attributes:
        method: pose estimator, ``pycolmap`` or ``opencv``.
        max_error_px: RANSAC inlier threshold of the pose.
        auto: add automatic correspondences (rendered scan ↔ centre view) and re-estimate.
        refine: ``none`` or ``photometric``.
        outliers: point-cloud outlier removal, ``statistical``, ``radius``, ``density`` or ``none``.
        align: ICP-align further opaque scans onto the first.
        poisson_depth: octree depth of Poisson meshing (None: from the point spacing).
        max_hole_m: holes of mesh scans up to this size (m) are closed by marked triangles
            (None: a tenth of the scan's extent).
        band_px, max_incidence_deg: validity mask (see :mod:`.render`).
        intrinsics_std: 1-sigma (fx, fy, cx, cy) px; None: from the light field's calibration
            (``/meta/provenance`` of a gantry capture), else zero.
        surface_sigma_m: scan noise along the normal; None: measured on the scans.
        coverage: ``all`` views or ``center`` only.
    """

    method: str = "pycolmap"
    max_error_px: float = 4.0
    auto: bool = False
    refine: str = "none"
    outliers: str = "statistical"
    align: bool = True
    poisson_depth: int | None = None
    max_hole_m: float | None = None
    band_px: int = BAND_PX
    max_incidence_deg: float = MAX_INCIDENCE_DEG
    intrinsics_std: tuple | None = None
    surface_sigma_m: float | None = None
    coverage: str = "all"


def _combine(a: Picks, b: Picks) -> Picks:
    return Picks(np.concatenate([a.pixels, b.pixels]), np.concatenate([a.points, b.points]), a.names + b.names, a.path)


def register(lf_path: str, scan_specs: list[tuple[str, str]], picks_path: str, out: str, settings: RegisterSettings = RegisterSettings(), *, overwrite: bool = False, log=None, on_view=None) -> dict:
    """Register ``scan_specs`` (``(path, role)``, role ``object`` or ``transparent``; the picks'
    3-D points are in the first scan's frame) to the light field ``lf_path`` and write it with
    the registered ground truth to ``out``. Returns the report (also in ``/meta/provenance``).

    Raises:
        InputError: unreadable light field, scans or picks; too few, degenerate or outside picks.
    """
    from lfsynth.writer import LightFieldWriter

    say = log or (lambda message: None)
    if os.path.abspath(out) == os.path.abspath(lf_path):
        raise InputError(out, "the output must be a new file, not the input light field")
    if not scan_specs:
        raise InputError(lf_path, "no scan given (--scan)")
    if settings.coverage not in ("all", "center"):
        raise ValueError(f"coverage must be 'all' or 'center', got {settings.coverage!r}")
    timings = {}
    t0 = time.perf_counter()
    lf = LightField(lf_path)
    try:
        camera = lf.camera
        cv, ch = camera.center_view
        view = lf.center
        if view.shape[-1] == 1:
            view = np.repeat(view, 3, axis=-1)
        provenance = lf.meta("provenance") or {}
        scene_meta, render_meta = lf.meta("scene"), lf.meta("render")
        K = camera.K(cv, ch)

        loaded = [scanlib.load_scan(path, role) for path, role in scan_specs]
        if loaded[0].role == "transparent":
            raise InputError(loaded[0].path, "the first scan holds the picks' frame and must be an opaque object scan")
        picks = read_picks(picks_path)
        check_picks(picks, camera.resolution)
        cleaned, removed = [], []
        for scan in loaded:
            clean, n = scanlib.remove_outliers(scan, settings.outliers)
            if len(clean.points) < 100:
                raise InputError(scan.path, f"only {len(clean.points)} points left after outlier removal")
            cleaned.append(clean)
            removed.append(n)
        timings["read_s"] = time.perf_counter() - t0

        t = time.perf_counter()
        pose = estimate_pose(picks, K, camera.resolution, settings.method, settings.max_error_px)
        timings["pose_s"] = time.perf_counter() - t
        say(f"pose from {len(picks)} picks ({settings.method}): reprojection RMS {pose.rms_px:.3f} px, {int(pose.inliers.sum())} inliers")

        t = time.perf_counter()
        alignments = []
        reference = cleaned[0]
        for i, scan in enumerate(cleaned[1:], start=1):
            if scan.role == "object" and settings.align:
                result = align_scan(scan, reference)
                cleaned[i] = scan.transformed(result.target_from_source)
                alignments.append({"scan": scan.path, "target_from_source": result.target_from_source.tolist(), "fitness": result.fitness, "rmse_m": result.rmse_m})
                say(f"aligned {os.path.basename(scan.path)} to {os.path.basename(reference.path)}: fitness {result.fitness:.3f}, RMSE {result.rmse_m * 1e3:.3f} mm")
        timings["align_s"] = time.perf_counter() - t

        t = time.perf_counter()
        camera_in_scan = np.linalg.inv(pose.center_from_scan)[:3, 3]
        sigma = settings.surface_sigma_m
        if sigma is None:
            sigma = max(scanlib.noise_sigma(s.points) for s in cleaned)
        meshes = _meshes(cleaned, settings, camera_in_scan)
        timings["mesh_s"] = time.perf_counter() - t
        say(f"meshed {len(meshes)} surface(s): {sum(len(m.faces) for m in meshes)} triangles, {sum(int(m.filled.sum()) for m in meshes)} hole fills; scan noise {sigma * 1e3:.3f} mm")

        world_from_center = camera.world_from_camera(cv, ch)
        report_auto = None
        used = picks  # the correspondences behind the current pose
        if settings.auto:
            from .autopick import auto_correspondences

            t = time.perf_counter()
            for attempt in range(2):
                caster = ScanCaster(meshes, world_from_center @ pose.center_from_scan)
                auto = auto_correspondences(view, caster, meshes, camera, world_from_center @ pose.center_from_scan)
                if len(auto) < 12:
                    say(f"automatic correspondences: only {len(auto)} matches, kept the pose from {'the picks' if attempt == 0 else 'the first round'}")
                    break
                used = _combine(picks, auto)
                pose = estimate_pose(used, K, camera.resolution, settings.method, settings.max_error_px)
            report_auto = {"matches": len(auto), "inliers": int(pose.inliers.sum()), "rms_px": pose.rms_px}
            timings["auto_s"] = time.perf_counter() - t
            say(f"pose with {len(auto)} automatic correspondences: RMS {pose.rms_px:.3f} px, {int(pose.inliers.sum())} inliers")
        report_photo = None
        if settings.refine == "photometric":
            from .photometric import refine_photometric

            t = time.perf_counter()
            caster = ScanCaster(meshes, world_from_center @ pose.center_from_scan)
            refined, report_photo = refine_photometric(view, caster, meshes, [s for s in cleaned if s.role == "object"], camera, pose.center_from_scan)
            # the geometric covariance stays (conservative); residuals are those of the refined pose
            pose = replace(finish_pose(refined, used.pixels, used.points, K, pose.inliers, pose.method + " + photometric"), covariance=pose.covariance, sigma_px=pose.sigma_px)
            timings["photometric_s"] = time.perf_counter() - t
            say(f"photometric refinement: reprojection RMS of the picks {pose.rms_px:.3f} px")
        elif settings.refine != "none":
            raise ValueError(f"unknown refinement {settings.refine!r} (none, photometric)")

        intrinsics_std = settings.intrinsics_std
        if intrinsics_std is None:
            intrinsics_std = tuple((provenance.get("calibration") or {}).get("std_intrinsics", [0.0] * 4)[:4])
        uncertainty = Uncertainty(pose.center_from_scan, pose.covariance, tuple(float(s) for s in intrinsics_std), float(sigma))
        caster = ScanCaster(meshes, world_from_center @ pose.center_from_scan)

        report = {
            "input": os.path.abspath(lf_path),
            "scans": [{"path": s.path, "role": s.role, "points": int(len(s.points)), "outliers_removed": n} for s, n in zip(loaded, removed)],
            "picks": {"path": picks.path, "count": len(picks)},
            "pose": pose.report(),
            "alignment": alignments,
            "automatic": report_auto,
            "photometric": report_photo,
            "surface_sigma_m": float(sigma),
            "intrinsics_std_px": list(uncertainty.intrinsics_std),
            "world_from_scan": (world_from_center @ pose.center_from_scan).tolist(),
            "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in settings.__dict__.items()},
            "validity": {"band_px": settings.band_px, "max_incidence_deg": settings.max_incidence_deg},
        }
        t = time.perf_counter()
        names = list(GT_NAMES)
        two_layer = caster.two_layer
        per_view = settings.coverage == "all"
        writer = LightFieldWriter(
            out,
            camera,
            gt=names if per_view else (),
            reference_gt=() if per_view else names,
            layers=(1,) if two_layer and per_view else (),
            reference_layers=(1,) if two_layer and not per_view else (),
            channels=lf.shape[-1],
            linear_dtype=lf.file["views_linear"].dtype if "views_linear" in lf.file else None,
            source=lf.source,
            scene=lf.scene,
            category=lf.category,
            meta={k: doc for k, doc in (("scene", scene_meta), ("render", render_meta)) if doc},
            label_names=caster.label_names,
            material_classes=MATERIAL_CLASSES,
            overwrite=overwrite,
            fingerprint={"input": report["input"], "scans": report["scans"], "picks": report["picks"], "settings": report["settings"], "world_from_scan": report["world_from_scan"]},
        )
        try:
            valid_fraction, hits = [], []
            if not per_view and writer.reference_pending:
                gt = caster.view(camera, cv, ch, uncertainty, settings.band_px, settings.max_incidence_deg)
                layers = gt.pop("layers", None)
                writer.write_reference_gt(layers=layers, **gt)
                valid_fraction.append(float(gt["valid"].mean()))
                hits.append(float(np.isfinite(gt["depth"]).mean()))
            pending = writer.pending()
            # the next view's GT is cast in a worker thread while this one is written
            with ThreadPoolExecutor(max_workers=1) as pool:
                ahead = pool.submit(caster.view, camera, *pending[0], uncertainty, settings.band_px, settings.max_incidence_deg) if per_view and pending else None
                for i, (v, h) in enumerate(pending):
                    linear = lf.view_linear(v, h)
                    if per_view:
                        gt = ahead.result()
                        if i + 1 < len(pending):
                            ahead = pool.submit(caster.view, camera, *pending[i + 1], uncertainty, settings.band_px, settings.max_incidence_deg)
                        layers = gt.pop("layers", None)
                        valid_fraction.append(float(gt["valid"].mean()))
                        hits.append(float(np.isfinite(gt["depth"]).mean()))
                        writer.write_view(v, h, lf.view(v, h), linear=linear, layers=layers, **gt)
                    else:
                        writer.write_view(v, h, lf.view(v, h), linear=linear)
                    if on_view is not None:
                        on_view(v, h)
            timings["groundtruth_s"] = time.perf_counter() - t
            timings["total_s"] = time.perf_counter() - t0
            report["timings_s"] = timings
            if valid_fraction:
                report["valid_fraction_mean"] = float(np.mean(valid_fraction))
                report["valid_fraction_of_hits"] = float(np.sum(valid_fraction) / max(np.sum(hits), 1e-12))
            writer.set_meta("provenance", {**provenance, "groundtruth": report})
            writer.finalize()
        except BaseException:
            writer.close()
            raise
    finally:
        lf.close()
    return report


def _meshes(cleaned: list[scanlib.Scan], settings: RegisterSettings, camera_in_scan: np.ndarray) -> list[scanlib.Scan]:
    """Mesh surfaces for the ray caster: opaque point clouds merged into one Poisson mesh,
    transparent clouds meshed one by one, mesh scans with their holes closed (fills marked)."""
    meshes = []
    clouds = [s for s in cleaned if not s.is_mesh and s.role == "object"]
    if clouds:
        merged = scanlib.Scan(
            np.concatenate([s.points for s in clouds]),
            None if any(s.normals is None for s in clouds) else np.concatenate([s.normals for s in clouds]),
            None if any(s.colors is None for s in clouds) else np.concatenate([s.colors for s in clouds]),
            path=clouds[0].path,
        )
        meshes.append(mesh_from_points(merged, settings.poisson_depth, toward=camera_in_scan))
    for scan in cleaned:
        if scan.is_mesh:
            extent = float(np.linalg.norm(scan.points.max(axis=0) - scan.points.min(axis=0)))
            meshes.append(fill_holes(scan, settings.max_hole_m if settings.max_hole_m is not None else 0.1 * extent))
        elif scan.role == "transparent":
            meshes.append(mesh_from_points(scan, settings.poisson_depth, toward=camera_in_scan))
    return meshes
