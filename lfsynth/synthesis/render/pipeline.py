"""Render a light field of a scene: a backend's images plus the ray caster's ground truth, written
view by view (atomic, resumable) into lfsynth HDF5.

The ground truth never comes from the renderer (docs/rendering.md):
:class:`lfsynth.core.raycast.RayCaster` computes depth, disparity, normals, labels, material
classes, edges and layer 1 from the same triangles. Every view gets its own seed,
``seed * V * H + v * H + h``, recorded in ``/meta/render``, so a resumed or repeated job reproduces
each view exactly.
Every view is rendered as two independent halves whose difference measures its noise; with a noise
target it gets as many samples as the target needs, pixel by pixel where the renderer can sample
chosen pixels (:mod:`lfsynth.synthesis.render.adaptive`); a fixed count renders over whole views
(:mod:`lfsynth.synthesis.render.sampling`). The samples and noise of each view are stored under
``/render``.
"""

from __future__ import annotations

import warnings
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from lfsynth.core import schema
from lfsynth.core.camera import CameraGrid
from lfsynth.core.color import srgb_from_linear
from lfsynth.core.errors import InputError
from lfsynth.core.job import LightFieldJob
from lfsynth.core.raycast import EDGE_SUBSAMPLES, EDGE_THRESHOLD, RayCaster
from lfsynth.core.regions import HIGHRES_SCALE
from lfsynth.synthesis.render.adaptive import render_adaptive, render_threshold_rounds
from lfsynth.synthesis.render.backends import Renderer
from lfsynth.synthesis.render.backends import backend as registered_backend
from lfsynth.synthesis.render.cross_view import cross_view_mean, usable_pixels
from lfsynth.synthesis.render.denoise import denoise
from lfsynth.synthesis.render.devices import DEVICES, Device
from lfsynth.synthesis.render.mc_noise import NoiseFigures
from lfsynth.synthesis.render.quality import Quality, preset
from lfsynth.synthesis.render.sampling import SamplingPlan, ViewImage, render_block, square_passes
from lfsynth.synthesis.scene.model import Scene
from lfsynth.synthesis.scene.scripts import rebuild
from lfsynth.synthesis.scene_regions import region_data

#: The built-in backends (:mod:`lfsynth.synthesis.render.backends` holds the registry).
BACKENDS = ("mitsuba", "blender")
GT_NAMES = schema.RENDERED_GT_NAMES  # deprecated name


class LinearDtype(StrEnum):
    """What ``/views_linear`` holds (``RenderSettings.linear``, ``--linear``)."""

    FLOAT16 = "float16"
    FLOAT32 = "float32"
    NONE = "none"  # no linear views


