"""Interop round trips: PFM, HCI 2016 (on the real benchmark scene), HCI 2013, Stanford."""

from __future__ import annotations

import configparser

import h5py
import numpy as np
import pytest

import lfsynth
from lfsynth.core.errors import InputError
from lfsynth.core.images import read_image
from lfsynth.core.pfm import read_pfm, write_pfm
from lfsynth.core.validate import validate
from lfsynth.interop import detect_format, export_lightfield, import_lightfield


@pytest.mark.parametrize("shape", [(7, 5), (6, 4, 3)])
@pytest.mark.parametrize("little", [True, False])
def test_pfm_round_trip(tmp_path, shape, little):
    data = np.random.default_rng(0).normal(size=shape).astype(np.float32)
    data.flat[3] = np.nan
    write_pfm(tmp_path / "a.pfm", data, little_endian=little)
    back = read_pfm(tmp_path / "a.pfm")
    np.testing.assert_array_equal(back, data)
    raw = (tmp_path / "a.pfm").read_bytes()
    assert raw.startswith(b"Pf\n" if len(shape) == 2 else b"PF\n")
    assert (b"\n-1\n" in raw) == little


def test_pfm_rows_are_stored_bottom_to_top(tmp_path):
    data = np.arange(6, dtype=np.float32).reshape(3, 2)
    write_pfm(tmp_path / "r.pfm", data)
    samples = np.frombuffer((tmp_path / "r.pfm").read_bytes()[-24:], "<f4")
    np.testing.assert_array_equal(samples[:2], data[2])  # first stored row = bottom image row


def test_backgammon_import_is_exact(backgammon, tmp_path):
    out = tmp_path / "bg.h5"
    assert detect_format(backgammon) == "hci2016"
    import_lightfield(backgammon, out)
    assert validate(out) == []
    parser = configparser.ConfigParser()
    parser.read(backgammon / "parameters.cfg")
    with lfsynth.open(out) as lf:
        cam = lf.camera
        assert cam.grid == (9, 9) and cam.resolution == (512, 512)
        assert cam.focal_length_mm == float(parser["intrinsics"]["focal_length_mm"])
        assert cam.baseline_m[0] * 1000 == pytest.approx(float(parser["extrinsics"]["baseline_mm"]))
        assert cam.focus_distance_m == float(parser["extrinsics"]["focus_distance_m"])
        for index in (0, 40, 44, 80):
            v, h = divmod(index, 9)
            np.testing.assert_array_equal(
                lf.view(v, h), read_image(backgammon / f"input_Cam{index:03d}.png")
            )
        np.testing.assert_array_equal(
            lf.gt("disparity"), read_pfm(backgammon / "gt_disp_lowres.pfm")
        )
        assert lf.reference_view == (4, 4) and lf.gt_coverage("disparity") == "reference"
        assert lf.scene == "backgammon" and lf.category == "stratified"


def test_backgammon_disparity_convention(backgammon, tmp_path):
    """Warping view (4, 5) by the GT onto the centre fits best with x_view = x - d*(h - 4)."""
    out = tmp_path / "bg.h5"
    import_lightfield(backgammon, out)
    with lfsynth.open(out) as lf:
        d = lf.gt("disparity").astype(np.float64)
        centre = lf.center.astype(np.float64).mean(-1)
        right = lf.view(4, 6).astype(np.float64).mean(-1)
        ys, xs = np.mgrid[0:512, 0:512]

        def residual(sign):
            x = np.clip(xs + sign * d * 2, 0, 511)
            x0 = np.floor(x).astype(int)
            x1 = np.minimum(x0 + 1, 511)
            t = x - x0
            warped = right[ys, x0] * (1 - t) + right[ys, x1] * t
            return np.abs(warped - centre)[20:-20, 20:-20].mean()

        assert residual(-1) < 0.5 * residual(+1)  # x - d*(h-ch), not x + d*(h-ch)
        assert residual(-1) < 3.0


