"""The Blender backend: the neutral scene in bpy 5.0 / Cycles, headless (CPU, or a GPU: ``--device``).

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

import functools
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from lfsynth.core.camera import BLENDER_FROM_OPENCV, CameraGrid
from lfsynth.synthesis.render.backends import Capabilities, register_backend
from lfsynth.synthesis.scene import lights as lt
from lfsynth.synthesis.scene import materials as m
from lfsynth.synthesis.scene.model import Scene
from lfsynth.synthesis.scene.textures import Texture


@contextmanager
def quiet():
    """Silence Blender's own progress lines on stdout (C level) for the duration."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _shm_dir() -> str:
    base = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
    return tempfile.mkdtemp(prefix="lfsynth-blender-", dir=base)


def read_passes(path: str) -> dict[str, np.ndarray]:
    """``{combined [Y,X,3], depth [Y,X], normal [Y,X,3], index [Y,X]}`` float32 from a multilayer EXR,
    with ``albedo`` and ``denoising_normal`` [Y,X,3] when Cycles stored its denoising data."""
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
    return out


def setup_cycles(
    bscene,
    camera: CameraGrid,
    spp: int,
    max_depth: int,
    persistent: bool = True,
    guides: bool = False,
    device: str = "cpu",
) -> None:
    """Cycles (CPU, or a GPU) with lfsynth's settings: box filter, no dither, linear EXR passes, and
    none of Cycles' biasing defaults (no sample clamping, no glossy filter, every kind of bounce
    up to the limit), so that it converges to what Mitsuba's path tracer converges to.

    Args:
        max_depth: Mitsuba's ``max_depth`` (longest path, camera ray included): Cycles counts
            bounces after the first hit, ``max_depth - 2`` of them (0 = direct light only).
        guides: store Cycles' denoising data (albedo and normal of the first non-specular hit)
            for lfsynth's denoiser; Cycles' own denoiser stays off.
        device: ``cpu``, or ``gpu`` (OptiX, else CUDA: :func:`lfsynth.synthesis.render.devices.cycles_gpu_type`).
    """
    bscene.render.engine = "CYCLES"
    cycles = bscene.cycles
    cycles.device = "CPU"
    if device == "gpu":
        from lfsynth.synthesis.render.devices import cycles_gpu_type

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


# ----- the neutral scene in bpy ---------------------------------------------------------------------
def _image(texture: Texture, name: str):
    import bpy

    Y, X, _ = texture.data.shape
    image = bpy.data.images.new(name, X, Y, alpha=True, float_buffer=True)
    image.colorspace_settings.name = "Linear Rec.709"  # before the pixels: changing it clears them
    rgba = np.ones((Y, X, 4), np.float32)
    rgba[..., :3] = texture.data[::-1]  # Blender stores rows bottom-up
    image.pixels.foreach_set(rgba.ravel())
    return image


def _color_input(tree, socket, value, name: str) -> None:
    """Feed an RGB triple or a texture (image node on the active UV map) into a colour socket."""
    if isinstance(value, Texture):
        node = tree.nodes.new("ShaderNodeTexImage")
        node.image = _image(value, name)
        node.interpolation = "Linear"
        node.extension = "REPEAT"
        tree.links.new(node.outputs["Color"], socket)
    else:
        socket.default_value = (*[float(c) for c in value], 1.0)


class _Nodes:
    """Node-building helpers on one material's node tree."""

    def __init__(self, tree, name: str):
        self.tree, self.name = tree, name

    def new(self, kind: str, **inputs):
        node = self.tree.nodes.new(kind)
        for key, value in inputs.items():
            node.inputs[key].default_value = value
        return node

    def link(self, socket_from, socket_to) -> None:
        self.tree.links.new(socket_from, socket_to)

    def color(self, socket, value) -> None:
        _color_input(self.tree, socket, value, self.name)

    def ggx(self, roughness: float, color):
        """A single-scatter GGX reflection lobe (Cycles' Glossy node) of Mitsuba's ``roughness``
        (alpha; the node takes its square root) and ``color`` (an RGB triple or a texture; the
        node's own default is 0.8 grey, so it is always set)."""
        lobe = self.new("ShaderNodeBsdfGlossy", Roughness=math.sqrt(roughness))
        lobe.distribution = "GGX"
        self.color(lobe.inputs["Color"], color)
        return lobe

    def mix(self, factor, first, second):
        """Mix(first, second) by ``factor`` (a socket): ``first`` at 0, ``second`` at 1."""
        mix = self.tree.nodes.new("ShaderNodeMixShader")
        self.link(factor, mix.inputs[0])
        self.link(first.outputs[0], mix.inputs[1])
        self.link(second.outputs[0], mix.inputs[2])
        return mix