@dataclass(frozen=True)
class RenderSettings:
    """How to render.

    Attributes:
        backend: renderer name (:data:`BACKENDS`).
        spp: samples per pixel (> 0): the fixed count, or the first round's with ``noise_target``.
        noise_target: 8-bit sRGB DN that 99% of each view's pixels must stay under (> 0); None
            renders the fixed ``spp``.
        max_spp: the most samples a view gets while aiming at ``noise_target``.
        denoise: OpenImageDenoise with albedo and normal guides on every view.
        cross_view: once all views are rendered, replace every view's diffuse pixels by the mean
            of all views' estimates of their surface point
            (:mod:`lfsynth.synthesis.render.cross_view`); keeps the noise and sample maps, and
            needs ``linear`` storage (the pass reads the views back) and no ``denoise``.
        noise_map: store each view's per-pixel noise map (``/render/noise_map``).
        device: ``auto`` (a GPU when the backend finds one), ``cpu`` or ``gpu``
            (:mod:`lfsynth.synthesis.render.devices`).
        seed: job seed; view ``(v, h)`` renders with ``seed * V * H + v * H + h``.
        max_depth: longest light path (Mitsuba's ``max_depth``: the camera ray counts).
        linear: dtype name of ``/views_linear`` (``float16``, ``float32``) or ``none``.
        edge_threshold, edge_subsamples: the ray caster's edge test.
        highres_scale: the reference view's high-resolution GT and region masks
            (``/benchmark``, :mod:`lfsynth.synthesis.scene_regions`) at this many times the views'
            size; 0 writes none.
        quality: ``draft`` or ``benchmark`` (:mod:`lfsynth.synthesis.render.quality`) when the
            sampling settings are that quality's preset (refused otherwise, so that a light field
            never claims a quality it was not rendered at; :meth:`at_quality` makes them), or
            None.
        options: the backend's own options
            (:class:`~lfsynth.synthesis.render.mitsuba.MitsubaOptions`: variant, loop or batch mode;
            :class:`~lfsynth.synthesis.render.blender.BlenderOptions`: per-view or keyframed
            camera); None = the backend's defaults.
    """

    backend: str = "mitsuba"
    spp: int = 16
    noise_target: float | None = None
    max_spp: int = 4096
    denoise: bool = False
    cross_view: bool = False
    noise_map: bool = False
    device: str = Device.CPU
    seed: int = 0
    max_depth: int = 12
    linear: str = LinearDtype.FLOAT16
    edge_threshold: float = EDGE_THRESHOLD
    edge_subsamples: int = EDGE_SUBSAMPLES
    highres_scale: int = HIGHRES_SCALE
    options: Any = None
    quality: str | None = None

    @classmethod
    def at_quality(cls, quality: str, **settings) -> RenderSettings:
        """Settings at the named quality: its preset's samples, noise target and denoising, with
        ``settings`` for everything else (ValueError for an unknown quality)."""
        return cls(**preset(quality).settings(), quality=str(Quality(quality)), **settings)

    def __post_init__(self):
        spec = registered_backend(self.backend)  # ValueError naming the known backends
        if self.options is None:
            object.__setattr__(self, "options", spec.options())
        elif not isinstance(self.options, spec.options):
            raise ValueError(
                f"the {self.backend} backend takes {spec.options.__name__}, got "
                f"{type(self.options).__name__}"
            )
        self.plan  # noqa: B018 - checks spp, noise_target and max_spp
        if self.device not in DEVICES:
            raise ValueError(f"device must be one of {', '.join(DEVICES)}, got {self.device!r}")
        if self.linear not in tuple(LinearDtype):
            raise ValueError(f"linear must be float16, float32 or none, got {self.linear!r}")
        if int(self.highres_scale) != self.highres_scale or not 0 <= self.highres_scale <= 16:
            raise ValueError(f"highres_scale must be an integer in 0..16, got {self.highres_scale}")
        if int(self.seed) != self.seed or not 0 <= self.seed < 2**24:
            raise ValueError(f"seed must be an integer in 0..{2**24 - 1}, got {self.seed}")
        if self.cross_view and self.linear == LinearDtype.NONE:
            raise ValueError(
                "the cross-view mean reads the rendered views back from /views_linear: keep "
                "linear float16 or float32"
            )
        if self.cross_view and self.denoise:
            raise ValueError("the cross-view mean averages the samples themselves: not denoised")
        if self.quality is not None:
            self._check_quality()

    def _check_quality(self) -> None:
        """ValueError unless the sampling settings are those of :attr:`quality`'s preset (and,
        for benchmark quality, view by view with lfsynth's own sampling)."""
        differ = preset(self.quality).differs(
            spp=self.spp,
            noise_target=self.noise_target,
            max_spp=self.max_spp,
            denoise=self.denoise,
            cross_view=self.cross_view,
        )
        if differ:
            raise ValueError(
                f"{self.quality} quality sets {', '.join(differ)} itself; give either the quality "
                "or the settings"
            )
        if self.quality == Quality.BENCHMARK and (
            self.batch or getattr(self.options, "sampler", None) is not None
        ):
            raise ValueError(
                "benchmark quality renders view by view with lfsynth's adaptive sampling (not in "
                "batch mode, not with a sampler of choice)"
            )

    @property
    def batch(self) -> bool:
        """One render call per row of views (a backend option, where the backend can batch)."""
        return getattr(self.options, "mode", "loop") == "batch"

    @property
    def plan(self) -> SamplingPlan:
        """How many samples each view gets."""
        return SamplingPlan(
            spp=self.spp, noise_target=self.noise_target, max_spp=self.max_spp, denoise=self.denoise
        )

    @property
    def render_datasets(self) -> tuple[str, ...]:
        """The ``/render`` datasets a job with these settings writes."""
        return (
            ("spp", "spp_mean", "noise_p99", "noise_median")
            + (("noise_map", "spp_map") if self.noise_map or self.cross_view else ())
            + (("denoised",) if self.denoise else ())
            + (("cross_view",) if self.cross_view else ())
        )