def test_backgammon_export_reproduces_cfg_and_pfm(backgammon, tmp_path):
    out = tmp_path / "bg.h5"
    import_lightfield(backgammon, out)
    with lfsynth.open(out) as lf:
        export_lightfield(lf, "hci2016", tmp_path / "bg_hci")
    a, b = configparser.ConfigParser(), configparser.ConfigParser()
    a.read(backgammon / "parameters.cfg")
    b.read(tmp_path / "bg_hci" / "parameters.cfg")
    assert {s: dict(a[s]) for s in a.sections()} == {s: dict(b[s]) for s in b.sections()}
    assert (tmp_path / "bg_hci" / "gt_disp_lowres.pfm").read_bytes() == (
        backgammon / "gt_disp_lowres.pfm"
    ).read_bytes()
    np.testing.assert_array_equal(
        read_image(tmp_path / "bg_hci" / "input_Cam017.png"),
        read_image(backgammon / "input_Cam017.png"),
    )
    # and the exported folder imports to the same light field
    import_lightfield(tmp_path / "bg_hci", tmp_path / "again.h5")
    with lfsynth.open(out) as x, lfsynth.open(tmp_path / "again.h5") as y:
        np.testing.assert_array_equal(x.views(), y.views())
        np.testing.assert_array_equal(x.gt("depth"), y.gt("depth"))


def test_hci2016_all_view_gt_and_masks_round_trip(plates_h5, tmp_path):
    with lfsynth.open(plates_h5) as lf:
        export_lightfield(lf, "hci2016", tmp_path / "folder")
    folder = tmp_path / "folder"
    assert (folder / "gt_disp_lowres_Cam024.pfm").is_file() and (
        folder / "gt_depth_lowres.pfm"
    ).is_file()
    assert (folder / "objectids_highres.png").is_file()
    import_lightfield(folder, tmp_path / "back.h5")
    assert validate(tmp_path / "back.h5") == []
    with lfsynth.open(plates_h5) as a, lfsynth.open(tmp_path / "back.h5") as b:
        assert b.gt_coverage("disparity") == "all"
        np.testing.assert_array_equal(a.views(), b.views())
        np.testing.assert_array_equal(a.gt_all("disparity"), b.gt_all("disparity"))
        np.testing.assert_array_equal(a.gt_all("depth"), b.gt_all("depth"))
        np.testing.assert_array_equal(a.gt("labels"), b.gt("labels"))
        assert b.camera.isclose(a.camera)


def _hci2013_file(path, variant, two_layer, all_views):
    rng = np.random.default_rng(5)
    V, H, Y, X = 5, 7, 24, 32
    with h5py.File(path, "w") as f:
        f.attrs.update(
            {
                "yRes": Y,
                "xRes": X,
                "vRes": V,
                "hRes": H,
                "channels": 3,
                "vSampling": 1.0,
                "hSampling": 1.0,
                "dH": 0.04,
                "dV": 0.04,
            }
        )
        if variant == "fov":
            f.attrs.update({"focalLength": 0.7, "camDistance": 2.5})
        else:
            f.attrs.update({"focalLength": 300.0, "shift": 4.0})
        f["LF"] = rng.integers(0, 256, (V, H, Y, X, 3), dtype=np.uint8)
        shape = (V, H, Y, X) if all_views else (Y, X)
        depth = rng.uniform(1.5, 4.0, shape).astype(np.float32)
        mask = (rng.uniform(size=shape) > 0.1).astype(np.uint8)
        if two_layer:
            f["GT_DEPTH_FOREGROUND"], f["GT_DEPTH_FOREGROUND_MASK"] = depth, mask
            f["GT_DEPTH_BACKGROUND"], f["GT_DEPTH_BACKGROUND_MASK"] = depth + 1, mask
        else:
            f["GT_DEPTH"], f["GT_DEPTH_MASK"] = depth, mask
    return depth, mask


@pytest.mark.parametrize("variant", ["standard", "fov"])
@pytest.mark.parametrize("two_layer,all_views", [(False, True), (True, False), (True, True)])
def test_hci2013_round_trip(tmp_path, variant, two_layer, all_views):
    src = tmp_path / "lf.h5"
    depth, mask = _hci2013_file(src, variant, two_layer, all_views)
    assert detect_format(src) == "hci2013"
    import_lightfield(src, tmp_path / "in.h5")
    assert validate(tmp_path / "in.h5") == []
    with lfsynth.open(tmp_path / "in.h5") as lf:
        cam = lf.camera
        if variant == "standard":
            np.testing.assert_allclose(
                lf.gt("disparity", *lf.reference_view),
                0.04 * 300 / (depth if not all_views else depth[2, 3]) - 4.0,
                rtol=1e-5,
                atol=1e-5,
            )
        assert lf.layers == ([0, 1] if two_layer else [0])
        export_lightfield(lf, "hci2013", tmp_path / "out.h5")
    with h5py.File(src, "r") as a, h5py.File(tmp_path / "out.h5", "r") as b:
        np.testing.assert_array_equal(a["LF"][()], b["LF"][()])
        for name in ["GT_DEPTH_FOREGROUND", "GT_DEPTH_BACKGROUND"] if two_layer else ["GT_DEPTH"]:
            np.testing.assert_array_equal(a[name][()], b[name][()])
            np.testing.assert_array_equal(
                a[name + "_MASK"][()].astype(bool), b[name + "_MASK"][()].astype(bool)
            )
        # camera round trip: the standard-variant attributes describe the same disparities
        back = lfsynth.CameraGrid.from_hci2013({k: float(v) for k, v in b.attrs.items()})
        assert back.isclose(cam)
        assert b.attrs["vSampling"] == 1.0


