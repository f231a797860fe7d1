"""Light fields from any user .blend file: its active camera becomes the centre camera, the
meshes Cycles renders feed the ray caster, its materials are classified into the GT material
classes (per face, by material slot).

Supported: mesh, curve, surface, text and metaball objects as evaluated for rendering (render
levels of modifiers, render visibility, instances included), with their smooth, flat and custom
normals; perspective cameras with any sensor fit; depth of field's focus distance as the
zero-disparity plane. Every view's Cycles Z pass is compared with the ground truth; pixels that
disagree (alpha cut-outs, displacement, anything else the ray caster cannot see) are marked
invalid and counted (``/meta/render`` ``z_pass_disagreements``). Ignored, with a warning:
volumes, displacement, the file's own camera shift, hair/particles without geometry.
Orthographic and panoramic cameras are refused.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from lfsynth.core.camera import BLENDER_FROM_OPENCV, CameraGrid
from lfsynth.core.errors import InputError
from lfsynth.core.mesh import TriMesh, merge
from lfsynth.core.raycast import RayCaster
from lfsynth.synthesis.render.blender import render_layer
from lfsynth.synthesis.render.stdout import silenced_stdout
from lfsynth.synthesis.scene import materials as m
from lfsynth.synthesis.scene.model import Scene
from lfsynth.synthesis.scene.shapes import triangles

GEOMETRY = {"MESH", "CURVE", "SURFACE", "FONT", "META"}


def _input(node, name: str, default: float = 0.0) -> float:
    socket = node.inputs.get(name)
    if socket is None or socket.is_linked:
        return default
    value = socket.default_value
    return float(value if np.ndim(value) == 0 else np.mean(list(value)[:3]))


def _glass(material, node, default: float):
    """Thick glass of the node's IOR; ValueError naming the material where it is not > 0."""
    ior = _input(node, "IOR", default)
    if not (math.isfinite(ior) and ior > 0):
        raise ValueError(
            f"material {material.name!r} has IOR {ior:g}; an index of refraction must be > 0"
        )
    return m.Glass(ior)


def classify(material) -> tuple[object, list[str]]:
    """A neutral material standing for a Blender material's GT class, and what was ignored;
    ValueError for a glass whose IOR is not > 0."""
    ignored = []
    if material is None or material.node_tree is None:  # bpy 5: every material has its node tree
        return m.Diffuse(), ignored
    nodes = material.node_tree.nodes
    outputs = [n for n in nodes if n.type == "OUTPUT_MATERIAL"]
    for out in outputs:
        if out.inputs["Volume"].is_linked:
            ignored.append(f"the volume of material {material.name!r}")
        if out.inputs["Displacement"].is_linked:
            ignored.append(f"the displacement of material {material.name!r}")
    kinds = {n.type for n in nodes}
    for node in nodes:
        alpha = node.inputs.get("Alpha") if node.type == "BSDF_PRINCIPLED" else None
        if alpha is not None and (alpha.is_linked or alpha.default_value < 1.0):
            ignored.append(
                f"the alpha of material {material.name!r} (cut-outs: the pixels where Cycles sees "
                "through them are marked invalid)"
            )
    if "EMISSION" in kinds and not ({"BSDF_PRINCIPLED", "BSDF_DIFFUSE"} & kinds):
        return m.Emitter(), ignored
    for node in nodes:
        if node.type in ("BSDF_GLASS", "BSDF_REFRACTION"):
            return _glass(material, node, 1.45), ignored
    if "BSDF_TRANSPARENT" in kinds:
        return m.ThinGlass(), ignored
    for node in nodes:
        if node.type == "BSDF_PRINCIPLED":
            transmission = _input(node, "Transmission Weight", _input(node, "Transmission"))
            metallic, roughness = _input(node, "Metallic"), _input(node, "Roughness", 0.5)
            if transmission > 0.5:
                return _glass(material, node, 1.5), ignored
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
    if not (
        head.startswith(b"BLENDER") or head[:2] == b"\x1f\x8b" or head[:4] == b"\x28\xb5\x2f\xfd"
    ):
        raise InputError(path, "not a .blend file (no BLENDER header)")
    try:
        with silenced_stdout():
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path))
    except RuntimeError as exc:
        raise InputError(
            path, f"Blender cannot read it ({str(exc).strip().splitlines()[-1]})"
        ) from None
    return bpy.context.scene


