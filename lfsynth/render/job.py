"""Render a light field of a scene: a backend's images plus the ray caster's ground truth, written
view by view (atomic, resumable) into lfsynth HDF5.

The ground truth never comes from the renderer (docs/rendering.md): :class:`lfsynth.raycast.RayCaster`
computes depth, disparity, normals, labels, material classes, edges and layer 1 from the same
triangles. Every view gets its own seed, ``seed * V * H + v * H + h``, recorded in
``/meta/render``, so a resumed or repeated job reproduces each view exactly.
"""
from __future__ import annotations

import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

from ..camera import CameraGrid
from ..color import srgb_from_linear
from ..raycast import EDGE_SUBSAMPLES, EDGE_THRESHOLD, RayCaster
from ..job import LightFieldJob
from ..scene.model import Scene

BACKENDS = ("mitsuba", "blender")
GT_NAMES = ("depth", "normals", "labels", "material", "edges")


@dataclass(frozen=True)
class RenderSettings:
    """How to render.

    Attributes:
        backend: renderer name (:data:`BACKENDS`).
        spp: samples per pixel (> 0).
        seed: job seed; view ``(v, h)`` renders with ``seed * V * H + v * H + h``.
        mode: ``loop`` (one render call per view) or ``batch`` (one call per row of views).
        max_depth: longest light path.
        linear: dtype name of ``/views_linear`` (``float16``, ``float32``) or ``none``.
        variant: Mitsuba variant (None: llvm_ad_rgb when it works, else scalar_rgb).
        edge_threshold, edge_subsamples: the ray caster's edge test.
        denoise: Blender: OpenImageDenoise on every view.
        blender_mode: Blender: ``per-view`` (move one camera, persistent data) or ``keyframed``.
    """

    backend: str = "mitsuba"
    spp: int = 16
    seed: int = 0
    mode: str = "loop"
    max_depth: int = 12
    linear: str = "float16"
    variant: str | None = None
    edge_threshold: float = EDGE_THRESHOLD
    edge_subsamples: int = EDGE_SUBSAMPLES
    denoise: bool = False
    blender_mode: str = "per-view"

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"unknown backend {self.backend!r}; known: {', '.join(BACKENDS)}")
        if int(self.spp) != self.spp or self.spp < 1:
            raise ValueError(f"spp must be a positive integer, got {self.spp}")
        if self.mode not in ("loop", "batch"):
            raise ValueError(f"mode must be loop or batch, got {self.mode!r}")
        if self.mode == "batch" and self.backend != "mitsuba":
            raise ValueError("batch mode is Mitsuba's batch sensor; Blender renders per view")
        if self.blender_mode not in ("per-view", "keyframed"):
            raise ValueError(f"blender_mode must be per-view or keyframed, got {self.blender_mode!r}")
        if self.linear not in ("float16", "float32", "none"):
            raise ValueError(f"linear must be float16, float32 or none, got {self.linear!r}")
        if int(self.seed) != self.seed or not 0 <= self.seed < 2**24:
            raise ValueError(f"seed must be an integer in 0..{2**24 - 1}, got {self.seed}")


def view_seed(seed: int, camera: CameraGrid, v: int, h: int) -> int:
    """The render seed of view ``(v, h)``: distinct for every view of a job and every job seed."""
    return (int(seed) * camera.V * camera.H + v * camera.H + h) % 2**32


def make_renderer(scene: Scene, camera: CameraGrid, settings: RenderSettings):
    """The backend's renderer object (imports the renderer only now)."""
    if settings.backend == "mitsuba":
        from .mitsuba import MitsubaRenderer

        return MitsubaRenderer(scene, camera, spp=settings.spp, variant=settings.variant, max_depth=settings.max_depth)
    if settings.backend == "blender":
        from .blender import BlenderRenderer

        blend = getattr(scene, "blend_file", "") or None
        return BlenderRenderer(None if blend else scene, camera, spp=settings.spp, denoise=settings.denoise, max_depth=settings.max_depth, mode=settings.blender_mode, blend_file=blend)
    raise ValueError(f"unknown backend {settings.backend!r}")