def test_stanford_round_trip(plates_h5, tmp_path):
    with lfsynth.open(plates_h5) as lf:
        export_lightfield(lf, "stanford", tmp_path / "st")
    names = sorted(p.name for p in (tmp_path / "st").iterdir() if not p.name.startswith("."))
    assert len(names) == 25 and names[0].startswith("out_00_00_")
    assert detect_format(tmp_path / "st") == "stanford"
    with pytest.warns(UserWarning, match="no intrinsics"):
        import_lightfield(
            tmp_path / "st",
            tmp_path / "st.h5",
            focal_length_mm=50.0,
            sensor_size_mm=36.0,
            focus_distance_m=2.0,
        )
    assert validate(tmp_path / "st.h5") == []
    with lfsynth.open(plates_h5) as a, lfsynth.open(tmp_path / "st.h5") as b:
        np.testing.assert_array_equal(a.views(), b.views())
        assert b.camera.grid == (5, 5)
        np.testing.assert_allclose(b.camera.baseline_m, a.camera.baseline_m, rtol=1e-6)
        assert b.camera.isclose(a.camera, rtol=1e-6)
        # re-export keeps the archive's own positions
        export_lightfield(b, "stanford", tmp_path / "st2")
    assert (
        sorted(p.name for p in (tmp_path / "st2").iterdir() if not p.name.startswith(".")) == names
    )


def test_pfm_scale_and_comment_lines_follow_the_netpbm_definition(tmp_path):
    """|scale| is the unit of the samples (Netpbm's PFM page; the HCI toolkit multiplies by
    it): 'Pf', '3 2', '-2.0' over little-endian samples 0..5 reads as 0..10; '#' lines before
    any header line are skipped (as the toolkit's reader does); a header line that is not one
    still fails."""
    samples = np.arange(6, dtype="<f4").reshape(2, 3)
    path = tmp_path / "scaled.pfm"
    path.write_bytes(b"Pf\n# written by a tool\n3 2\n#\n-2.0\n" + samples[::-1].tobytes())
    np.testing.assert_array_equal(read_pfm(path), 2.0 * samples)
    big = tmp_path / "big.pfm"
    big.write_bytes(b"Pf\n3 2\n0.5\n" + samples[::-1].astype(">f4").tobytes())
    np.testing.assert_array_equal(read_pfm(big), 0.5 * samples)
    first = tmp_path / "comment_first.pfm"
    first.write_bytes(b"# a comment first\nPf\n3 2\n-1\n" + samples[::-1].tobytes())
    np.testing.assert_array_equal(read_pfm(first), samples)
    first.write_bytes(b"Pf\nthree two\n-1\n" + samples[::-1].tobytes())
    with pytest.raises(InputError, match="bad PFM header"):
        read_pfm(first)


def test_pfm_agrees_with_opencv_at_unit_scale(tmp_path):
    """OpenCV's PFM codec (a reader and writer lfsynth did not write) and lfsynth's agree on
    each other's files, rows and byte order included."""
    import cv2

    image = np.random.default_rng(0).normal(size=(5, 7)).astype(np.float32)
    write_pfm(tmp_path / "ours.pfm", image)
    np.testing.assert_array_equal(
        cv2.imread(str(tmp_path / "ours.pfm"), cv2.IMREAD_UNCHANGED), image
    )
    assert cv2.imwrite(str(tmp_path / "theirs.pfm"), image)
    np.testing.assert_array_equal(read_pfm(tmp_path / "theirs.pfm"), image)


