"""Light fields from any user .blend file: its active camera becomes the centre camera, its
evaluated meshes feed the ray caster, its materials are classified into the GT material classes.

Supported: mesh, curve, surface, text and metaball objects with their modifiers applied (the
evaluated depsgraph, instances included); perspective cameras with any sensor fit; depth of
field's focus distance as the zero-disparity plane. Ignored, with a warning: volumes,
displacement (Cycles displaces at render time, the ray caster sees the undisplaced mesh), the
file's own camera shift, hair/particles without geometry. Orthographic and panoramic cameras are
refused.
"""
from __future__ import annotations

import math
import os
import warnings

import numpy as np

from ..camera import BLENDER_FROM_OPENCV, CameraGrid
from ..errors import InputError
from ..scene import materials as m
from ..scene.mesh import TriMesh, merge
from ..scene.model import Scene
from ..scene.shapes import triangles

GEOMETRY = {"MESH", "CURVE", "SURFACE", "FONT", "META"}


def _input(node, name: str, default: float = 0.0) -> float:
    socket = node.inputs.get(name)
    if socket is None or socket.is_linked:
        return default
    value = socket.default_value
    return float(value if np.ndim(value) == 0 else np.mean(list(value)[:3]))


def classify(material) -> tuple[object, list[str]]:
    """A neutral material standing for a Blender material's GT class, and what was ignored."""
    ignored = []
    if material is None or not material.use_nodes or material.node_tree is None:
        return m.Diffuse(), ignored
    nodes = material.node_tree.nodes
    outputs = [n for n in nodes if n.type == "OUTPUT_MATERIAL"]
    for out in outputs:
        if out.inputs["Volume"].is_linked:
            ignored.append("volume")
        if out.inputs["Displacement"].is_linked:
            ignored.append("displacement")
    kinds = {n.type for n in nodes}
    if "EMISSION" in kinds and not ({"BSDF_PRINCIPLED", "BSDF_DIFFUSE"} & kinds):
        return m.Emitter(), ignored
    if {"BSDF_GLASS", "BSDF_REFRACTION", "BSDF_TRANSPARENT"} & kinds:
        return m.Glass(), ignored
    for node in nodes:
        if node.type == "BSDF_PRINCIPLED":
            transmission = _input(node, "Transmission Weight", _input(node, "Transmission"))
            metallic, roughness = _input(node, "Metallic"), _input(node, "Roughness", 0.5)
            if transmission > 0.5:
                return m.Glass(), ignored
            if metallic > 0.5 and roughness < 0.1:
                return m.Mirror(), ignored
            if metallic > 0.5 or roughness < 0.3:
                return m.Glossy(), ignored
            return m.Diffuse(), ignored
        if node.type == "BSDF_GLOSSY":
            return (m.Mirror() if _input(node, "Roughness", 0.5) < 0.1 else m.Glossy()), ignored
    return m.Diffuse(), ignored


def open_blend(path: str):
    """Open a .blend file in bpy; InputError when it is missing or not a readable .blend."""
    import bpy

    if not os.path.isfile(path):
        raise InputError(path, ".blend file not found")
    with open(path, "rb") as f:
        head = f.read(12)
    if not (head.startswith(b"BLENDER") or head[:2] == b"\x1f\x8b" or head[:4] == b"\x28\xb5\x2f\xfd"):
        raise InputError(path, "not a .blend file (no BLENDER header)")
    from .blender import quiet

    try:
        with quiet():
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path))
    except RuntimeError as exc:
        raise InputError(path, f"Blender cannot read it ({str(exc).strip().splitlines()[-1]})") from None
    return bpy.context.scene