def material(mat, name: str):
    """A Blender material for a neutral material (table in the module docstring)."""
    import bpy

    out = bpy.data.materials.new(name)
    tree = out.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(shader(mat, _Nodes(tree, name)).outputs[0], output.inputs["Surface"])
    return out


@functools.singledispatch
def shader(mat, nodes: _Nodes):
    """The shader node of a neutral material, built in ``nodes``; one function per class."""
    raise TypeError(f"no Blender material for {type(mat).__name__}")


@shader.register
def _(mat: m.Diffuse, nodes: _Nodes):
    out = nodes.new("ShaderNodeBsdfDiffuse")
    nodes.color(out.inputs["Color"], mat.color)
    return out


@shader.register
def _(mat: m.Glossy, nodes: _Nodes):
    # (1 - F) diffuse + F GGX reflection, F = Fresnel(IOR) towards the viewer: Mitsuba's lfsynth_glossy
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    nodes.color(diffuse.inputs["Color"], mat.color)
    glossy = nodes.ggx(mat.roughness, (1.0, 1.0, 1.0))
    fresnel = nodes.new("ShaderNodeFresnel", IOR=mat.ior)
    return nodes.mix(fresnel.outputs[0], diffuse, glossy)


@shader.register
def _(mat: m.Mirror, nodes: _Nodes):
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    nodes.color(diffuse.inputs["Color"], mat.base)
    glossy = nodes.ggx(0.0, (mat.alpha, mat.alpha, mat.alpha))
    out = nodes.new("ShaderNodeAddShader")
    nodes.link(diffuse.outputs[0], out.inputs[0])
    nodes.link(glossy.outputs[0], out.inputs[1])
    return out


@shader.register
def _(mat: m.RoughConductor, nodes: _Nodes):
    return nodes.ggx(mat.roughness, mat.color)


@shader.register
def _(mat: m.Glass, nodes: _Nodes):
    out = nodes.new("ShaderNodeBsdfGlass", IOR=mat.ior, Roughness=0.0)
    out.distribution = "GGX"
    return out


@shader.register
def _(mat: m.ThinGlass, nodes: _Nodes):
    transparent = nodes.new("ShaderNodeBsdfTransparent")
    nodes.color(transparent.inputs["Color"], mat.tint)
    glossy = nodes.ggx(0.0, (1.0, 1.0, 1.0))
    fresnel = nodes.new("ShaderNodeFresnel")
    # a sheet reflects alike from both sides; Cycles' Fresnel node takes 1/IOR on back faces (with
    # total internal reflection), so a back face gets 1/ior, which the node turns into ior
    geometry = nodes.new("ShaderNodeNewGeometry")
    ior = nodes.new("ShaderNodeMath")
    ior.operation = "MULTIPLY_ADD"
    ior.inputs[1].default_value, ior.inputs[2].default_value = 1.0 / mat.ior - mat.ior, mat.ior
    nodes.link(geometry.outputs["Backfacing"], ior.inputs[0])
    nodes.link(ior.outputs[0], fresnel.inputs["IOR"])
    # a thin sheet reflects R + T^2 R / (1 - R^2) = 2R / (1 + R) over all inner bounces
    twice = nodes.new("ShaderNodeMath")
    twice.operation, twice.inputs[1].default_value = "MULTIPLY", 2.0
    plus_one = nodes.new("ShaderNodeMath")
    plus_one.operation, plus_one.inputs[1].default_value = "ADD", 1.0
    ratio = nodes.new("ShaderNodeMath")
    ratio.operation = "DIVIDE"
    nodes.link(fresnel.outputs[0], twice.inputs[0])
    nodes.link(fresnel.outputs[0], plus_one.inputs[0])
    nodes.link(twice.outputs[0], ratio.inputs[0])
    nodes.link(plus_one.outputs[0], ratio.inputs[1])
    return nodes.mix(ratio.outputs[0], transparent, glossy)


