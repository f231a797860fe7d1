"""The Blender backend: the neutral scene in bpy 5.0 / Cycles, headless (CPU, or a GPU:
``--device``).

Views keep parallel axes: one camera moved to each grid position with the centre camera's
orientation, its sensor shifted by :meth:`CameraGrid.blender_shift`. Passes (Combined, planar
Z, Normal, Object Index, and the denoising albedo and normal when asked) come back through a
multilayer EXR in /dev/shm, read with ``OpenEXR``. Cycles runs without its biasing defaults
(:func:`setup_cycles`). Pixel filter: a one-pixel box, as in the Mitsuba backend. Materials:

==============  ===============================================================================
Diffuse         Diffuse BSDF
Glossy          Mix(Diffuse(colour), Glossy(GGX, white, roughness sqrt(alpha)), Fresnel(IOR))
Mirror          Add(Diffuse(base), Glossy(colour alpha, roughness 0)): base + alpha * reflection
RoughConductor  Glossy BSDF (GGX, roughness sqrt(alpha), colour)
Glass           Glass BSDF (IOR)
ThinGlass       Mix(Transparent(tint), Glossy(white, 0), 2R/(1+R)), R = Fresnel(IOR): a thin sheet
Emitter         Emission (radiance, strength 1) on the front side, black behind (one-sided)
==============  ===============================================================================
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from lfsynth.core.camera import BLENDER_FROM_OPENCV, CameraGrid
from lfsynth.synthesis.render.backends import Capabilities, register_backend
from lfsynth.synthesis.render.blender_scene import add_light, material, mesh_object, shader
from lfsynth.synthesis.render.devices import Device, cycles_gpu_type, resolve_device
from lfsynth.synthesis.render.stdout import silenced_stdout
from lfsynth.synthesis.scene.model import Scene

__all__ = [
    "BlenderMode",
    "BlenderOptions",
    "BlenderRenderer",
    "add_light",
    "make_renderer",
    "material",
    "mesh_object",
    "place_camera",
    "read_passes",
    "render_layer",
    "setup_cycles",
    "shader",
]


def _shm_dir() -> str:
    base = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
    return tempfile.mkdtemp(prefix="lfsynth-blender-", dir=base)


def read_passes(path: str) -> dict[str, np.ndarray]:
    """``{combined [Y,X,3], depth [Y,X], normal [Y,X,3], index [Y,X]}`` float32 from a multilayer
    EXR, with ``albedo`` and ``denoising_normal`` [Y,X,3] when Cycles stored its denoising data."""
    import OpenEXR

    out = {}
    with OpenEXR.File(path) as f:
        for part in f.parts:
            channels = part.channels
            name = part.name().split(".", 1)[-1]
            if name == "Combined":
                out["combined"] = np.asarray(next(iter(channels.values())).pixels, np.float32)[
                    ..., :3
                ]
            elif name == "Depth":
                out["depth"] = np.asarray(next(iter(channels.values())).pixels, np.float32)
            elif name == "Normal":
                out["normal"] = np.stack(
                    [np.asarray(channels[f"{part.name()}.{c}"].pixels, np.float32) for c in "XYZ"],
                    -1,
                )
            elif name == "Object Index":
                out["index"] = np.asarray(next(iter(channels.values())).pixels, np.float32)
            elif name == "Denoising Albedo":
                out["albedo"] = np.asarray(next(iter(channels.values())).pixels, np.float32)[
                    ..., :3
                ]
            elif name == "Denoising Normal":
                out["denoising_normal"] = np.stack(
                    [np.asarray(channels[f"{part.name()}.{c}"].pixels, np.float32) for c in "XYZ"],
                    -1,
                )
            elif name == "Debug Sample Count":  # samples / cycles.samples
                out["sample_fraction"] = np.asarray(
                    next(iter(channels.values())).pixels, np.float32
                )
    return out


def setup_cycles(
    bscene,
    camera: CameraGrid,
    spp: int,
    max_depth: int,
    persistent: bool = True,
    guides: bool = False,
    device: str = Device.CPU,
) -> None:
    """Cycles (CPU, or a GPU) with lfsynth's settings: box filter, no dither, linear EXR passes, and
    none of Cycles' biasing defaults (no sample clamping, no glossy filter, every kind of bounce
    up to the limit), so that it converges to what Mitsuba's path tracer converges to.

    Args:
        max_depth: Mitsuba's ``max_depth`` (longest path, camera ray included): Cycles counts
            bounces after the first hit, ``max_depth - 2`` of them (0 = direct light only).
        guides: store Cycles' denoising data (albedo and normal of the first non-specular hit)
            for lfsynth's denoiser; Cycles' own denoiser stays off.
        device: ``cpu``, or ``gpu`` (OptiX, else CUDA:
            :func:`lfsynth.synthesis.render.devices.cycles_gpu_type`).
    """
    bscene.render.engine = "CYCLES"
    cycles = bscene.cycles
    cycles.device = "CPU"
    if device == Device.GPU:
        if cycles_gpu_type() is None:
            raise RuntimeError("Cycles finds no OptiX or CUDA device")
        cycles.device = "GPU"
    cycles.samples = int(spp)
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = False
    cycles.pixel_filter_type = "BOX"
    cycles.filter_width = 1.0
    bounces = max(int(max_depth) - 2, 0)
    cycles.max_bounces = cycles.diffuse_bounces = cycles.glossy_bounces = (
        cycles.transmission_bounces
    ) = bounces
    cycles.transparent_max_bounces = max(bounces, 8)
    cycles.sample_clamp_direct = cycles.sample_clamp_indirect = 0.0
    cycles.blur_glossy = 0.0
    cycles.caustics_reflective = cycles.caustics_refractive = True
    bscene.render.resolution_x, bscene.render.resolution_y = camera.width, camera.height
    bscene.render.resolution_percentage = 100
    bscene.render.dither_intensity = 0.0
    bscene.render.use_persistent_data = persistent
    bscene.render.image_settings.media_type = "MULTI_LAYER_IMAGE"
    bscene.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    bscene.render.image_settings.color_depth = "32"
    layer = render_layer(bscene)
    layer.use_pass_z = layer.use_pass_normal = layer.use_pass_object_index = True
    layer.cycles.denoising_store_passes = bool(guides)


def render_layer(bscene):
    """The one view layer lfsynth renders: the first enabled for rendering (else the first). The
    others are switched off, so that images, passes and ground truth all show that layer."""
    layers = list(bscene.view_layers)
    chosen = next((layer for layer in layers if layer.use), layers[0])
    for layer in layers:
        layer.use = layer == chosen
    return chosen


def place_camera(cam_object, camera: CameraGrid, v: int, h: int) -> None:
    """Pose and sensor shift of view (v, h) on a Blender camera object."""
    import mathutils

    data = cam_object.data
    data.lens, data.sensor_width, data.sensor_fit = (
        camera.focal_length_mm,
        camera.sensor_size_mm,
        "AUTO",
    )
    data.shift_x, data.shift_y = camera.blender_shift(v, h)
    data.clip_start, data.clip_end = 1e-3, 1e5
    cam_object.matrix_world = mathutils.Matrix(
        (camera.world_from_camera(v, h) @ BLENDER_FROM_OPENCV).tolist()
    )


class BlenderMode(StrEnum):
    """How the Blender backend moves its camera (``BlenderOptions.mode``)."""

    PER_VIEW = "per-view"  # move one camera and render, persistent data
    KEYFRAMED = "keyframed"  # one keyframed camera, a frame per view


def _checked_mode(mode: str, what: str = "mode") -> str:
    """``mode`` if it is a :class:`BlenderMode`, else ValueError naming ``what``."""
    if mode not in tuple(BlenderMode):
        raise ValueError(f"{what} must be per-view or keyframed, got {mode!r}")
    return mode


@dataclass(frozen=True)
class BlenderOptions:
    """Options only the Blender backend has.

    Attributes:
        mode: ``per-view`` (move one camera and render, persistent data) or ``keyframed`` (one
            keyframed camera, a frame per view).
    """

    mode: str = BlenderMode.PER_VIEW

    def __post_init__(self):
        _checked_mode(self.mode, "blender mode")


class BlenderRenderer:
    """Renders views of one scene with Cycles.

    Args:
        scene: the neutral scene (None together with ``blend_file``: render that file as it is).
        camera: the camera grid.
        spp: samples per pixel (of :meth:`render_view`; :meth:`render_pass` takes its own).
        guides: store Cycles' denoising albedo and normal with every pass.
        mode: ``per-view`` (move one camera and render, persistent data) or ``keyframed`` (one
            keyframed camera, a frame per view).
    """

    name = "blender"

    def __init__(
        self,
        scene: Scene | None,
        camera: CameraGrid,
        spp: int = 16,
        max_depth: int = 12,
        mode: str = BlenderMode.PER_VIEW,
        blend_file: str | None = None,
        guides: bool = False,
        device: str = Device.CPU,
    ):
        import bpy

        _checked_mode(mode)
        self._bpy = bpy
        self.camera = camera
        self.mode = mode
        if blend_file is not None:
            with silenced_stdout():
                bpy.ops.wm.open_mainfile(filepath=blend_file)
            self.bscene = bpy.context.scene
        else:
            bpy.ops.wm.read_factory_settings(use_empty=True)
            self.bscene = bpy.context.scene
            for obj in scene.objects:
                self.bscene.collection.objects.link(mesh_object(obj))
            for i, light in enumerate(scene.lights):
                add_light(light, self.bscene, i)
        self.spp = int(spp)
        self.device = device
        setup_cycles(self.bscene, camera, spp, max_depth, guides=guides, device=device)
        cam_data = bpy.data.cameras.new("lfsynth_camera")
        cam_data.dof.use_dof = False
        self.cam = bpy.data.objects.new("lfsynth_camera", cam_data)
        self.bscene.collection.objects.link(self.cam)
        self.bscene.camera = self.cam
        self.tmp = _shm_dir()
        self._frames = {}
        if mode == BlenderMode.KEYFRAMED:
            for i, (v, h) in enumerate(camera.views()):
                place_camera(self.cam, camera, v, h)
                self.cam.keyframe_insert("location", frame=i + 1)
                self.cam.keyframe_insert("rotation_euler", frame=i + 1)
                cam_data.keyframe_insert("shift_x", frame=i + 1)
                cam_data.keyframe_insert("shift_y", frame=i + 1)
                self._frames[(v, h)] = i + 1
            for curve in _fcurves(self.cam) + _fcurves(cam_data):
                for point in curve.keyframe_points:
                    point.interpolation = "CONSTANT"

    def versions(self) -> dict:
        return {
            "blender": self._bpy.app.version_string,
            "engine": "CYCLES",
            "mode": self.mode,
            "device": self.device,
        }

    def render_pass(
        self, views: list[tuple[int, int]], spp: int, seed: int
    ) -> list[dict[str, np.ndarray]]:
        """One pass of ``spp`` samples per view: ``{"color": [Y, X, 3], "depth": [Y, X]}`` (Cycles'
        planar Z), with ``albedo`` and ``normal`` [Y, X, 3] when made with ``guides``; float32."""
        out = []
        for v, h in views:
            passes = self.render_passes(v, h, seed, spp)
            one = {"color": passes["combined"], "depth": passes["depth"]}
            if "albedo" in passes:
                one.update(albedo=passes["albedo"], normal=passes["denoising_normal"])
            if "sample_fraction" in passes:
                one["sample_fraction"] = passes["sample_fraction"]
            out.append(one)
        return out

    def call_counts(self, spp: int, views: int = 1) -> list[int]:
        """A half's ``spp`` samples as Cycles calls: one (Cycles' sampler takes any count, and a
        call's scene sync and EXR round trip cost what many samples do)."""
        return [int(spp)]

    def render_passes(
        self, v: int, h: int, seed: int, spp: int | None = None
    ) -> dict[str, np.ndarray]:
        """All passes of view (v, h): combined [Y, X, 3], depth, normal, index (``spp`` samples,
        default the renderer's)."""
        self.bscene.cycles.samples = int(spp or self.spp)
        if self.mode == BlenderMode.KEYFRAMED:
            self.bscene.frame_set(self._frames[(v, h)])
        else:
            place_camera(self.cam, self.camera, v, h)
        self.bscene.cycles.seed = int(seed) % 2**31
        path = os.path.join(self.tmp, "view.exr")
        self.bscene.render.filepath = path
        with silenced_stdout():
            self._bpy.ops.render.render(write_still=True)
        passes = read_passes(path)
        os.remove(path)
        return passes

    def render_adaptive(
        self, view: tuple[int, int], threshold: float, samples: int, min_samples: int, seed: int
    ) -> dict[str, np.ndarray]:
        """One pass of view ``view`` with Cycles' own adaptive sampler: at most ``samples`` a
        pixel, at least ``min_samples``, pixels stopping when Cycles' noise estimate falls under
        ``threshold``. Like :meth:`render_pass`'s dict, plus ``samples`` int64 [Y, X], the
        samples every pixel got (Cycles' sample-count pass)."""
        cycles = self.bscene.cycles
        layer = render_layer(self.bscene)
        cycles.use_adaptive_sampling = True
        cycles.adaptive_threshold = float(threshold)
        cycles.adaptive_min_samples = int(min_samples)
        layer.cycles.pass_debug_sample_count = True
        try:
            (one,) = self.render_pass([view], samples, seed)
        finally:
            cycles.use_adaptive_sampling = False
            layer.cycles.pass_debug_sample_count = False
        fraction = one.pop("sample_fraction")
        one["samples"] = np.maximum(np.rint(fraction.astype(np.float64) * samples), 1).astype(
            np.int64
        )
        return one

    def render_view(self, v: int, h: int, seed: int) -> np.ndarray:
        """float32 [Y, X, 3] linear radiance of view (v, h)."""
        return self.render_passes(v, h, seed)["combined"]

    def close(self) -> None:
        """Remove the temporary pass files."""
        if getattr(self, "tmp", None):  # a failed __init__ made none
            shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self) -> BlenderRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        self.close()


def _fcurves(datablock) -> list:
    """The F-curves of a datablock's action (Blender 5 keeps them in layered action channelbags)."""
    anim = datablock.animation_data
    if anim is None or anim.action is None:
        return []
    action = anim.action
    if hasattr(action, "fcurves") and len(getattr(action, "fcurves", [])):
        return list(action.fcurves)
    curves = []
    for layer in getattr(action, "layers", []):
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", []):
                curves += list(bag.fcurves)
    return curves


@register_backend(
    "blender",
    options=BlenderOptions,
    capabilities=Capabilities(batch=False, guides=True, depth_pass=True, specular_guides=True),
)
def make_renderer(scene: Scene, camera: CameraGrid, settings) -> BlenderRenderer:
    """The Cycles renderer of a render job's settings; a scene read from a .blend file renders
    that file itself."""
    blend = getattr(scene, "blend_file", "") or None
    device = resolve_device(settings.device, "blender")
    return BlenderRenderer(
        None if blend else scene,
        camera,
        spp=settings.spp,
        max_depth=settings.max_depth,
        mode=settings.options.mode,
        blend_file=blend,
        guides=settings.denoise,
        device=device,
    )
