"""The Blender backend: Cycles renders against the ray caster, cross-renderer validation with
Mitsuba, user .blend files, bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers_render import _psnr, opaque_scene, warp_to_centre

import lfsynth
from lfsynth import CameraGrid
from lfsynth.cli.main import main
from lfsynth.core.raycast import RayCaster
from lfsynth.core.validate import validate
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.render.blender import BlenderRenderer
from lfsynth.synthesis.scene import Scene, lights, materials, shapes, textures, transform

FLIP = (180.0, 0.0, 0.0)


def test_z_pass_equals_ray_caster_depth(render_camera):
    scene = opaque_scene(render_camera)
    caster = RayCaster.from_scene(scene)
    renderer = BlenderRenderer(scene, render_camera, spp=1)
    for v, h in [(0, 0), (1, 1), (2, 1)]:
        passes = renderer.render_passes(v, h, 0)
        gt = caster.view(render_camera, v, h)
        use = np.isfinite(gt["depth"]) & ~gt["edges"]
        assert use.mean() > 0.9
        assert (np.abs(passes["depth"][use] - gt["depth"][use]) / gt["depth"][use]).max() < 1e-4
        assert (passes["index"].astype(int)[use] == gt["labels"][use]).all()


@pytest.mark.parametrize("resolution", [(64, 128), (128, 64)])
def test_non_square_views_match_the_ray_caster(render_camera, resolution):
    """Landscape and portrait views: Cycles' Z pass is the ray caster's depth."""
    camera = render_camera.replace(grid=(1, 3), resolution=resolution)
    scene = opaque_scene(camera)
    caster = RayCaster.from_scene(scene)
    renderer = BlenderRenderer(scene, camera, spp=1)
    for v, h in [(0, 0), (0, 2)]:
        passes = renderer.render_passes(v, h, 0)
        assert passes["depth"].shape == resolution
        gt = caster.view(camera, v, h)
        use = np.isfinite(gt["depth"]) & ~gt["edges"]
        assert use.mean() > 0.8
        assert (np.abs(passes["depth"][use] - gt["depth"][use]) / gt["depth"][use]).max() < 1e-4


def test_photo_consistency_of_blender_renders(tmp_path, render_camera):
    path = tmp_path / "lambert.h5"
    render_lightfield(
        opaque_scene(render_camera),
        str(path),
        RenderSettings(backend="blender", spp=256, linear="none"),
    )
    with lfsynth.open(path) as lf:
        centre = lf.center
        for v, h in lf.camera.views():
            if (v, h) != lf.camera.center_view:
                warped, visible = warp_to_centre(lf, v, h)
                assert _psnr(warped[visible], centre[visible]) >= 35.0, (v, h)
        warped, visible = warp_to_centre(lf, 0, 0, sign=-1.0)
        assert _psnr(warped[visible], centre[visible]) < 35.0


def glass_mirror_scene(camera: CameraGrid) -> Scene:
    scene = Scene("glass_mirror", camera=camera)
    scene.add(
        "wall",
        shapes.rectangle(8, 8),
        materials.Diffuse(textures.noise(256, cells=8, seed=1)),
        transform(translate=(0, 0, 3.0), rotate_deg=FLIP),
    )
    scene.add(
        "mirror",
        shapes.rectangle(0.6, 0.6),
        materials.Mirror(0.7, (0.1, 0.1, 0.1)),
        transform(translate=(-0.35, 0, 2.0), rotate_deg=(180, 20, 0)),
    )
    scene.add(
        "pane",
        shapes.rectangle(0.5, 0.5),
        materials.ThinGlass(1.5, (0.9, 0.9, 0.9)),
        transform(translate=(0.35, 0, 1.8), rotate_deg=FLIP),
    )
    scene.add(
        "side",
        shapes.rectangle(8, 8),
        materials.Diffuse((0.6, 0.3, 0.2)),
        transform(translate=(2.0, 0, 1.5), rotate_deg=(0, -90, 0)),
    )
    scene.add_light(lights.ConstantEnvironment((0.6, 0.6, 0.6)))
    return scene


@pytest.mark.parametrize("kind", ["diffuse", "glass_mirror"])
def test_both_backends_agree(tmp_path, render_camera, kind):
    """Same scene, both renderers: identical GT (one ray caster), and per-object mean radiance
    within 1%, the thin glass pane included.

    Justification: at 64 spp over >= 50 pixels the Monte Carlo error of a region mean is well under
    1%; Lambertian surfaces, the base + alpha mirror and the thin sheet (transparent and mirror
    lobes mixed by its total reflectance 2R/(1+R), against Mitsuba's thindielectric) are the same
    model in both renderers."""
    scene = opaque_scene(render_camera) if kind == "diffuse" else glass_mirror_scene(render_camera)
    files = {}
    for backend in ("mitsuba", "blender"):
        files[backend] = str(tmp_path / f"{backend}.h5")
        render_lightfield(
            scene, files[backend], RenderSettings(backend=backend, spp=64, linear="float32")
        )
    with lfsynth.open(files["mitsuba"]) as a, lfsynth.open(files["blender"]) as b:
        for name in ("depth", "normals", "labels", "edges", "material"):
            assert np.array_equal(a.gt_all(name), b.gt_all(name), equal_nan=True)
        assert np.array_equal(
            a.gt_all("depth", layer=1), b.gt_all("depth", layer=1), equal_nan=True
        )
        la, lb = a.file["views_linear"][()], b.file["views_linear"][()]
        labels, edges = a.gt_all("labels"), a.gt_all("edges")
        checked = 0
        for label, name in a.label_names.items():
            region = (labels == label) & ~edges
            if region.sum() < 50:
                continue
            ma, mb = la[region].mean(), lb[region].mean()
            assert abs(ma - mb) / ma < 0.01, (name, ma, mb)
            checked += 1
        assert checked >= 3


def test_mirror_model_in_cycles():
    cam = CameraGrid(
        grid=(1, 1),
        resolution=(16, 16),
        baseline_m=(0.0, 0.0),
        focal_length_mm=50,
        sensor_size_mm=36,
    )
    for alpha, base in ((1.0, 0.0), (0.6, 0.2), (0.3, 0.0)):
        scene = Scene("mirror", camera=cam)
        scene.add(
            "mirror",
            shapes.rectangle(4, 4),
            materials.Mirror(alpha, (base, base, base)),
            transform(translate=(0, 0, 1.0), rotate_deg=(180, 20, 0)),
        )
        scene.add_light(lights.ConstantEnvironment((0.5, 0.5, 0.5)))
        assert BlenderRenderer(scene, cam, spp=64).render_view(0, 0, 0).mean() == pytest.approx(
            (base + alpha) * 0.5, rel=0.02
        )


def test_keyframed_camera_equals_per_view_and_seeds_repeat(render_camera):
    scene = opaque_scene(render_camera)
    per_view = BlenderRenderer(scene, render_camera, spp=4)
    a = per_view.render_view(2, 0, 5)
    assert np.array_equal(a, per_view.render_view(2, 0, 5))
    keyframed = BlenderRenderer(scene, render_camera, spp=4, mode="keyframed")
    assert np.allclose(keyframed.render_view(2, 0, 5), a, atol=1e-6)


MAKE_BLEND = r"""
import bpy, sys
kind, out = sys.argv[-2], sys.argv[-1]
bpy.ops.wm.read_factory_settings(use_empty=True)
s = bpy.context.scene
s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = 40, 32, 100
bpy.ops.mesh.primitive_plane_add(size=8, location=(0, 0, 0))
bpy.context.active_object.name = "floor"
bpy.ops.mesh.primitive_cube_add(size=0.6, location=(-0.5, 0, 0.3))
cube = bpy.context.active_object
cube.name = "cube"
bevel = cube.modifiers.new("bevel", "BEVEL"); bevel.width = 0.05; bevel.segments = 3
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.35, location=(0.5, 0.2, 0.35))
ball = bpy.context.active_object
ball.name = "glass_ball"
glass = bpy.data.materials.new("glass")
p = glass.node_tree.nodes["Principled BSDF"]
p.inputs["Transmission Weight"].default_value = 1.0
p.inputs["Roughness"].default_value = 0.0
ball.data.materials.append(glass)
bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0.1, 0.6, 0.6), rotation=(1.45, 0, 0.3))
mirror = bpy.context.active_object
mirror.name = "mirror"
chrome = bpy.data.materials.new("chrome")
p = chrome.node_tree.nodes["Principled BSDF"]
p.inputs["Metallic"].default_value = 1.0
p.inputs["Roughness"].default_value = 0.0
mirror.data.materials.append(chrome)
sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
sun.data.energy = 3
s.collection.objects.link(sun)
world = bpy.data.worlds.new("w"); s.world = world
if kind == "render_settings":
    # render levels differ from the viewport's; an object hidden in the viewport only; a leaf
    # whose alpha cuts it out; a smooth ball; one mesh with two materials (per-face classes)
    sub = cube.modifiers.new("sub", "SUBSURF"); sub.levels = 0; sub.render_levels = 2
    bpy.ops.mesh.primitive_uv_sphere_add(
        radius=0.25, segments=12, ring_count=6, location=(-0.2, -0.9, 0.6)
    )
    hidden = bpy.context.active_object
    hidden.name = "hidden_ball"
    bpy.ops.object.shade_smooth()
    hidden.hide_viewport = True
    bpy.ops.mesh.primitive_plane_add(size=0.9, location=(0.45, -0.8, 0.5), rotation=(1.5708, 0, 0))
    leaf = bpy.context.active_object
    leaf.name = "leaf"
    cut = bpy.data.materials.new("leaf")
    nodes, links = cut.node_tree.nodes, cut.node_tree.links
    checker = nodes.new("ShaderNodeTexChecker"); checker.inputs["Scale"].default_value = 3.0
    checker.inputs["Color1"].default_value = (1, 1, 1, 1)
    checker.inputs["Color2"].default_value = (0, 0, 0, 1)
    links.new(checker.outputs["Fac"], nodes["Principled BSDF"].inputs["Alpha"])
    leaf.data.materials.append(cut)
    two = bpy.data.materials.new("chrome_half")
    p = two.node_tree.nodes["Principled BSDF"]
    p.inputs["Metallic"].default_value = 1.0
    p.inputs["Roughness"].default_value = 0.0
    cube.data.materials.append(bpy.data.materials.new("paint")); cube.data.materials.append(two)
    for poly in cube.data.polygons:
        poly.material_index = 1 if poly.normal.z > 0.5 else 0
    s.view_layers.new("second")  # two layers enabled: geometry taken (and rendered) once
