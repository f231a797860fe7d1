"""The scene model: tessellated shapes (geometry), materials, textures, labels, scene scripts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lfsynth.core.errors import InputError
from lfsynth.synthesis.scene import (
    Scene,
    TriMesh,
    load_mesh,
    look_at,
    materials,
    shapes,
    textures,
    transform,
)
from lfsynth.synthesis.scene.scripts import build_scene, convert, list_scenes


def volume(mesh: TriMesh) -> float:
    """Signed volume of a closed mesh (divergence theorem): positive when faces wind outward."""
    a, b, c = (mesh.vertices[mesh.faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def outward(mesh: TriMesh, centre=(0.0, 0.0, 0.0)) -> bool:
    centroids = mesh.vertices[mesh.faces].mean(axis=1) - np.asarray(centre)
    return bool(np.all(np.einsum("ij,ij->i", mesh.face_normals, centroids) > 0))


def test_rectangle_is_a_plane_facing_plus_z():
    mesh = shapes.rectangle(2.0, 3.0, (4, 6)).mesh
    assert np.allclose(mesh.vertices[:, 2], 0)
    assert np.allclose(mesh.face_normals, [0, 0, 1])
    assert np.allclose(mesh.bounds()[0], [-1, -1.5, 0]) and np.allclose(
        mesh.bounds()[1], [1, 1.5, 0]
    )
    area = (
        0.5
        * np.linalg.norm(
            np.cross(
                *(mesh.vertices[mesh.faces[:, i]] - mesh.vertices[mesh.faces[:, 0]] for i in (1, 2))
            ),
            axis=1,
        ).sum()
    )
    assert math.isclose(area, 6.0)
    assert mesh.uvs.min() == 0 and mesh.uvs.max() == 1


@pytest.mark.parametrize("segments", [1, 3])
def test_box_is_closed_with_outward_faces(segments):
    mesh = shapes.box((1.0, 2.0, 0.5), segments).mesh
    assert math.isclose(volume(mesh), 1.0, rel_tol=1e-12)
    assert outward(mesh)


def test_sphere_and_cylinder_volumes_converge():
    for n in (16, 64):
        mesh = shapes.sphere(0.5, (n, 2 * n)).mesh
        assert np.allclose(np.linalg.norm(mesh.vertices, axis=1), 0.5)
        assert outward(mesh)
        assert volume(mesh) < 4 / 3 * math.pi * 0.125  # inscribed polyhedron
    assert math.isclose(volume(mesh), 4 / 3 * math.pi * 0.125, rel_tol=2e-3)
    cyl = shapes.cylinder(0.3, 1.2, 128).mesh
    assert math.isclose(volume(cyl), math.pi * 0.09 * 1.2, rel_tol=1e-3)
    assert outward(cyl)


def test_heightfield_heights_and_normals():
    y, x = np.mgrid[0:11, 0:21]
    z = 0.1 * x / 20.0  # a ramp rising 0.1 m over 2 m along x
    mesh = shapes.heightfield(z, width=2.0, height=1.0).mesh
    assert np.allclose(mesh.vertices[:, 2], z.ravel())
    expected = np.array([-0.05, 0.0, 1.0]) / math.hypot(0.05, 1.0)
    assert np.allclose(mesh.normals, expected) and np.allclose(mesh.face_normals, expected)
    relief = shapes.relief(1.0, 1.0, amplitude=0.02, segments=32, seed=3).mesh
    assert np.abs(relief.vertices[:, 2]).max() == pytest.approx(0.02, rel=1e-6)


def test_transform_places_and_mirroring_keeps_outward_winding():
    box = shapes.box((1.0, 1.0, 1.0)).mesh
    moved = box.transformed(transform(translate=(1, 2, 3), rotate_deg=(10, 20, 30), scale=2.0))
    assert math.isclose(volume(moved), 8.0, rel_tol=1e-9)
    assert outward(moved, (1, 2, 3))
    mirrored = box.transformed(np.diag([-1.0, 1.0, 1.0, 1.0]))
    assert volume(mirrored) > 0 and outward(mirrored)
    sphere = shapes.sphere(1.0, (8, 16)).mesh.transformed(transform(scale=(2.0, 1.0, 1.0)))
    assert np.allclose(np.linalg.norm(sphere.normals, axis=1), 1.0)


def test_look_at_builds_an_opencv_camera():
    pose = look_at((0, -3, 1), (0, 0, 1))
    assert np.allclose(pose[:3, 2], [0, 1, 0])  # looks along +y
    assert np.allclose(pose[:3, 1], [0, 0, -1])  # image down = world down
    assert np.allclose(pose[:3, 0], [1, 0, 0])
    assert np.isclose(np.linalg.det(pose[:3, :3]), 1.0)


def test_mesh_file_round_trip_and_errors(tmp_path):
    import open3d as o3d

    box = shapes.box((1.0, 0.5, 0.25)).mesh
    o3d_mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(box.vertices), o3d.utility.Vector3iVector(box.faces)
    )
    path = tmp_path / "box.ply"
    o3d.io.write_triangle_mesh(str(path), o3d_mesh)
    loaded = load_mesh(path)
    assert np.allclose(loaded.vertices, box.vertices) and np.array_equal(loaded.faces, box.faces)
    assert shapes.mesh_file(path).describe()["triangles"] == 12
    with pytest.raises(InputError, match="mesh file not found"):
        load_mesh(tmp_path / "missing.ply")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(InputError, match=".ply or .obj"):
        load_mesh(tmp_path / "notes.txt")
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(InputError, match="no triangles"):
        load_mesh(tmp_path / "empty.obj")


def test_textures_are_seeded_and_in_range():
    a, b, c = textures.noise(64, seed=1), textures.noise(64, seed=1), textures.noise(64, seed=2)
    assert np.array_equal(a.data, b.data) and not np.array_equal(a.data, c.data)
    for tex in (
        a,
        textures.checker(64, 4),
        textures.stripes(64, 4, 30),
        textures.dots(64, 20, seed=1),
        textures.print_like(128, seed=1),
    ):
        assert tex.data.dtype == np.float32 and tex.data.shape[2] == 3
        assert 0 <= tex.data.min() and tex.data.max() <= 1
        assert tex.data.std() > 0.01  # has contrast
    assert np.array_equal(
        textures.checker(4, 2, ((0, 0, 0), (1, 1, 1))).data[..., 0],
        [[0, 0, 1, 1], [0, 0, 1, 1], [1, 1, 0, 0], [1, 1, 0, 0]],
    )


def test_texture_from_image_decodes_srgb(tmp_path):
    from lfsynth.core.images import write_image

    write_image(tmp_path / "t.png", np.full((4, 5, 3), 188, np.uint8))
    tex = textures.image_file(tmp_path / "t.png")
    assert tex.data.shape == (4, 5, 3) and np.allclose(tex.data, 0.5, atol=0.003)
    with pytest.raises(InputError, match="not found"):
        textures.image_file(tmp_path / "missing.png")


def test_material_validation():
    assert materials.Mirror(alpha=0.7, base=(0.3, 0.1, 0.0)).material_class == "mirror"
    with pytest.raises(ValueError, match="max\\(base\\) \\+ alpha"):
        materials.Mirror(alpha=0.8, base=(0.3, 0.3, 0.3))
    with pytest.raises(ValueError, match="roughness"):
        materials.Glossy(roughness=-0.1)
    for bad in (0.0, -1.5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="ior must be a finite number > 0"):
            materials.Glass(ior=bad)
    assert materials.Glass(ior=0.75).ior == 0.75  # relative to the air around it: a bubble
    with pytest.raises(ValueError, match="ior must be >= 1"):
        materials.ThinGlass(ior=0.5)
    with pytest.raises(ValueError, match="RGB"):
        materials.Diffuse((1.5, 0, 0))
    with pytest.raises(ValueError, match="unknown parameter.*colour.*known: color"):
        materials.make_material("diffuse", colour=(1, 0, 0))
    with pytest.raises(ValueError, match="unknown material"):
        materials.make_material("velvet")
    assert {
        cls().material_class
        for cls in (materials.Diffuse, materials.Glass, materials.ThinGlass, materials.Emitter)
    } == {"diffuse", "glass", "emitter"}


def test_labels_are_stable_and_unique():
    scene = Scene("s")
    a = scene.add("a", shapes.rectangle(), materials.Diffuse())
    b = scene.add("b", shapes.rectangle(), materials.Diffuse(), label=7)
    c = scene.add("c", shapes.rectangle(), materials.Diffuse())
    assert (a.label, b.label, c.label) == (1, 7, 8)
    assert scene.label_names == {1: "a", 7: "b", 8: "c"}
    with pytest.raises(ValueError, match="used twice"):
        scene.add("a", shapes.rectangle(), materials.Diffuse())
    with pytest.raises(ValueError, match="label 7"):
        scene.add("d", shapes.rectangle(), materials.Diffuse(), label=7)
    assert build_scene("default").label_names == build_scene("default").label_names


def test_scene_scripts_and_overrides(tmp_path):
    assert "default" in list_scenes()
    scene = build_scene("default", {"mirror_alpha": "0.5", "seed": "3"})
    assert scene.object("mirror").material.alpha == 0.5 and scene.params["seed"] == 3
    assert scene.describe()["objects"][0]["name"] == "floor"
    with pytest.raises(InputError, match="unknown parameter 'nope'"):
        build_scene("default", {"nope": "1"})
    with pytest.raises(InputError, match="mirror_alpha='x'"):
        build_scene("default", {"mirror_alpha": "x"})
    with pytest.raises(InputError, match="unknown scene; available: .*default"):
        build_scene("no_such_scene")
    assert (
        convert("true", False) is True
        and convert("(1, 2)", (0, 0)) == (1, 2)
        and convert("2", 1.0) == 2.0
    )
    script = tmp_path / "mine.py"
    script.write_text(
        "from lfsynth.synthesis.scene import Scene, shapes, materials\n"
        "def build(size: float = 1.0):\n"
        "    s = Scene('mine')\n"
        "    s.add('plane', shapes.rectangle(size, size), materials.Diffuse())\n"
        "    return s\n"
    )
    assert build_scene(str(script), {"size": "2"}).object("plane").mesh.bounds()[1][0] == 1.0