def view_seed(seed: int, camera: CameraGrid, v: int, h: int) -> int:
    """The render seed of view ``(v, h)``: distinct for every view of a job and every job seed."""
    return (int(seed) * camera.V * camera.H + v * camera.H + h) % 2**32


def make_renderer(scene: Scene, camera: CameraGrid, settings: RenderSettings) -> Renderer:
    """The registered backend's renderer (which imports its renderer library only now)."""
    return registered_backend(settings.backend).make(scene, camera, settings)


def render_row_task(
    scene,
    camera: CameraGrid,
    settings: RenderSettings,
    views: list[tuple[int, int]],
    seeds: list[int],
    undenoised: list,
) -> list[ViewImage]:
    """Render ``views`` with their ``seeds`` to the settings' plan (a task on a worker).

    ``scene`` is a :class:`Scene` or ``(script, params)`` to rebuild it from its scene script;
    ``undenoised`` the views' :func:`specular_pixels` (or None each).
    """
    if isinstance(scene, tuple):
        scene = rebuild(*scene)
    with make_renderer(scene, camera, settings) as renderer:
        return [
            render_views(renderer, settings, [vh], seed, [mask])[0]
            for vh, seed, mask in zip(views, seeds, undenoised)
        ]


def render_views(
    renderer, settings: RenderSettings, views: list[tuple[int, int]], seed: int, undenoised=None
) -> list[ViewImage]:
    """``views`` (one, or a batch row) rendered to the settings' plan with ``seed``. With a noise
    target: pixel by pixel (:func:`lfsynth.synthesis.render.adaptive.render_adaptive`) where the
    renderer can sample chosen pixels (Mitsuba), or by the renderer's own adaptive sampler driven
    to the target (:func:`~lfsynth.synthesis.render.adaptive.render_threshold_rounds`, Cycles).
    Otherwise, and in batch mode, in passes over whole views, split into calls as the renderer
    says (``call_counts``; perfect squares for a renderer that does not)."""
    denoiser, guides = None, None
    if settings.denoise:
        denoiser = denoise
        if hasattr(renderer, "render_guides"):  # guides of their own (else with every pass)
            guides = renderer.render_guides(views, seed)
    targeted = settings.plan.noise_target is not None
    if len(views) == 1 and targeted and getattr(renderer, "pixel_sampling", False):
        return [
            render_adaptive(
                lambda pixels, counts, round_seed: renderer.render_pixel_sums(
                    views[0], pixels, counts, round_seed
                ),
                renderer.camera.resolution,
                settings.plan,
                seed,
                denoiser,
                undenoised[0] if undenoised is not None else None,
                guides[0] if guides else None,
            )
        ]
    if len(views) == 1 and targeted and hasattr(renderer, "render_adaptive"):
        # the renderer's own adaptive sampler (Cycles), driven by the measured noise
        return [
            render_threshold_rounds(
                lambda threshold, samples, least, round_seed: renderer.render_adaptive(
                    views[0], threshold, samples, least, round_seed
                ),
                renderer.camera.resolution,
                settings.plan,
                seed,
                denoiser,
                undenoised[0] if undenoised is not None else None,
            )
        ]
    call_counts = getattr(renderer, "call_counts", None)
    return render_block(
        lambda spp, pass_seed: renderer.render_pass(views, spp, pass_seed),
        settings.plan,
        seed,
        denoiser,
        undenoised,
        guides,
        square_passes if call_counts is None else lambda spp: call_counts(spp, len(views)),
    )