if kind == "zero_ior":
    glass.node_tree.nodes["Principled BSDF"].inputs["IOR"].default_value = 0.0
if kind != "no_camera":
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    s.collection.objects.link(cam)
    s.camera = cam
    cam.location = (0, -3.5, 1.2); cam.rotation_euler = (1.35, 0, 0)
    if kind == "ortho":
        cam.data.type = "ORTHO"
bpy.ops.wm.save_as_mainfile(filepath=out)
"""


def make_blend(tmp_path: Path, kind: str = "ok") -> Path:
    out = tmp_path / f"{kind}.blend"
    script = tmp_path / "make_blend.py"
    script.write_text(MAKE_BLEND)
    result = subprocess.run(
        [sys.executable, str(script), kind, str(out)], capture_output=True, text=True
    )
    assert result.returncode == 0 and out.is_file(), result.stderr
    return out


def test_user_blend_file_to_light_field(tmp_path, capsys):
    blend = make_blend(tmp_path)
    out = tmp_path / "blend.h5"
    assert main(["render", str(blend), "-o", str(out), "--grid", "3x3", "--spp", "4"]) == 0, (
        capsys.readouterr().err
    )
    assert validate(out) == []
    with lfsynth.open(out) as lf:
        assert lf.camera.resolution == (32, 40) and lf.camera.focal_length_mm == 50
        assert set(lf.label_names.values()) == {"cube", "floor", "glass_ball", "mirror"}
        classes = [lf.material_classes[i] for i in np.unique(lf.gt_all("material"))]
        assert {"glass", "mirror", "diffuse"} <= set(classes)
        assert lf.gt_all("valid", layer=1).any()
        d = lf.gt("disparity")
        assert np.nanmax(d) == pytest.approx(
            1.0, abs=0.02
        )  # default baseline: 1 px at the nearest surface
        cube = next(o for o in lf.meta("scene")["objects"] if o["name"] == "cube")
        assert cube["shape"]["triangles"] > 12  # the bevel modifier was applied
        assert lf.meta("render")["renderer"]["blender"].startswith("5.")


def viewport_triangles(blend: Path, name: str) -> int:
    """Triangles of an object as the viewport evaluates it (what the GT used to take)."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(blend))
    obj = bpy.context.scene.objects[name].evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = obj.to_mesh()
    mesh.calc_loop_triangles()
    count = len(mesh.loop_triangles)
    obj.to_mesh_clear()
    return count


