"""The camera model's renderer parameters against real renders (Mitsuba 3 scalar_rgb)."""

from __future__ import annotations

import numpy as np
import pytest

from lfsynth import CameraGrid

mi = pytest.importorskip("mitsuba")


@pytest.mark.parametrize("v,h", [(0, 2), (2, 0), (1, 1)])
def test_mitsuba_principal_point_offset_matches_a_render(v, h):
    """A small emitting sphere rendered with the model's principal_point_offset lands where K
    says."""
    mi.set_variant("scalar_rgb")
    cam = CameraGrid(
        grid=(3, 3),
        resolution=(48, 64),
        baseline_m=(0.05, 0.05),
        focal_length_mm=30,
        sensor_size_mm=36,
        focus_distance_m=1.0,
    )
    ox, oy = cam.mitsuba_principal_point_offset(v, h)
    point = np.array([0.08, 0.05, 1.2])  # world = the centre camera's OpenCV frame
    origin = cam.center_from_camera(v, h)[:3, 3]
    sensor = {
        "type": "perspective",
        "fov": cam.fov_deg("larger"),
        "fov_axis": "larger",
        "principal_point_offset_x": ox,
        "principal_point_offset_y": oy,
        # Mitsuba's camera looks along +z with +y up: up = -y of the OpenCV frame
        "to_world": mi.ScalarTransform4f().look_at(
            origin=origin.tolist(), target=(origin + [0, 0, 1]).tolist(), up=[0, -1, 0]
        ),
        "film": {"type": "hdrfilm", "width": 64, "height": 48, "rfilter": {"type": "box"}},
        "sampler": {"type": "independent", "sample_count": 64},
    }
    scene = mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "direct"},
            "sensor": sensor,
            "ball": {
                "type": "sphere",
                "center": point.tolist(),
                "radius": 0.06,
                "bsdf": {"type": "diffuse"},
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [50, 50, 50]}},
            },
        }
    )
    image = np.array(mi.render(scene))[..., 0]
    ys, xs = np.mgrid[0:48, 0:64]
    weights = image / image.sum()
    centroid = np.array([(weights * xs).sum(), (weights * ys).sum()])
    expected, _ = cam.project(point[None], v, h)
    np.testing.assert_allclose(centroid, expected[0], atol=0.1)  # sphere centroid bias is ~0.03 px
    # and the view is really shifted: without the offset the point would land elsewhere
    assert abs(ox) > 0.01 or abs(oy) > 0.01 or (v, h) == (1, 1)


@pytest.mark.parametrize("v,h", [(0, 2), (2, 0)])
def test_blender_shift_matches_a_cycles_render(tmp_path, v, h):
    """An emitting square rendered by Cycles with the model's shift_x/shift_y lands where K says."""
    bpy = pytest.importorskip("bpy")
    import cv2
    import mathutils

    from lfsynth.core.camera import BLENDER_FROM_OPENCV

    cam = CameraGrid(
        grid=(3, 3),
        resolution=(48, 64),
        baseline_m=(0.05, 0.05),
        focal_length_mm=30,
        sensor_size_mm=36,
        focus_distance_m=1.0,
    )
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 64
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = (
        64,
        48,
        100,
    )
    scene.render.filter_size = 0.01
    scene.render.dither_intensity = (
        0.0  # dither noise on the black background would bias the centroid
    )
    data = bpy.data.cameras.new("camera")
    data.lens, data.sensor_width, data.sensor_fit = 30, 36, "AUTO"
    data.shift_x, data.shift_y = cam.blender_shift(v, h)
    camera = bpy.data.objects.new("camera", data)
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.matrix_world = mathutils.Matrix(
        (cam.world_from_camera(v, h) @ BLENDER_FROM_OPENCV).tolist()
    )
    point = [0.08, 0.05, 1.2]  # world = the centre camera's OpenCV frame
    bpy.ops.mesh.primitive_plane_add(size=0.1, location=point)
    material = bpy.data.materials.new("emit")
    nodes = material.node_tree.nodes
    nodes.clear()
    emission = nodes.new("ShaderNodeEmission")
    output = nodes.new("ShaderNodeOutputMaterial")
    material.node_tree.links.new(emission.outputs[0], output.inputs[0])
    bpy.context.active_object.data.materials.append(material)
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(tmp_path / "render.png")
    bpy.ops.render.render(write_still=True)
    image = cv2.imread(str(tmp_path / "render.png"), cv2.IMREAD_UNCHANGED)[..., 0].astype(float)
    ys, xs = np.mgrid[0:48, 0:64]
    weights = image / image.sum()
    centroid = np.array([(weights * xs).sum(), (weights * ys).sum()])
    expected, _ = cam.project(np.array([point]), v, h)
    np.testing.assert_allclose(centroid, expected[0], atol=0.1)  # 8-bit edge pixels: ~0.05 px