@shader.register
def _(mat: m.Emitter, nodes: _Nodes):
    # one-sided, as Mitsuba's area lights: the back of an emitter is black
    emission = nodes.new("ShaderNodeEmission", Strength=1.0)
    emission.inputs["Color"].default_value = (*mat.radiance, 1.0)
    black = nodes.new("ShaderNodeBsdfDiffuse")
    black.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    geometry = nodes.new("ShaderNodeNewGeometry")
    return nodes.mix(geometry.outputs["Backfacing"], emission, black)


def mesh_object(obj):
    """A Blender mesh object holding a scene object's world-space triangles, uvs and normals."""
    import bpy

    mesh = obj.mesh
    data = bpy.data.meshes.new(obj.name)
    n, f = len(mesh.vertices), len(mesh.faces)
    data.vertices.add(n)
    data.vertices.foreach_set("co", mesh.vertices.astype(np.float32).ravel())
    data.loops.add(3 * f)
    data.loops.foreach_set("vertex_index", mesh.faces.astype(np.int32).ravel())
    data.polygons.add(f)
    data.polygons.foreach_set("loop_start", np.arange(0, 3 * f, 3, dtype=np.int32))
    data.update()
    if mesh.uvs is not None:
        layer = data.uv_layers.new(name="UVMap")
        layer.data.foreach_set("uv", mesh.uvs[mesh.faces.ravel()].astype(np.float32).ravel())
    if mesh.normals is not None:
        data.polygons.foreach_set("use_smooth", np.ones(f, bool))
        data.normals_split_custom_set_from_vertices(mesh.normals.astype(np.float32).tolist())
    data.materials.append(material(obj.material, f"{obj.name}_material"))
    out = bpy.data.objects.new(obj.name, data)
    out.pass_index = obj.label
    return out


@functools.singledispatch
def add_light(light, bscene, index: int) -> None:
    """Add a light without geometry to the Blender scene; one function per class."""
    raise TypeError(f"no Blender light for {type(light).__name__}")


def _world(bscene):
    import bpy

    world = bscene.world or bpy.data.worlds.new("world")
    bscene.world = world
    return world


@add_light.register
def _(light: lt.ConstantEnvironment, bscene, index: int) -> None:
    background = _world(bscene).node_tree.nodes["Background"]
    background.inputs["Color"].default_value = (*light.radiance, 1.0)
    background.inputs["Strength"].default_value = 1.0


@add_light.register
def _(light: lt.ImageEnvironment, bscene, index: int) -> None:
    """The environment looked up exactly as Mitsuba's ``envmap`` does (lfsynth's definition):
    direction e in the environment frame -> u = atan2(e.x, -e.z) / 2π, v = acos(e.y) / π (0 at
    the top row), texel centres at u = (i + 0.5) / W and v = j / (H - 1), bilinear with wrap-around
    in u. Built from math nodes on an Image Texture holding the image plus its first column
    again, so that Cycles' own equirectangular convention (texel centres at (j + 0.5) / H) plays
    no part."""
    world = _world(bscene)
    tree = world.node_tree
    data = light.texture.data
    height, width = data.shape[:2]
    padded = Texture(np.concatenate([data, data[:, :1]], axis=1), light.texture.params)
    image = tree.nodes.new("ShaderNodeTexImage")
    image.image = _image(padded, f"environment_{index}")
    image.interpolation, image.extension = "Linear", "EXTEND"

    def math_node(operation, a, b=None):
        node = tree.nodes.new("ShaderNodeMath")
        node.operation = operation
        for socket, value in zip(node.inputs, (a, b)):
            if value is None:
                continue
            if isinstance(value, (int, float)):
                socket.default_value = float(value)
            else:
                tree.links.new(value, socket)
        return node.outputs[0]

    env_from_world = np.linalg.inv(np.asarray(light.world_from_env, np.float64))[:3, :3]
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    e = []
    for row in env_from_world:
        dot = tree.nodes.new("ShaderNodeVectorMath")
        dot.operation = "DOT_PRODUCT"
        dot.inputs[1].default_value = tuple(float(c) for c in row)
        tree.links.new(coordinates.outputs["Generated"], dot.inputs[0])
        e.append(dot.outputs["Value"])
    length = math_node(
        "SQRT",
        math_node(
            "ADD",
            math_node("ADD", math_node("MULTIPLY", e[0], e[0]), math_node("MULTIPLY", e[1], e[1])),
            math_node("MULTIPLY", e[2], e[2]),
        ),
    )
    u = math_node(
        "DIVIDE", math_node("ARCTAN2", e[0], math_node("MULTIPLY", e[2], -1.0)), 2.0 * math.pi
    )
    u = math_node("FRACT", math_node("SUBTRACT", u, 0.5 / width))  # texel i at u = (i + 0.5) / W
    v = math_node("DIVIDE", math_node("ARCCOSINE", math_node("DIVIDE", e[1], length)), math.pi)
    # padded image of W + 1 columns: x = u·W texels -> (x + 0.5) / (W + 1); rows bottom-up in Blender
    uv_x = math_node(
        "DIVIDE", math_node("ADD", math_node("MULTIPLY", u, float(width)), 0.5), float(width + 1)
    )
    uv_y = math_node(
        "DIVIDE",
        math_node(
            "ADD", math_node("MULTIPLY", math_node("SUBTRACT", 1.0, v), float(height - 1)), 0.5
        ),
        float(height),
    )
    combine = tree.nodes.new("ShaderNodeCombineXYZ")
    tree.links.new(uv_x, combine.inputs["X"])
    tree.links.new(uv_y, combine.inputs["Y"])
    tree.links.new(combine.outputs["Vector"], image.inputs["Vector"])
    background = tree.nodes["Background"]
    background.inputs["Strength"].default_value = float(light.scale)
    tree.links.new(image.outputs["Color"], background.inputs["Color"])