def camera_from_blend(path: str, bscene, grid=(9, 9)) -> CameraGrid:
    """The camera grid centred on the file's active camera (baseline set later)."""
    cam = bscene.camera
    if cam is None:
        raise InputError(path, "has no active camera (scene.camera is empty)")
    data = cam.data
    if data.type != "PERSP":
        raise InputError(
            path,
            f"camera {cam.name!r} is {data.type.lower()}; only perspective cameras are supported",
        )
    scale = bscene.render.resolution_percentage / 100.0
    X, Y = (
        max(1, round(bscene.render.resolution_x * scale)),
        max(1, round(bscene.render.resolution_y * scale)),
    )
    if data.sensor_fit == "HORIZONTAL" or (data.sensor_fit == "AUTO" and X >= Y):
        f_px = data.lens / data.sensor_width * X
    elif data.sensor_fit == "AUTO":
        f_px = data.lens / data.sensor_width * Y
    else:
        f_px = data.lens / data.sensor_height * Y
    if data.shift_x or data.shift_y:
        warnings.warn(
            f"{path}: the camera's own shift is ignored (lfsynth shifts every view itself)"
        )
    focus = math.inf
    if data.dof.use_dof:
        if data.dof.focus_object is not None:
            to_focus = np.array(data.dof.focus_object.matrix_world.translation) - np.array(
                cam.matrix_world.translation
            )
            focus = float(abs(np.dot(to_focus, -np.array(cam.matrix_world.to_3x3().col[2]))))
        else:
            focus = float(data.dof.focus_distance)
    pose = np.array(cam.matrix_world) @ BLENDER_FROM_OPENCV
    pose[:3, :3] /= np.linalg.norm(pose[:3, :3], axis=0)  # drop any object scale
    return CameraGrid(
        grid=tuple(grid),
        resolution=(Y, X),
        baseline_m=(0.01, 0.01),
        focal_length_mm=data.lens,
        sensor_size_mm=data.lens * max(X, Y) / f_px,
        focus_distance_m=focus if focus > 0 else math.inf,
        world_from_center=pose,
    )


def scene_from_blend(path: str) -> Scene:
    """A :class:`Scene` for the ground truth of a .blend file (its ``blend_file`` attribute makes
    the Blender backend render the file itself). Labels: objects in name order, from 1; an object
    with several materials becomes one part per material, named ``object/material``.

    The geometry is what Cycles renders: the depsgraph evaluated for rendering (render levels of
    subdivision, render visibility, geometry nodes' "Is Viewport" false), with the meshes'
    split normals (smooth, flat and custom normals as shaded).
    """
    bscene = open_blend(path)
    camera = camera_from_blend(path, bscene)
    found: dict[str, list] = {}
    ignored: set[str] = set()
    enabled = [layer.name for layer in bscene.view_layers if layer.use]
    layer = render_layer(bscene)
    if len(enabled) > 1:
        warnings.warn(
            f"{path}: {len(enabled)} view layers are enabled for rendering; lfsynth renders and "
            f"takes the ground truth of {layer.name!r} only"
        )
    try:
        geometry = render_geometry(bscene)
    except ValueError as exc:  # a material lfsynth cannot model (classify)
        raise InputError(path, str(exc)) from None
    for name, corners, normals, materials_of_faces in geometry:
        for (material_name, neutral, skipped), faces in materials_of_faces.items():
            ignored |= set(skipped)
            part = name if len(materials_of_faces) == 1 else f"{name}/{material_name}"
            mesh = TriMesh(
                corners[faces].reshape(-1, 3),
                np.arange(3 * len(faces)).reshape(-1, 3),
                normals[faces].reshape(-1, 3),
            )
            found.setdefault(part, []).append((mesh, neutral))
    if not found:
        raise InputError(path, "holds no visible geometry")
    for what in sorted(ignored):
        warnings.warn(f"{path}: {what} is ignored by the ground truth")
    scene = Scene(
        os.path.splitext(os.path.basename(path))[0],
        camera=camera,
        category="blend",
        description=f"from {os.path.abspath(path)}",
    )
    for name in sorted(found):
        parts = found[name]
        mesh = merge([p[0] for p in parts]) if len(parts) > 1 else parts[0][0]
        material = parts[0][1]
        if isinstance(material, m.Glass) and mesh.open_edges():
            material = m.ThinGlass(max(1.0, material.ior))  # an open glass sheet is a pane
        scene.add(name, triangles(mesh, kind="blend", source=name), material)
    scene.blend_file = os.path.abspath(path)
    return scene