def specular_pixels(caster: RayCaster, camera: CameraGrid, v: int, h: int) -> np.ndarray:
    """bool [Y, X]: pixels whose pixel-centre ray, or a neighbour's, first hits a mirror or glass:
    what the denoiser leaves alone for a backend whose guides show the mirror or the glass, not
    what they show (``Capabilities.specular_guides`` False)."""
    from scipy.ndimage import binary_dilation

    origin, dirs = camera.pixel_rays(v, h)
    hits = caster.cast(origin, dirs.reshape(-1, 3), normals=False)
    specular = (hits.surface >= 0) & caster.is_specular[np.maximum(hits.surface, 0)]
    return binary_dilation(specular.reshape(camera.resolution), iterations=1)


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


def _batches(pending: list[tuple[int, int]], by_row: bool) -> list[list[tuple[int, int]]]:
    """The pending views one by one, or ``by_row`` as rows of views (one render call each)."""
    if not by_row:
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
        InputError: the output may not be written (see :mod:`lfsynth.core.outputs`) or another
            process is writing it; ``settings.cross_view`` for a scene with sensor noise.
    """
    camera = camera or scene.camera
    if settings.cross_view and any(scene.sensor_noise):
        raise InputError(
            scene.script or scene.name,
            "the scene adds sensor noise to its views, which --cross-view would average away",
        )
    job = LightFieldJob(
        output,
        inputs=[scene.script or None, getattr(scene, "blend_file", "") or None],
        overwrite=overwrite,
        command=f"render {scene.name} ({settings.backend})",
    )
    caster = RayCaster.from_scene(scene)
    seeds = view_seeds(settings.seed, camera)
    render_meta = {"settings": asdict(settings), "view_seeds": seeds.tolist()}
    renderer = make_renderer(scene, camera, settings) if executor is None else None
    texture = None  # the reference view's albedo, for the low-texture masks
    with _open_writer(job, scene, camera, settings, render_meta) as writer:
        job.provenance["views_rendered"] = 0
        views = _ViewWriter(scene, camera, settings, job, caster, writer, seeds, on_view)
        if executor is not None:
            _render_remote(executor, views)
            render_meta["renderer"] = {"executor": type(executor).__name__}
        else:
            try:
                _render_here(renderer, views)
                render_meta["renderer"] = renderer.versions()
                if settings.highres_scale:
                    with job.timed("benchmark_gt"):
                        texture = texture_view(scene, camera, writer.reference_view, renderer)
            finally:
                renderer.close()
        render_meta["view_seeds"] = seeds.tolist()
        if settings.cross_view:
            with job.timed("cross_view"):
                render_meta["cross_view"] = cross_view_pass(writer, camera, scene)
        if settings.highres_scale:
            with job.timed("benchmark_gt"):
                if texture is None:
                    texture = texture_view(scene, camera, writer.reference_view)
                write_region_data(writer, caster, camera, scene, settings.highres_scale, texture)
        if registered_backend(settings.backend).capabilities.depth_pass:
            render_meta["z_pass_disagreements"] = views.z_pass_report(output)
        writer.set_meta("render", render_meta)
    return job.out


def cross_view_pass(writer, camera: CameraGrid, scene: Scene) -> dict:
    """Replace every written view's diffuse pixels by the mean of all views' estimates of their
    surface point (:func:`lfsynth.synthesis.render.cross_view.cross_view_mean`), with their
    noise; returns what ``/meta/render`` records of it (the share of pixels replaced).

    A pass that finished in an interrupted job (views replaced, ``/render/cross_view`` set) is
    not run again: a pass that did not finish left the views it replaced unwritten, and they
    were rendered again, so views with replaced pixels exist only after a finished pass."""
    views = camera.views()
    marked = np.stack([writer.read_render("cross_view", v, h) for v, h in views])
    if marked.any():
        return {"pixels_replaced": round(float(marked.mean()), 4)}
    shape = (*camera.grid, *camera.resolution)
    linear = np.empty((*shape, 3), np.float32)
    gt = {name: np.empty(shape, dtype) for name, dtype in _USABLE_GT.items()}
    noise, samples = np.empty(shape, np.float32), np.empty(shape, np.float32)
    for v, h in views:
        linear[v, h] = writer.read_linear(v, h)
        for name in gt:
            gt[name][v, h] = writer.read_gt(name, v, h)
        noise[v, h] = writer.read_render("noise_map", v, h)
        samples[v, h] = writer.read_render("spp_map", v, h)
    out, out_noise, replaced = cross_view_mean(
        linear,
        gt["disparity"],
        usable_pixels(gt, scene.material_classes),
        samples,
        noise,
    )
    for v, h in views:
        figures = NoiseFigures.of(out_noise[v, h])
        writer.replace_images(
            v,
            h,
            srgb_from_linear(out[v, h]),
            linear=out[v, h],
            render={
                "noise_map": out_noise[v, h],
                "noise_p99": figures.p99,
                "noise_median": figures.median,
                "cross_view": replaced[v, h],
            },
        )
    writer.mark_written(views)
    return {"pixels_replaced": round(float(replaced.mean()), 4)}


#: The ground truth the cross-view mean reads, and its dtypes.
_USABLE_GT = {
    "disparity": np.float32,
    "valid": bool,
    "edges": bool,
    "material": np.uint8,
}


def view_seeds(seed: int, camera: CameraGrid) -> np.ndarray:
    """int64 [V, H]: the :func:`view_seed` of every view of a job with ``seed``."""
    return np.array(
        [[view_seed(seed, camera, v, h) for h in range(camera.H)] for v in range(camera.V)],
        np.int64,
    )


def _open_writer(
    job: LightFieldJob, scene: Scene, camera: CameraGrid, settings: RenderSettings, meta: dict
):
    """The job's light-field writer (a context manager) for a render with ``settings``."""
    description = scene.describe()
    return job.writer(
        camera,
        gt=schema.RENDERED_GT_NAMES,
        layers=(1,),
        layer_extras=("disparity_vertical",),
        render_datasets=settings.render_datasets,
        linear_dtype=_linear_dtype(settings),
        source=f"lfsynth render ({settings.backend})",
        scene=scene.name,
        category=scene.category,
        meta={"scene": description, "render": meta},
        label_names=scene.label_names,
        material_classes=scene.material_classes,
        fingerprint={"scene": description, "settings": asdict(settings)},
    )


