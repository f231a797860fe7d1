"""The Blender backend: the neutral scene in bpy 5.0 / Cycles on the CPU, headless.

Views keep parallel axes: one camera moved to each grid position with the centre camera's
orientation, its sensor shifted by :meth:`CameraGrid.blender_shift`. Passes (Combined, planar
Z, Normal, Object Index) come back through a multilayer EXR in /dev/shm, read with ``OpenEXR``.
Pixel filter: a one-pixel box, as in the Mitsuba backend. Materials:

==============  ===============================================================================
Diffuse         Diffuse BSDF
Glossy          Principled BSDF (Blender roughness = sqrt(GGX alpha), IOR)
Mirror          Add(Diffuse(base), Glossy(colour alpha, roughness 0)): base + alpha * reflection
RoughConductor  Glossy BSDF (GGX, roughness sqrt(alpha), colour)
Glass           Glass BSDF (IOR)
ThinGlass       Mix(Transparent(tint), Glossy(white, 0), 2R/(1+R)), R = Fresnel(IOR): a thin sheet
Emitter         Emission (radiance, strength 1)
==============  ===============================================================================
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from contextlib import contextmanager

import numpy as np

from ..camera import BLENDER_FROM_OPENCV, CameraGrid
from ..scene import lights as lt
from ..scene import materials as m
from ..scene.model import Scene
from ..scene.textures import Texture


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
    """``{combined [Y,X,3], depth [Y,X], normal [Y,X,3], index [Y,X]}`` float32 from a multilayer EXR."""
    import OpenEXR

    out = {}
    with OpenEXR.File(path) as f:
        for part in f.parts:
            channels = part.channels
            name = part.name().split(".", 1)[-1]
            if name == "Combined":
                out["combined"] = np.asarray(next(iter(channels.values())).pixels, np.float32)[..., :3]
            elif name == "Depth":
                out["depth"] = np.asarray(next(iter(channels.values())).pixels, np.float32)
            elif name == "Normal":
                out["normal"] = np.stack([np.asarray(channels[f"{part.name()}.{c}"].pixels, np.float32) for c in "XYZ"], -1)
            elif name == "Object Index":
                out["index"] = np.asarray(next(iter(channels.values())).pixels, np.float32)
    return out


def setup_cycles(bscene, camera: CameraGrid, spp: int, denoise: bool, max_depth: int, persistent: bool = True) -> None:
    """Cycles on the CPU with lfsynth's settings: box filter, no dither, linear EXR passes."""
    bscene.render.engine = "CYCLES"
    cycles = bscene.cycles
    cycles.device = "CPU"
    cycles.samples = int(spp)
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = bool(denoise)
    cycles.pixel_filter_type = "BOX"
    cycles.filter_width = 1.0
    cycles.max_bounces = cycles.glossy_bounces = cycles.transmission_bounces = int(max_depth)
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
    data.lens, data.sensor_width, data.sensor_fit = camera.focal_length_mm, camera.sensor_size_mm, "AUTO"
    data.shift_x, data.shift_y = camera.blender_shift(v, h)
    data.clip_start, data.clip_end = 1e-3, 1e5
    cam_object.matrix_world = mathutils.Matrix((camera.world_from_camera(v, h) @ BLENDER_FROM_OPENCV).tolist())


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