def render_geometry(bscene) -> list[tuple[str, np.ndarray, np.ndarray, dict]]:
    """The scene's geometry as Cycles renders it: per object (instances named
    ``parent/object``) float64 [T, 3, 3] triangle corners and [T, 3, 3] unit corner normals in
    world coordinates, and ``{(material name, neutral material, what it ignores): triangle
    indices}``.

    A minimal render engine receives the render-evaluated depsgraph (which
    ``evaluated_depsgraph_get`` does not give: that one is the viewport's), once per view layer
    enabled for rendering: call it with one enabled
    (:func:`~lfsynth.synthesis.render.blender.render_layer`).
    """
    import bpy

    collected, failed = [], []

    class GroundTruthEngine(bpy.types.RenderEngine):
        bl_idname = "LFSYNTH_GROUND_TRUTH"
        bl_label = "lfsynth ground truth"

        def render(self, depsgraph):
            try:  # Blender prints and swallows what a render callback raises: keep it
                for instance in depsgraph.object_instances:
                    obj = instance.object
                    if obj.type in GEOMETRY and not obj.original.hide_render:
                        item = _instance_geometry(instance)
                        if item is not None:
                            collected.append(item)
            except Exception as exc:  # noqa: BLE001 - re-raised below, outside Blender's callback
                failed.append(exc)
            result = self.begin_result(0, 0, 1, 1)
            self.end_result(result)

    engine, resolution = (
        bscene.render.engine,
        (
            bscene.render.resolution_x,
            bscene.render.resolution_y,
            bscene.render.resolution_percentage,
        ),
    )
    bpy.utils.register_class(GroundTruthEngine)
    try:
        bscene.render.engine = GroundTruthEngine.bl_idname
        bscene.render.resolution_x = bscene.render.resolution_y = 1
        bscene.render.resolution_percentage = 100
        with silenced_stdout():
            bpy.ops.render.render()
    finally:
        bscene.render.engine = engine
        (
            bscene.render.resolution_x,
            bscene.render.resolution_y,
            bscene.render.resolution_percentage,
        ) = resolution
        bpy.utils.unregister_class(GroundTruthEngine)
    if failed:
        raise failed[0]
    return collected


def _instance_geometry(instance):
    """``(name, corners, normals, {material: faces})`` of one evaluated object instance, or None."""
    obj = instance.object
    mesh = obj.to_mesh()
    try:
        mesh.calc_loop_triangles()
        count = len(mesh.loop_triangles)
        if len(mesh.vertices) == 0 or count == 0:
            return None
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        tris = np.empty(count * 3, np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
        split = np.empty(count * 9, np.float32)
        mesh.loop_triangles.foreach_get("split_normals", split)
        slot = np.empty(count, np.int32)
        mesh.loop_triangles.foreach_get("material_index", slot)
        slots = [s.material for s in obj.material_slots] or [None]
    finally:
        obj.to_mesh_clear()
    world = np.array(instance.matrix_world)
    corners = (
        co.reshape(-1, 3).astype(np.float64)[tris.reshape(-1, 3)] @ world[:3, :3].T + world[:3, 3]
    )
    normals = split.reshape(-1, 3, 3).astype(np.float64) @ np.linalg.inv(
        world[:3, :3]
    )  # inverse transpose, row vectors
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-300)
    by_material: dict = {}
    for index in np.unique(slot):
        material = slots[min(int(index), len(slots) - 1)]
        neutral, skipped = classify(
            material
        )  # now: the evaluated material is freed with the depsgraph
        key = (material.name if material is not None else "none", neutral, tuple(skipped))
        by_material.setdefault(key, []).append(np.flatnonzero(slot == index))
    name = obj.name if not instance.is_instance else f"{instance.parent.name}/{obj.name}"
    return name, corners, normals, {k: np.concatenate(v) for k, v in by_material.items()}


def default_baseline(scene: Scene) -> float:
    """A baseline (m) giving 1 px of disparity at the nearest surface of the centre view (focus at
    infinity), or 1 px between the nearest surface and the focus plane when it is finite."""
    probe = scene.camera.replace(grid=(1, 1))
    depth = RayCaster.from_scene(scene).view(probe, 0, 0, second_layer=False, edges=False)["depth"]
    z_near = float(np.nanmin(depth)) if np.isfinite(depth).any() else 1.0
    zf = scene.camera.focus_distance_m
    span = 1.0 / z_near - (1.0 / zf if math.isfinite(zf) and zf > z_near else 0.0)
    return 1.0 / (scene.camera.focal_length_px * max(span, 1e-9))
