"""The neutral scene in bpy: Blender materials, meshes and lights for the Blender backend.

Each material and light class has its own ``functools.singledispatch`` function (:func:`shader`,
:func:`add_light`), so that a new class fails loudly (``TypeError``) until it is converted; the
table of materials is in :mod:`lfsynth.synthesis.render.blender`. ``bpy`` is imported only when a
function here runs.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from lfsynth.synthesis.scene import lights as lt
from lfsynth.synthesis.scene import materials as m
from lfsynth.synthesis.scene.textures import Texture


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
    # (1 - F) diffuse + F GGX reflection, F = Fresnel(IOR) towards the viewer: Mitsuba's
    # lfsynth_glossy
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
    # padded image of W + 1 columns: x = u·W texels -> (x + 0.5) / (W + 1); rows bottom-up in
    # Blender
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