def render_block(scene, camera: CameraGrid, settings: RenderSettings, views: list[tuple[int, int]], seeds: list[int]) -> list[np.ndarray]:
    """Render ``views`` with their ``seeds`` (a task on a worker): float32 [Y, X, 3] linear each
    ([Y, X, 4] with the renderer's depth, as :func:`render_one`).

    ``scene`` is a :class:`Scene` or ``(script, params)`` to rebuild it from its scene script.
    """
    if isinstance(scene, tuple):
        from ..scene.scripts import rebuild

        scene = rebuild(*scene)
    renderer = make_renderer(scene, camera, settings)
    return [render_one(renderer, v, h, seed) for (v, h), seed in zip(views, seeds)]


def render_one(renderer, v: int, h: int, seed: int) -> np.ndarray:
    """float32 [Y, X, 3] linear radiance of a view, or [Y, X, 4] with the renderer's own depth
    (Cycles' Z pass, planar camera z) in the last channel where the renderer gives one."""
    if hasattr(renderer, "render_passes"):
        passes = renderer.render_passes(v, h, seed)
        return np.concatenate([passes["combined"][..., :3], passes["depth"][..., None]], axis=-1)
    return renderer.render_view(v, h, seed)[..., :3]


#: Relative difference beyond which a renderer's depth pass disagrees with the ground truth.
Z_PASS_TOLERANCE = 1e-3


def z_pass_check(z: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, int]:
    """Where the renderer's depth ``z`` [Y, X] disagrees with the GT ``depth`` by more than
    :data:`Z_PASS_TOLERANCE` relative (bool [Y, X], only where the GT has a surface), and how
    many pixels disagree in all (also where the renderer sees a surface the GT does not)."""
    seen = np.isfinite(z) & (z < 1e9)  # Cycles writes 1e10 where the ray leaves the scene
    has = np.isfinite(depth)
    with np.errstate(invalid="ignore"):
        off = has & ~(np.abs(z - depth) <= Z_PASS_TOLERANCE * depth)
    return off, int(off.sum() + np.count_nonzero(seen & ~has))


def _batches(pending: list[tuple[int, int]], mode: str) -> list[list[tuple[int, int]]]:
    if mode == "loop":
        return [[vh] for vh in pending]
    rows: dict[int, list] = {}
    for v, h in pending:
        rows.setdefault(v, []).append((v, h))
    return list(rows.values())