def test_blend_ground_truth_is_what_cycles_renders(tmp_path, capsys):
    """Render levels, viewport-hidden objects, per-face materials, smooth normals and alpha
    cut-outs: the GT follows what Cycles renders, checked against Cycles' own passes."""
    blend = make_blend(tmp_path, "render_settings")
    out = tmp_path / "render_settings.h5"
    assert (
        main(
            [
                "render",
                str(blend),
                "-o",
                str(out),
                "--grid",
                "3x3",
                "--resolution",
                "64x80",
                "--spp",
                "4",
            ]
        )
        == 0
    )
    messages = capsys.readouterr().err
    assert (
        "lfsynth: warning:" in messages and "alpha" in messages and "Z pass disagrees" in messages
    )
    assert "2 view layers are enabled" in messages
    with lfsynth.open(out) as lf:
        names = set(lf.label_names.values())
        assert {"hidden_ball", "leaf", "cube/paint", "cube/chrome_half"} <= names
        objects = {o["name"]: o for o in lf.meta("scene")["objects"]}
        rendered = (
            objects["cube/paint"]["shape"]["triangles"]
            + objects["cube/chrome_half"]["shape"]["triangles"]
        )
        assert rendered > 8 * viewport_triangles(
            blend, "cube"
        )  # subdivision at render level 2, not the viewport's 0
        assert (
            objects["cube/chrome_half"]["material"]["class"] == "mirror"
            and objects["cube/paint"]["material"]["class"] == "diffuse"
        )
        assert objects["floor"]["shape"]["triangles"] == 2  # not once per view layer
        report = lf.meta("render")["z_pass_disagreements"]
        assert report["pixels"] > 0 and report["tolerance"] == 1e-3
        # the cut-out leaf: Cycles sees through its holes, so there the GT is invalid
        cv, ch = lf.camera.center_view
        labels, valid = lf.gt("labels", cv, ch), lf.gt("valid", cv, ch)
        leaf = labels == next(k for k, n in lf.label_names.items() if n == "leaf")
        assert 0.2 < (~valid[leaf]).mean() < 0.8
        # everything else agrees with the Z pass: valid almost everywhere off the leaf
        assert valid[~leaf & np.isfinite(lf.gt("depth", cv, ch))].mean() > 0.98
        # smooth shading kept: the ball's normals vary within its triangles
        ball = labels == next(k for k, n in lf.label_names.items() if n == "hidden_ball")
        normals = lf.gt("normals", cv, ch)[ball]
        assert (
            len(np.unique(np.round(normals, 3), axis=0)) > 0.8 * ball.sum()
        )  # flat: one normal per triangle (60 here)