def _linear_dtype(settings: RenderSettings) -> np.dtype | None:
    """The dtype of ``/views_linear``, None for ``linear="none"``."""
    return None if settings.linear == LinearDtype.NONE else np.dtype(str(settings.linear))


class _ViewWriter:
    """Ground truth and the HDF5 write of each rendered view of one job (called in the worker
    thread that writes), and the count of pixels where the renderer's depth pass disagrees with
    the ground truth (views rendered in this run)."""

    def __init__(self, scene, camera, settings, job, caster, writer, seeds, on_view):
        self.scene, self.camera, self.settings = scene, camera, settings
        self.job, self.caster, self.writer, self.seeds = job, caster, writer, seeds
        self.on_view = on_view
        self.linear_dtype = _linear_dtype(settings)
        self.disagreements: dict[str, int] = {}
        self.checked: list[tuple[int, int]] = []

    def __call__(self, v: int, h: int, rendered: ViewImage) -> None:
        linear = self.scene.add_sensor_noise(rendered.linear, int(self.seeds[v, h]))
        with self.job.timed("ground_truth"):
            gt = self.caster.view(
                self.camera,
                v,
                h,
                edge_threshold=self.settings.edge_threshold,
                edge_subsamples=self.settings.edge_subsamples,
                indices=True,
            )
        valid = np.isfinite(gt["depth"])
        if rendered.depth is not None:
            valid &= ~self._depth_pass_check(v, h, gt, rendered.depth)
        with self.job.timed("write"):
            self.writer.write_view(
                v,
                h,
                srgb_from_linear(linear[..., :3]),
                linear=linear[..., :3] if self.linear_dtype is not None else None,
                depth=gt["depth"],
                valid=valid,
                normals=gt["normals"],
                labels=gt["labels"],
                material=gt["material"],
                edges=gt["edges"],
                layers={
                    1: {
                        name: gt[f"layer1_{name}"]
                        for name in ("depth", "disparity", "valid", "disparity_vertical")
                    }
                },
                render=_render_values(rendered, self.settings),
            )
        self.job.provenance["views_rendered"] += 1
        if self.on_view is not None:
            self.on_view(v, h)

    def _depth_pass_check(self, v: int, h: int, gt: dict, depth: np.ndarray) -> np.ndarray:
        """bool [Y, X] where the renderer's ``depth`` sees something else than the GT (not valid
        there; layer 1 neither); counted per view."""
        # Cycles' Z pass looks through a thin pane (a transparent lobe): no check there
        thin = (gt["surface"] >= 0) & self.caster.is_thin[np.maximum(gt["surface"], 0)]
        off, count = z_pass_check(np.where(thin, gt["depth"], depth), gt["depth"])
        gt["layer1_valid"] = gt["layer1_valid"] & ~off
        self.checked.append((v, h))
        if count:
            self.disagreements[f"{v},{h}"] = count
        return off

    def z_pass_report(self, output: str) -> dict:
        """``/meta/render`` ``z_pass_disagreements``; warns when any pixel disagrees."""
        total = sum(self.disagreements.values())
        if total:
            warnings.warn(
                f"{output}: {total} pixel(s) where Cycles' Z pass disagrees with the ground truth "
                f"by more than {Z_PASS_TOLERANCE:.1%} (in {len(self.disagreements)} view(s)); "
                "they are marked invalid"
            )
        return {
            "tolerance": Z_PASS_TOLERANCE,
            "pixels": total,
            "views": self.disagreements,
            "views_checked": len(self.checked),
        }