def render_lightfield(
    scene: Scene,
    output: str,
    settings: RenderSettings = RenderSettings(),
    camera: CameraGrid | None = None,
    *,
    overwrite: bool = False,
    on_view=None,
    executor=None,
) -> str:
    """Render ``scene`` into the lfsynth HDF5 file ``output``; returns its path.

    Args:
        camera: the camera grid, default ``scene.camera``.
        overwrite: replace an existing output (otherwise InputError); an interrupted job's
            ``.partial`` file with the same settings is resumed.
        on_view: called with ``(v, h)`` after each view is written (progress bars).
        executor: a ``concurrent.futures.Executor`` (e.g. a Dask client's ``get_executor()``):
            rows of views become tasks rendered on its workers, and this process computes the
            ground truth and assembles the file as rows come back. None renders here.

    Raises:
        InputError: the output may not be written (see :mod:`lfsynth.outputs`) or another
            process is writing it.
    """
    camera = camera or scene.camera
    job = LightFieldJob(output, inputs=[scene.script or None, getattr(scene, "blend_file", "") or None], overwrite=overwrite, command=f"render {scene.name} ({settings.backend})")
    caster = RayCaster.from_scene(scene)
    linear_dtype = None if settings.linear == "none" else np.dtype(settings.linear)
    description = scene.describe()
    seeds = np.array([[view_seed(settings.seed, camera, v, h) for h in range(camera.H)] for v in range(camera.V)], np.int64)
    render_meta = {"settings": asdict(settings), "view_seeds": seeds.tolist()}
    renderer = make_renderer(scene, camera, settings) if executor is None else None
    with job.writer(
        camera,
        gt=GT_NAMES,
        layers=(1,),
        layer_extras=("disparity_vertical",),
        linear_dtype=linear_dtype,
        source=f"lfsynth render ({settings.backend})",
        scene=scene.name,
        category=scene.category,
        meta={"scene": description, "render": render_meta},
        label_names=scene.label_names,
        material_classes=scene.material_classes,
        fingerprint={"scene": description, "settings": asdict(settings)},
    ) as writer:
        job.provenance["views_rendered"] = 0

        disagreements: dict[str, int] = {}  # of the views rendered in this run
        checked: list[tuple[int, int]] = []

        def finish(v: int, h: int, rendered: np.ndarray) -> None:
            """Ground truth and the HDF5 write of one view (in the worker thread)."""
            linear = scene.add_sensor_noise(rendered[..., :3], int(seeds[v, h]))
            with job.timed("ground_truth"):
                gt = caster.view(camera, v, h, edge_threshold=settings.edge_threshold, edge_subsamples=settings.edge_subsamples, indices=True)
            valid = np.isfinite(gt["depth"])
            if rendered.shape[-1] > 3:  # the renderer's depth: where it sees something else, the GT is not valid
                # Cycles' Z pass looks through a thin pane (a transparent lobe): no check there
                thin = (gt["surface"] >= 0) & caster.is_thin[np.maximum(gt["surface"], 0)]
                off, count = z_pass_check(np.where(thin, gt["depth"], rendered[..., 3]), gt["depth"])
                valid &= ~off
                gt["layer1_valid"] = gt["layer1_valid"] & ~off
                checked.append((v, h))
                if count:
                    disagreements[f"{v},{h}"] = count
            with job.timed("write"):
                writer.write_view(
                    v,
                    h,
                    srgb_from_linear(linear[..., :3]),
                    linear=linear[..., :3] if linear_dtype is not None else None,
                    depth=gt["depth"],
                    valid=valid,
                    normals=gt["normals"],
                    labels=gt["labels"],
                    material=gt["material"],
                    edges=gt["edges"],
                    layers={1: {name: gt[f"layer1_{name}"] for name in ("depth", "disparity", "valid", "disparity_vertical")}},
                )
            job.provenance["views_rendered"] += 1
            if on_view is not None:
                on_view(v, h)

        if executor is not None:
            with job.timed("render"):
                _render_on(executor, scene, camera, settings, writer, seeds, finish)
            # the rows' GT and writes ran here while the workers rendered: count them once
            job.timings["render_s"] -= job.timings.get("ground_truth_s", 0.0) + job.timings.get("write_s", 0.0)
            render_meta["renderer"] = {"executor": type(executor).__name__}
        else:
            _render_here(renderer, settings, writer, seeds, job, finish)
            render_meta["renderer"] = renderer.versions()
        render_meta["view_seeds"] = seeds.tolist()
        if settings.backend == "blender":
            total = sum(disagreements.values())
            render_meta["z_pass_disagreements"] = {"tolerance": Z_PASS_TOLERANCE, "pixels": total, "views": disagreements, "views_checked": len(checked)}
            if total:
                warnings.warn(f"{output}: {total} pixel(s) where Cycles' Z pass disagrees with the ground truth by more than {Z_PASS_TOLERANCE:.1%} (in {len(disagreements)} view(s)); they are marked invalid")
        writer.set_meta("render", render_meta)
    return job.out


def _render_here(renderer, settings: RenderSettings, writer, seeds: np.ndarray, job: LightFieldJob, finish) -> None:
    """Render the pending views in this process. The ground truth and write of one view overlap
    the render of the next: Mitsuba releases the GIL while it renders. One worker thread keeps
    the writes in order and HDF5 single-threaded."""
    with ThreadPoolExecutor(max_workers=1) as worker:
        queued: list = []
        for batch in _batches(writer.pending(), settings.mode):
            with job.timed("render"):
                if settings.mode == "batch":
                    images = renderer.render_batch(batch, int(seeds[batch[0]]))
                    for v, h in batch:  # one seed per batch call: record what was used
                        seeds[v, h] = seeds[batch[0]]
                else:
                    images = [render_one(renderer, v, h, int(seeds[v, h])) for v, h in batch]
            while queued and (len(queued) > 1 or queued[0].done()):
                queued.pop(0).result()  # re-raises a failure of the worker
            queued += [worker.submit(finish, v, h, image) for (v, h), image in zip(batch, images)]
        for future in queued:
            future.result()


def _render_on(executor, scene, camera, settings, writer, seeds, finish) -> None:
    """Rows of pending views as tasks on ``executor``; GT and writes here as rows complete."""
    import concurrent.futures as cf

    rows = _batches(writer.pending(), "batch")
    # a scene from a script travels as (script, params) and is rebuilt on the worker; others pickled
    payload = (scene.script, scene.params) if scene.script else scene
    futures = {executor.submit(render_block, payload, camera, settings, row, [int(seeds[v, h]) for v, h in row]): row for row in rows}
    for future in cf.as_completed(futures):
        for (v, h), linear in zip(futures[future], future.result()):
            finish(v, h, linear)
