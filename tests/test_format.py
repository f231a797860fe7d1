"""The HDF5 format: round trips, laziness, EPIs, coverage, and the validator catching defects."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest

import lfsynth
from lfsynth import InputError, LightFieldWriter
from lfsynth.core.validate import validate
from lfsynth.simulation.testpattern import default_plates, render_view


def _write_random(path, camera, rng, **kw):
    """A light field of random views with per-view depth GT, a reference label map, layer 1."""
    views, depths, layer1 = {}, {}, {}
    with LightFieldWriter(
        path,
        camera,
        gt=("depth", "normals"),
        reference_gt=("labels",),
        layers=(1,),
        linear_dtype=np.float16,
        label_names={1: "a", 2: "b"},
        scene="random",
        category="test",
        meta={"scene": {"seed": 7}},
        **kw,
    ) as w:
        labels = rng.integers(0, 3, camera.resolution).astype(np.uint16)
        w.write_reference_gt(labels=labels)
        for v, h in w.pending():
            img = rng.integers(0, 256, (*camera.resolution, 3), dtype=np.uint8)
            depth = rng.uniform(1, 5, camera.resolution).astype(np.float32)
            depth[0, :3] = np.nan
            normals = np.zeros((*camera.resolution, 3), np.float32)
            normals[..., 2] = -1
            normals[0, :3] = np.nan
            d1 = (depth + 1).astype(np.float32)
            w.write_view(
                v,
                h,
                img,
                linear=img / 255.0,
                depth=depth,
                normals=normals,
                layers={1: {"depth": d1}},
            )
            views[v, h], depths[v, h], layer1[v, h] = img, depth, d1
    return views, depths, layer1, labels


def test_write_read_round_trip(tmp_path, small_camera):
    rng = np.random.default_rng(0)
    path = tmp_path / "lf.h5"
    views, depths, layer1, labels = _write_random(str(path), small_camera, rng)
    assert validate(path) == []
    with lfsynth.open(path) as lf:
        assert lf.shape == (5, 5, 48, 64, 3)
        assert lf.camera.isclose(small_camera)
        np.testing.assert_array_equal(lf.view(1, 3), views[1, 3])
        np.testing.assert_array_equal(lf.center, views[2, 2])
        np.testing.assert_array_equal(lf.views()[4, 0], views[4, 0])
        np.testing.assert_array_equal(lf.gt("depth", 3, 1), depths[3, 1])
        np.testing.assert_allclose(
            lf.gt("disparity", 3, 1), small_camera.disparity_from_depth(depths[3, 1]), rtol=1e-6
        )
        assert not lf.gt("valid", 3, 1)[0, :3].any() and lf.gt("valid", 3, 1)[1:].all()
        np.testing.assert_array_equal(lf.gt("depth", 0, 4, layer=1), layer1[0, 4])
        assert lf.layers == [0, 1]
        np.testing.assert_array_equal(lf.gt("labels"), labels)
        assert lf.gt_coverage("labels") == "reference" and lf.gt_coverage("depth") == "all"
        with pytest.raises(KeyError, match="only"):
            lf.gt("labels", 0, 0)
        assert lf.label_names == {1: "a", 2: "b"}
        assert lf.material_classes == []
        assert lf.meta("scene") == {"seed": 7}
        assert lf.view_linear(0, 0).dtype == np.float16
        assert json.loads(lf.attrs["versions"])["lfsynth"] == lfsynth.__version__
        np.testing.assert_allclose(lf.file["camera/K"][2, 3], small_camera.K(2, 3))


def test_epis_match_the_views(plates_h5):
    with lfsynth.open(plates_h5) as lf:
        all_views = lf.views()
        np.testing.assert_array_equal(lf.epi_h(10), all_views[2, :, 10])
        np.testing.assert_array_equal(lf.epi_h(47, v=0), all_views[0, :, 47])
        np.testing.assert_array_equal(lf.epi_v(5), all_views[:, 2, :, 5])
        np.testing.assert_array_equal(lf.epi_v(63, h=4), all_views[:, 4, :, 63])
        with pytest.raises(IndexError):
            lf.epi_h(48)
        with pytest.raises(IndexError):
            lf.view(5, 0)


def test_analytic_light_field_obeys_the_disparity_convention(plates_h5, small_camera):
    """Where the GT says disparity d, view (v, h) shows the centre pixel at (y - d(v-cv),
    x - d(h-ch))."""
    with lfsynth.open(plates_h5) as lf:
        d = lf.gt("disparity", 2, 2)
        labels = lf.gt("labels", 2, 2)
        plates = default_plates(small_camera)
        for v, h in [(0, 0), (4, 1), (2, 4)]:
            labels_view = lf.gt("labels", v, h)
            ys, xs = np.mgrid[0:48, 0:64]
            yv = np.round(ys - d * (v - 2)).astype(int)
            xv = np.round(xs - d * (h - 2)).astype(int)
            inside = (yv >= 0) & (yv < 48) & (xv >= 0) & (xv < 64) & ~lf.gt("edges", 2, 2)
            # the same object is seen there (occlusions aside, handled by requiring depth to agree)
            same_depth = np.isclose(
                lf.gt("depth", v, h)[yv.clip(0, 47), xv.clip(0, 63)], lf.gt("depth", 2, 2)
            )
            ok = inside & same_depth
            assert ok.mean() > 0.8
            assert (labels_view[yv[ok], xv[ok]] == labels[ok]).all()
        assert len(plates) == 3


def test_open_is_lazy(tmp_path, small_camera):
    """Opening reads no pixel data: a corrupted view chunk only fails when that view is read."""
    path = tmp_path / "lazy.h5"
    _write_random(str(path), small_camera, np.random.default_rng(1))
    with h5py.File(path, "r") as f:
        info = f["views"].id.get_chunk_info_by_coord((0, 0, 0, 0, 0))
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset)
        fh.write(b"\xff" * min(info.size, 64))
    with lfsynth.open(path) as lf:  # opens fine: nothing read yet
        assert lf.shape[0] == 5
        lf.view(1, 1)  # other chunks unaffected
        with pytest.raises(InputError, match=r"lazy\.h5: corrupt HDF5 file"):
            lf.view(0, 0)


def test_chunks_are_one_view_and_compressed(plates_h5):
    with h5py.File(plates_h5, "r") as f:
        assert f["views"].chunks == (1, 1, 48, 64, 3)
        assert f["views"].compression == "gzip"
        assert f["gt/depth"].chunks == (1, 1, 48, 64)
        assert f["gt/normals"].chunks == (1, 1, 48, 64, 3)


def _tamper(path, fn):
    with h5py.File(path, "r+") as f:
        fn(f)


@pytest.mark.parametrize(
    "defect,message",
    [
        (
            lambda f: f["gt/disparity"].__setitem__((1, 1, 5, 5), 9.0),
            "differs from the conversion of depth",
        ),
        (
            lambda f: (
                f["gt/valid"].__setitem__((0, 0, 0, 0), True)
                or f["gt/depth"].__setitem__((0, 0, 0, 0), np.nan)
                or f["gt/disparity"].__setitem__((0, 0, 0, 0), np.nan)
            ),
            "without finite depth",
        ),
        (lambda f: f["gt/disparity"].__setitem__((0, 0, 0, 0), np.nan), "NaN where depth is not"),
        (lambda f: f["gt/depth"].__setitem__((0, 0, 3, 3), -1.0), "<= 0"),
        (lambda f: f["gt/normals"].__setitem__((0, 0, 3, 3), [0, 0, 3]), "unit length"),
        (lambda f: f["gt/labels"].__setitem__((0, 0, 3, 3), 99), "no name"),
        (lambda f: f["camera"].attrs.__setitem__("focal_length_px", 1.0), "focal_length_px"),
        (lambda f: f["camera/K"].__setitem__((0, 0, 0, 2), 0.0), "/camera/K"),
        (lambda f: f.attrs.__delitem__("scene"), "'scene' missing"),
        (lambda f: f.attrs.__setitem__("complete", False), "incomplete"),
        (lambda f: f["view_complete"].__setitem__((1, 1), False), "24 of 25 views"),
        (lambda f: f["gt/depth"].attrs.__setitem__("coverage", "some"), "coverage"),
        (
            lambda f: (
                (
                    f["gt"].__delitem__("edges"),
                    f["gt"].create_dataset("edges", data=np.zeros((5, 5, 48, 64), np.uint8)),
                )
                and f["gt/edges"].attrs.__setitem__("coverage", "all")
            ),
            "dtype uint8",
        ),
        (lambda f: f["gt"].__delitem__("valid"), "valid missing"),
    ],
)
def test_validate_reports_defects(plates_h5, defect, message):
    assert validate(plates_h5) == []
    _tamper(plates_h5, defect)
    problems = validate(plates_h5)
    assert any(message in p for p in problems), problems


def test_writer_refuses_to_overwrite_and_checks_shapes(plates_h5, small_camera):
    with pytest.raises(InputError, match="already exists"):
        LightFieldWriter(str(plates_h5), small_camera)
    w = LightFieldWriter(str(plates_h5), small_camera, gt=("depth",), overwrite=True)
    with pytest.raises(ValueError, match="expected uint8"):
        w.write_view(0, 0, np.zeros((10, 10, 3), np.uint8), depth=np.ones((48, 64)))
    with pytest.raises(ValueError, match="not given"):
        w.write_view(0, 0, np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(ValueError, match="not written yet"):
        w.finalize()
    w.close()
    # nothing lost: the old file stays until a new one is complete; the new one is only partial
    with lfsynth.open(plates_h5) as lf:
        assert lf.scene == "plates"
    assert os.path.exists(str(plates_h5) + ".partial") and not os.path.exists(
        str(plates_h5) + ".lock"
    )


def test_render_view_is_exact(small_camera):
    out = render_view(small_camera, default_plates(small_camera), 0, 4)
    finite = np.isfinite(out["depth"])
    assert finite.all()  # the background plate is infinite
    assert set(np.unique(out["depth"])) <= {
        np.float32(p.depth_m) for p in default_plates(small_camera)
    }
    assert out["edges"].any() and not out["edges"].all()