def write_region_data(
    writer, caster: RayCaster, camera: CameraGrid, scene: Scene, scale: int, texture: np.ndarray
) -> None:
    """``/benchmark`` of the reference view (:func:`lfsynth.synthesis.scene_regions.region_data`)
    from its ground truth as written and its ``texture`` (:func:`texture_view`)."""
    v, h = writer.reference_view
    gt = {
        name: writer.read_gt(name, v, h)
        for name in ("valid", "edges", "normals", "labels", "material")
    }
    writer.write_benchmark(region_data(caster, camera, (v, h), gt, texture, scene, scale))


def texture_view(scene: Scene, camera: CameraGrid, view: tuple[int, int], renderer=None):
    """uint8 [Y, X, 3]: the albedo of ``view`` (16 guide paths a pixel, seen through mirrors
    and glass; sRGB-encoded), a noise-free image of the scene's textures for the low-texture
    masks. Rendered by Mitsuba whatever the job's backend: by ``renderer`` when it is the
    job's Mitsuba renderer, else by one made for it."""
    from lfsynth.synthesis.render.mitsuba import MitsubaRenderer

    own = not isinstance(renderer, MitsubaRenderer)
    mitsuba = MitsubaRenderer(scene, camera) if own else renderer
    try:
        albedo = mitsuba.render_albedo(*view)
    finally:
        if own:
            mitsuba.close()
    return srgb_from_linear(albedo)