def test_hci2016_export_of_a_generated_scene_carries_the_keys_the_toolkit_reads(
    plates_h5, tmp_path
):
    """Every key all twelve of the benchmark's own cfg files carry (``[meta] depth_map_scale``,
    which the toolkit reads unconditionally, among them) is in the export of a generated
    scene, and its objectids_highres.png is depth_map_scale times the views' size."""
    from helpers import SHARED

    with lfsynth.open(plates_h5) as lf:
        export_lightfield(lf, "hci2016", tmp_path / "folder")
        resolution = lf.camera.resolution
    ours = configparser.ConfigParser()
    ours.read(tmp_path / "folder" / "parameters.cfg")
    official = sorted((SHARED / "hci" / "parameters_cfg_all").glob("*.cfg"))
    if not official:
        pytest.skip("../shared/data/hci/parameters_cfg_all not present")
    common = None
    for path in official:
        cfg = configparser.ConfigParser()
        cfg.read(path)
        keys = {(section, key) for section in cfg.sections() for key in cfg[section]}
        common = keys if common is None else common & keys
    assert ("meta", "depth_map_scale") in common and len(official) == 12
    assert not common - {(section, key) for section in ours.sections() for key in ours[section]}
    scale = ours.getfloat("meta", "depth_map_scale")
    assert (
        ours.getfloat("meta", "frustum_disp_min")
        <= ours.getfloat("meta", "disp_min")
        < ours.getfloat("meta", "disp_max")
        <= ours.getfloat("meta", "frustum_disp_max")
    )
    ids = read_image(tmp_path / "folder" / "objectids_highres.png")
    assert ids.shape[:2] == (int(scale * resolution[0]), int(scale * resolution[1]))


def test_hci2016_carries_lfsynths_extra_truth_and_reads_it_back(tmp_path):
    """A rendered mirror scene exported to an HCI folder and imported again keeps its layer 1
    (disparity, depth, valid), material classes and edges; the files are lfsynth's own names
    (which the toolkit does not read), and one whose size is wrong, or a material map without
    its class names, is refused in one error naming it."""
    import cv2

    from lfsynth.synthesis.render import RenderSettings, render_lightfield
    from lfsynth.synthesis.scene.scripts import build_scene

    scene = build_scene("mirror_plane")
    camera = scene.camera.replace(grid=(3, 3), resolution=(32, 40))
    h5 = tmp_path / "mirror.h5"
    render_lightfield(scene, str(h5), RenderSettings(spp=1, highres_scale=0), camera)
    folder = tmp_path / "hci"
    with lfsynth.open(h5) as lf:
        export_lightfield(lf, "hci2016", folder)
        original = {
            "layer1": {n: lf.gt(n, layer=1) for n in ("disparity", "depth", "valid")},
            "material": lf.gt("material"),
            "edges": lf.gt("edges"),
            "classes": lf.material_classes,
        }
    assert original["layer1"]["valid"].any() and (original["material"] == 3).any()  # mirror
    names = {p.name for p in folder.iterdir() if p.name.startswith("lfsynth_")}
    assert {"lfsynth_layer1_disp.pfm", "lfsynth_material.png", "lfsynth_edges.png"} <= names
    # a third-party reader sees the layer-1 disparity as written
    disp = cv2.imread(str(folder / "lfsynth_layer1_disp.pfm"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(disp, original["layer1"]["disparity"], equal_nan=True)
    back = tmp_path / "back.h5"
    import_lightfield(folder, back, fmt="hci2016")
    assert validate(back) == []
    with lfsynth.open(back) as lf:
        assert 1 in lf.layers and lf.material_classes == original["classes"]
        for name, data in original["layer1"].items():
            assert np.array_equal(lf.gt(name, layer=1), data, equal_nan=True), name
        assert np.array_equal(lf.gt("material"), original["material"])
        assert np.array_equal(lf.gt("edges"), original["edges"])
    # refusals: a map of the wrong size (from its header), classes missing from the cfg
    cfg = (folder / "parameters.cfg").read_text()
    (folder / "parameters.cfg").write_text(cfg.split("[lfsynth]")[0])
    with pytest.raises(InputError, match="lfsynth_material.png.*material_classes"):
        import_lightfield(folder, tmp_path / "x.h5", fmt="hci2016")
    (folder / "parameters.cfg").write_text(cfg)
    cv2.imwrite(str(folder / "lfsynth_edges.png"), np.zeros((8, 8), np.uint8))
    with pytest.raises(InputError, match="lfsynth_edges.png.*expected"):
        import_lightfield(folder, tmp_path / "y.h5", fmt="hci2016")
    assert not (tmp_path / "x.h5").exists() and not (tmp_path / "y.h5").exists()