def material(mat, name: str):
    """A Blender material for a neutral material (table in the module docstring)."""
    import bpy

    out = bpy.data.materials.new(name)
    tree = out.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")

    def node(kind, **inputs):
        n = tree.nodes.new(kind)
        for key, value in inputs.items():
            n.inputs[key].default_value = value
        return n

    if isinstance(mat, m.Diffuse):
        shader = node("ShaderNodeBsdfDiffuse")
        _color_input(tree, shader.inputs["Color"], mat.color, name)
    elif isinstance(mat, m.Glossy):
        shader = node("ShaderNodeBsdfPrincipled", Roughness=math.sqrt(mat.roughness), IOR=mat.ior, Metallic=0.0)
        _color_input(tree, shader.inputs["Base Color"], mat.color, name)
    elif isinstance(mat, m.Mirror):
        diffuse = node("ShaderNodeBsdfDiffuse")
        _color_input(tree, diffuse.inputs["Color"], mat.base, name)
        glossy = node("ShaderNodeBsdfGlossy", Roughness=0.0)
        glossy.inputs["Color"].default_value = (mat.alpha, mat.alpha, mat.alpha, 1.0)
        shader = tree.nodes.new("ShaderNodeAddShader")
        tree.links.new(diffuse.outputs[0], shader.inputs[0])
        tree.links.new(glossy.outputs[0], shader.inputs[1])
    elif isinstance(mat, m.RoughConductor):
        shader = node("ShaderNodeBsdfGlossy", Roughness=math.sqrt(mat.roughness))
        _color_input(tree, shader.inputs["Color"], mat.color, name)
    elif isinstance(mat, m.Glass):
        shader = node("ShaderNodeBsdfGlass", IOR=mat.ior, Roughness=0.0)
    elif isinstance(mat, m.ThinGlass):
        transparent = tree.nodes.new("ShaderNodeBsdfTransparent")
        _color_input(tree, transparent.inputs["Color"], mat.tint, name)
        glossy = node("ShaderNodeBsdfGlossy", Roughness=0.0)
        fresnel = node("ShaderNodeFresnel", IOR=mat.ior)
        # a thin sheet reflects R + T^2 R / (1 - R^2) = 2R / (1 + R) over all inner bounces
        twice = tree.nodes.new("ShaderNodeMath")
        twice.operation, twice.inputs[1].default_value = "MULTIPLY", 2.0
        plus_one = tree.nodes.new("ShaderNodeMath")
        plus_one.operation, plus_one.inputs[1].default_value = "ADD", 1.0
        ratio = tree.nodes.new("ShaderNodeMath")
        ratio.operation = "DIVIDE"
        tree.links.new(fresnel.outputs[0], twice.inputs[0])
        tree.links.new(fresnel.outputs[0], plus_one.inputs[0])
        tree.links.new(twice.outputs[0], ratio.inputs[0])
        tree.links.new(plus_one.outputs[0], ratio.inputs[1])
        shader = tree.nodes.new("ShaderNodeMixShader")
        tree.links.new(ratio.outputs[0], shader.inputs[0])
        tree.links.new(transparent.outputs[0], shader.inputs[1])
        tree.links.new(glossy.outputs[0], shader.inputs[2])
    elif isinstance(mat, m.Emitter):
        shader = node("ShaderNodeEmission", Strength=1.0)
        shader.inputs["Color"].default_value = (*mat.radiance, 1.0)
    else:
        raise TypeError(f"no Blender material for {type(mat).__name__}")
    tree.links.new(shader.outputs[0], output.inputs["Surface"])
    return out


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


def add_light(bscene, light, index: int) -> None:
    import bpy
    import mathutils

    if isinstance(light, lt.ConstantEnvironment):
        world = bscene.world or bpy.data.worlds.new("world")
        bscene.world = world
        background = world.node_tree.nodes["Background"]
        background.inputs["Color"].default_value = (*light.radiance, 1.0)
        background.inputs["Strength"].default_value = 1.0
        return
    if isinstance(light, lt.ImageEnvironment):
        world = bscene.world or bpy.data.worlds.new("world")
        bscene.world = world
        env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
        env.image = _image(light.texture, f"environment_{index}")
        background = world.node_tree.nodes["Background"]
        background.inputs["Strength"].default_value = float(light.scale)
        world.node_tree.links.new(env.outputs["Color"], background.inputs["Color"])
        return
    if isinstance(light, lt.PointLight):
        peak = max(light.intensity) or 1.0
        data = bpy.data.lights.new(f"light_{index}", "POINT")
        data.energy = 4.0 * math.pi * peak  # W from W/sr
        data.color = tuple(c / peak for c in light.intensity)
        data.shadow_soft_size = 0.0
        obj = bpy.data.objects.new(f"light_{index}", data)
        obj.location = tuple(float(c) for c in light.position)
    elif isinstance(light, lt.DirectionalLight):
        peak = max(light.irradiance) or 1.0
        data = bpy.data.lights.new(f"light_{index}", "SUN")
        data.energy = peak
        data.color = tuple(c / peak for c in light.irradiance)
        data.angle = 0.0
        obj = bpy.data.objects.new(f"light_{index}", data)
        direction = mathutils.Vector([float(c) for c in light.direction]).normalized()
        obj.rotation_euler = (-direction).to_track_quat("Z", "Y").to_euler()  # a sun shines along its -Z
    else:
        raise TypeError(f"no Blender light for {type(light).__name__}")
    bscene.collection.objects.link(obj)


class BlenderRenderer:
    """Renders views of one scene with Cycles.

    Args:
        scene: the neutral scene (None together with ``blend_file``: render that file as it is).
        camera: the camera grid.
        spp: samples per pixel; ``denoise``: OpenImageDenoise on each view.
        mode: ``per-view`` (move one camera and render, persistent data) or ``keyframed`` (one
            keyframed camera, a frame per view).
    """

    name = "blender"

    def __init__(self, scene: Scene | None, camera: CameraGrid, spp: int = 16, denoise: bool = False, max_depth: int = 12, mode: str = "per-view", blend_file: str | None = None):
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
                add_light(self.bscene, light, i)
        setup_cycles(self.bscene, camera, spp, denoise, max_depth)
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
        return {"blender": self._bpy.app.version_string, "engine": "CYCLES", "mode": self.mode}

    def render_passes(self, v: int, h: int, seed: int) -> dict[str, np.ndarray]:
        """All passes of view (v, h): combined [Y, X, 3], depth, normal, index."""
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
        shutil.rmtree(self.tmp, ignore_errors=True)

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