def _render_values(rendered: ViewImage, settings: RenderSettings) -> dict:
    """The ``/render`` values of one view."""
    out = {
        "spp": rendered.spp,
        "spp_mean": rendered.spp_mean,
        "noise_p99": rendered.noise.p99,
        "noise_median": rendered.noise.median,
    }
    if settings.noise_map or settings.cross_view:
        out["noise_map"] = (
            rendered.noise_map
            if rendered.noise_map is not None
            else np.full(rendered.linear.shape[:2], np.nan, np.float32)
        )
        out["spp_map"] = (
            rendered.spp_map
            if rendered.spp_map is not None
            else np.full(rendered.linear.shape[:2], rendered.spp, np.uint32)
        )
    if settings.denoise:
        out["denoised"] = (
            rendered.denoised
            if rendered.denoised is not None
            else np.ones(rendered.linear.shape[:2], bool)
        )
    if settings.cross_view:  # the pass over all views sets it
        out["cross_view"] = np.zeros(rendered.linear.shape[:2], bool)
    return out


def undenoised_pixels(
    settings: RenderSettings, caster: RayCaster, camera: CameraGrid, views
) -> list:
    """Per view, the pixels the denoiser must leave alone: mirrors and glass where the backend's
    guides do not see through them (None each otherwise, and without denoising)."""
    if not settings.denoise or registered_backend(settings.backend).capabilities.specular_guides:
        return [None] * len(views)
    return [specular_pixels(caster, camera, v, h) for v, h in views]


def _render_here(renderer, views: _ViewWriter) -> None:
    """Render the pending views in this process. The ground truth and write of one view overlap
    the render of the next: Mitsuba releases the GIL while it renders. One worker thread keeps
    the writes in order and HDF5 single-threaded."""
    settings, seeds, job = views.settings, views.seeds, views.job
    with ThreadPoolExecutor(max_workers=1) as worker:
        queued: list = []
        for batch in _batches(views.writer.pending(), settings.batch):
            with job.timed("render"):
                undenoised = undenoised_pixels(settings, views.caster, renderer.camera, batch)
                images = render_views(renderer, settings, batch, int(seeds[batch[0]]), undenoised)
                for v, h in batch:  # one seed per batch call: record what was used
                    seeds[v, h] = seeds[batch[0]]
            while queued and (len(queued) > 1 or queued[0].done()):
                queued.pop(0).result()  # re-raises a failure of the worker
            queued += [worker.submit(views, v, h, image) for (v, h), image in zip(batch, images)]
        for future in queued:
            future.result()


def _render_remote(executor, views: _ViewWriter) -> None:
    """Rows of pending views as tasks on ``executor``; GT and writes here as rows complete (timed
    as ``render`` less the GT and writes that ran meanwhile)."""
    job = views.job
    with job.timed("render"):
        _render_on(executor, views)
    # the rows' GT and writes ran here while the workers rendered: count them once
    job.timings["render_s"] -= job.timings.get("ground_truth_s", 0.0) + job.timings.get(
        "write_s", 0.0
    )


def _render_on(executor, views: _ViewWriter) -> None:
    """Rows of pending views as tasks on ``executor``; GT and writes here as rows complete."""
    scene, camera, settings, seeds = views.scene, views.camera, views.settings, views.seeds
    rows = _batches(views.writer.pending(), by_row=True)
    # a scene from a script travels as (script, params) and is rebuilt on the worker; others pickled
    payload = (scene.script, scene.params) if scene.script else scene
    futures = {
        executor.submit(
            render_row_task,
            payload,
            camera,
            settings,
            row,
            [int(seeds[v, h]) for v, h in row],
            undenoised_pixels(settings, views.caster, camera, row),
        ): row
        for row in rows
    }
    for future in as_completed(futures):
        for (v, h), linear in zip(futures[future], future.result()):
            views(v, h, linear)