@add_light.register
def _(light: lt.PointLight, bscene, index: int) -> None:
    import bpy

    peak = max(light.intensity) or 1.0
    data = bpy.data.lights.new(f"light_{index}", "POINT")
    data.energy = 4.0 * math.pi * peak  # W from W/sr
    data.color = tuple(c / peak for c in light.intensity)
    data.shadow_soft_size = 0.0
    obj = bpy.data.objects.new(f"light_{index}", data)
    obj.location = tuple(float(c) for c in light.position)
    bscene.collection.objects.link(obj)


@add_light.register
def _(light: lt.DirectionalLight, bscene, index: int) -> None:
    import bpy
    import mathutils

    peak = max(light.irradiance) or 1.0
    data = bpy.data.lights.new(f"light_{index}", "SUN")
    data.energy = peak
    data.color = tuple(c / peak for c in light.irradiance)
    data.angle = 0.0
    obj = bpy.data.objects.new(f"light_{index}", data)
    direction = mathutils.Vector([float(c) for c in light.direction]).normalized()
    obj.rotation_euler = (
        (-direction).to_track_quat("Z", "Y").to_euler()
    )  # a sun shines along its -Z
    bscene.collection.objects.link(obj)


@dataclass(frozen=True)
class BlenderOptions:
    """Options only the Blender backend has.

    Attributes:
        mode: ``per-view`` (move one camera and render, persistent data) or ``keyframed`` (one
            keyframed camera, a frame per view).
    """

    mode: str = "per-view"

    def __post_init__(self):
        if self.mode not in ("per-view", "keyframed"):
            raise ValueError(f"blender mode must be per-view or keyframed, got {self.mode!r}")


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
        mode: str = "per-view",
        blend_file: str | None = None,
        guides: bool = False,
        device: str = "cpu",
    ):
        import bpy

        self._bpy = bpy
        self.camera = camera
        self.mode = mode
        if blend_file is not None:
            with quiet():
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
        if mode == "keyframed":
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
        elif mode != "per-view":
            raise ValueError(f"mode must be per-view or keyframed, got {mode!r}")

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
            out.append(one)
        return out

    def render_passes(
        self, v: int, h: int, seed: int, spp: int | None = None
    ) -> dict[str, np.ndarray]:
        """All passes of view (v, h): combined [Y, X, 3], depth, normal, index (``spp`` samples,
        default the renderer's)."""
        self.bscene.cycles.samples = int(spp or self.spp)
        if self.mode == "keyframed":
            self.bscene.frame_set(self._frames[(v, h)])
        else:
            place_camera(self.cam, self.camera, v, h)
        self.bscene.cycles.seed = int(seed) % 2**31
        path = os.path.join(self.tmp, "view.exr")
        self.bscene.render.filepath = path
        with quiet():
            self._bpy.ops.render.render(write_still=True)
        passes = read_passes(path)
        os.remove(path)
        return passes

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
    from lfsynth.synthesis.render.devices import resolve

    blend = getattr(scene, "blend_file", "") or None
    device = resolve(settings.device, "blender")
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