def camera_from_blend(path: str, bscene, grid=(9, 9)) -> CameraGrid:
    """The camera grid centred on the file's active camera (baseline set later)."""
    cam = bscene.camera
    if cam is None:
        raise InputError(path, "has no active camera (scene.camera is empty)")
    data = cam.data
    if data.type != "PERSP":
        raise InputError(path, f"camera {cam.name!r} is {data.type.lower()}; only perspective cameras are supported")
    scale = bscene.render.resolution_percentage / 100.0
    X, Y = max(1, round(bscene.render.resolution_x * scale)), max(1, round(bscene.render.resolution_y * scale))
    if data.sensor_fit == "HORIZONTAL" or (data.sensor_fit == "AUTO" and X >= Y):
        f_px = data.lens / data.sensor_width * X
    elif data.sensor_fit == "AUTO":
        f_px = data.lens / data.sensor_width * Y
    else:
        f_px = data.lens / data.sensor_height * Y
    if data.shift_x or data.shift_y:
        warnings.warn(f"{path}: the camera's own shift is ignored (lfsynth shifts every view itself)")
    focus = math.inf
    if data.dof.use_dof:
        if data.dof.focus_object is not None:
            to_focus = np.array(data.dof.focus_object.matrix_world.translation) - np.array(cam.matrix_world.translation)
            focus = float(abs(np.dot(to_focus, -np.array(cam.matrix_world.to_3x3().col[2]))))
        else:
            focus = float(data.dof.focus_distance)
    pose = np.array(cam.matrix_world) @ BLENDER_FROM_OPENCV
    pose[:3, :3] /= np.linalg.norm(pose[:3, :3], axis=0)  # drop any object scale
    return CameraGrid(grid=tuple(grid), resolution=(Y, X), baseline_m=(0.01, 0.01), focal_length_mm=data.lens, sensor_size_mm=data.lens * max(X, Y) / f_px, focus_distance_m=focus if focus > 0 else math.inf, world_from_center=pose)


def scene_from_blend(path: str) -> Scene:
    """A :class:`Scene` for the ground truth of a .blend file (its ``blend_file`` attribute makes the
    Blender backend render the file itself). Labels: objects in name order, from 1."""
    import bpy

    bscene = open_blend(path)
    camera = camera_from_blend(path, bscene)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    found = {}
    ignored = set()
    for instance in depsgraph.object_instances:
        obj = instance.object
        if obj.type not in GEOMETRY or obj.original.hide_render:
            continue
        mesh = obj.to_mesh()
        try:
            mesh.calc_loop_triangles()
            n = len(mesh.vertices)
            if n == 0 or len(mesh.loop_triangles) == 0:
                continue
            co = np.empty(n * 3, np.float32)
            mesh.vertices.foreach_get("co", co)
            tris = np.empty(len(mesh.loop_triangles) * 3, np.int32)
            mesh.loop_triangles.foreach_get("vertices", tris)
            world = np.array(instance.matrix_world)
            vertices = co.reshape(-1, 3).astype(np.float64) @ world[:3, :3].T + world[:3, 3]
            material, skipped = classify(obj.active_material)
        finally:
            obj.to_mesh_clear()
        ignored |= set(skipped)
        name = obj.name if not instance.is_instance else f"{instance.parent.name}/{obj.name}"
        found.setdefault(name, []).append((TriMesh(vertices, tris.reshape(-1, 3)), material))
    if not found:
        raise InputError(path, "holds no visible geometry")
    for what in sorted(ignored):
        warnings.warn(f"{path}: {what} is ignored by the ground truth")
    scene = Scene(os.path.splitext(os.path.basename(path))[0], camera=camera, category="blend", description=f"from {os.path.abspath(path)}")
    for name in sorted(found):
        parts = found[name]
        mesh = merge([p[0] for p in parts]) if len(parts) > 1 else parts[0][0]
        scene.add(name, triangles(mesh, kind="blend", source=name), parts[0][1])
    scene.blend_file = os.path.abspath(path)
    return scene


def default_baseline(scene: Scene) -> float:
    """A baseline (m) giving 1 px of disparity at the nearest surface of the centre view (focus at
    infinity), or 1 px between the nearest surface and the focus plane when it is finite."""
    from ..raycast import RayCaster

    probe = scene.camera.replace(grid=(1, 1))
    depth = RayCaster.from_scene(scene).view(probe, 0, 0, second_layer=False, edges=False)["depth"]
    z_near = float(np.nanmin(depth)) if np.isfinite(depth).any() else 1.0
    zf = scene.camera.focus_distance_m
    span = 1.0 / z_near - (1.0 / zf if math.isfinite(zf) and zf > z_near else 0.0)
    return 1.0 / (scene.camera.focal_length_px * max(span, 1e-9))