def test_bad_blend_input(tmp_path, capsys):
    corrupt = tmp_path / "corrupt.blend"
    corrupt.write_bytes(b"BLENDER-v500" + bytes(range(256)) * 4)
    not_blend = tmp_path / "notes.blend"
    not_blend.write_text("hello")
    cases = [
        (str(tmp_path / "missing.blend"), [], "not found"),
        (str(not_blend), [], "no BLENDER header"),
        (str(corrupt), [], "cannot read"),
        (str(make_blend(tmp_path, "no_camera")), [], "no active camera"),
        (str(make_blend(tmp_path, "ortho")), [], "only perspective cameras"),
        (
            str(make_blend(tmp_path, "zero_ior")),
            [],
            "material 'glass' has IOR 0; an index of refraction must be > 0",
        ),
        (str(make_blend(tmp_path)), ["--backend", "mitsuba"], "--backend blender"),
    ]
    for path, extra, problem in cases:
        out = tmp_path / "bad.h5"
        assert main(["render", path, "-o", str(out), *extra]) == 2, path
        lines = [
            line for line in capsys.readouterr().err.splitlines() if line.startswith("lfsynth:")
        ]
        assert len(lines) == 1 and path in lines[0] and problem in lines[0], lines
        assert not out.exists()


def test_denoising_brings_a_noisy_view_closer_to_the_converged_one(render_camera):
    """lfsynth's denoiser on a Cycles pass with Cycles' own albedo and normal guides."""
    from lfsynth.synthesis.render.denoise import denoise

    scene = opaque_scene(render_camera)
    reference = BlenderRenderer(scene, render_camera, spp=256).render_view(1, 1, 1)
    (noisy,) = BlenderRenderer(scene, render_camera, guides=True).render_pass([(1, 1)], 4, 2)
    denoised = denoise(noisy["color"], noisy["albedo"], noisy["normal"])
    assert np.mean((denoised - reference) ** 2) < 0.5 * np.mean((noisy["color"] - reference) ** 2)
