"""The bad-input corpus: each gets one line naming the file and the problem, exit 2, no
traceback."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from lfsynth.cli.main import main
from lfsynth.core.images import write_image
from lfsynth.core.pfm import write_pfm


def _hci_folder(root: Path, n: int = 3, size=(16, 20)) -> Path:
    """A minimal valid HCI 2016 folder of n x n views."""
    folder = root / "scene"
    folder.mkdir()
    (folder / "parameters.cfg").write_text(
        "[intrinsics]\nfocal_length_mm = 50\nimage_resolution_x_px = "
        f"{size[1]}\nimage_resolution_y_px = {size[0]}\nsensor_size_mm = 36\nfstop = 100\n\n"
        f"[extrinsics]\nnum_cams_x = {n}\nnum_cams_y = {n}\nbaseline_mm = "
        "10\nfocus_distance_m = 2\ncenter_cam_x_m = 0\n"
        "center_cam_y_m = 0\ncenter_cam_z_m = 1\ncenter_cam_rx_rad = 0\ncenter_cam_ry_rad "
        "= 0\ncenter_cam_rz_rad = 0\n\n"
        "[meta]\nscene = tiny\ncategory = test\n"
    )
    for i in range(n * n):
        write_image(folder / f"input_Cam{i:03d}.png", np.full((*size, 3), i, np.uint8))
    write_pfm(folder / "gt_disp_lowres.pfm", np.zeros(size, np.float32))
    return folder


def _edit_cfg(folder: Path, old: str, new: str) -> None:
    cfg = folder / "parameters.cfg"
    cfg.write_text(cfg.read_text().replace(old, new))


def corpus(tmp: Path, plates_h5: Path) -> dict[str, tuple[list[str], str, str]]:
    """name -> (argv, path that must be named, words of the problem)."""
    cases = _hdf5_corpus(tmp, plates_h5)
    cases.update(_hci_folder_corpus(tmp))
    cases.update(_other_import_corpus(tmp))
    return cases


def _hdf5_corpus(tmp: Path, plates_h5: Path) -> dict[str, tuple[list[str], str, str]]:
    """Files that are not HDF5, not lfsynth, or lfsynth files broken in one way."""
    cases = {}
    txt = tmp / "notes.h5"
    txt.write_text("hello, not HDF5\n")
    cases["not hdf5"] = (["info", str(txt)], str(txt), "not an HDF5 file")

    truncated = tmp / "truncated.h5"
    truncated.write_bytes(plates_h5.read_bytes()[: plates_h5.stat().st_size // 2])
    cases["truncated hdf5"] = (["info", str(truncated)], str(truncated), "truncated")

    foreign = tmp / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.zeros(3)
    cases["hdf5 not lfsynth"] = (["info", str(foreign)], str(foreign), "not an lfsynth light field")

    shapes = tmp / "shapes.h5"
    shutil.copy(plates_h5, shapes)
    with h5py.File(shapes, "r+") as f:
        del f["views"]
        f["views"] = np.zeros((5, 4, 48, 64, 3), np.uint8)
    cases["wrong view shape"] = (
        ["preview", str(shapes), "-o", str(tmp / "p.png")],
        str(shapes),
        "expected (5, 5, 48, 64, 'C')",
    )

    dtype = tmp / "dtype.h5"
    shutil.copy(plates_h5, dtype)
    with h5py.File(dtype, "r+") as f:
        del f["views"]
        f["views"] = np.zeros((5, 5, 48, 64, 3), np.float32)
    cases["wrong view dtype"] = (
        ["export", str(dtype), "--format", "hci2016", str(tmp / "x")],
        str(dtype),
        "expected uint8",
    )

    attrs = tmp / "attrs.h5"
    shutil.copy(plates_h5, attrs)
    with h5py.File(attrs, "r+") as f:
        del f["camera"].attrs["baseline_m"]
    cases["missing attribute"] = (["info", str(attrs)], str(attrs), "baseline_m")

    partial = tmp / "partial.h5"
    shutil.copy(plates_h5, partial)
    with h5py.File(partial, "r+") as f:
        f.attrs["complete"] = False
    cases["incomplete file"] = (["info", str(partial)], str(partial), "incomplete")

    cases["missing file"] = (["info", str(tmp / "nope.h5")], str(tmp / "nope.h5"), "no such file")

    return cases


def _hci_folder_corpus(tmp: Path) -> dict[str, tuple[list[str], str, str]]:
    """HCI 2016 folders with a bad PFM, cfg or views."""
    cases = {}
    (tmp / "pfm1").mkdir()
    f1 = _hci_folder(tmp / "pfm1")
    write_pfm(f1 / "gt_disp_lowres.pfm", np.zeros((8, 8), np.float32))
    cases["pfm wrong size"] = (
        ["import", str(f1), "-o", str(tmp / "o1.h5")],
        str(f1 / "gt_disp_lowres.pfm"),
        "expected 16x20 px (height x width)",
    )

    (tmp / "pfm2").mkdir()
    f2 = _hci_folder(tmp / "pfm2")
    (f2 / "gt_disp_lowres.pfm").write_bytes(b"P5\n20 16\n255\n" + bytes(320))
    cases["pfm bad header"] = (
        ["import", str(f2), "-o", str(tmp / "o2.h5")],
        str(f2 / "gt_disp_lowres.pfm"),
        "not a PFM file",
    )

    (tmp / "pfm3").mkdir()
    f3 = _hci_folder(tmp / "pfm3")
    data = (f3 / "gt_disp_lowres.pfm").read_bytes()
    (f3 / "gt_disp_lowres.pfm").write_bytes(data[:-10])
    cases["pfm truncated data"] = (
        ["import", str(f3), "-o", str(tmp / "o3.h5")],
        str(f3 / "gt_disp_lowres.pfm"),
        "expected 1280",
    )

    cases.update(_hci_cfg_and_view_corpus(tmp))
    return cases


def _hci_cfg_and_view_corpus(tmp: Path) -> dict[str, tuple[list[str], str, str]]:
    """HCI 2016 folders with a bad parameters.cfg, a missing, wrongly sized or corrupt view."""
    cases = {}
    (tmp / "cfg1").mkdir()
    f4 = _hci_folder(tmp / "cfg1")
    _edit_cfg(f4, "baseline_mm = 10\n", "")
    cases["cfg missing key"] = (
        ["import", str(f4), "-o", str(tmp / "o4.h5")],
        str(f4 / "parameters.cfg"),
        "'baseline_mm' missing",
    )

    (tmp / "cfg2").mkdir()
    f5 = _hci_folder(tmp / "cfg2")
    _edit_cfg(f5, "focal_length_mm = 50", "focal_length_mm = fifty")
    cases["cfg non-numeric"] = (
        ["import", str(f5), "-o", str(tmp / "o5.h5")],
        str(f5 / "parameters.cfg"),
        "not a number",
    )

    (tmp / "cfg3").mkdir()
    f6 = _hci_folder(tmp / "cfg3")
    _edit_cfg(f6, "[intrinsics]", "intrinsics")
    cases["cfg syntax"] = (
        ["import", str(f6), "-o", str(tmp / "o6.h5")],
        str(f6 / "parameters.cfg"),
        "not a valid cfg",
    )

    (tmp / "views1").mkdir()
    f7 = _hci_folder(tmp / "views1")
    (f7 / "input_Cam004.png").unlink()
    cases["missing views"] = (
        ["import", str(f7), "-o", str(tmp / "o7.h5")],
        str(f7),
        "1 of 9 views missing, e.g. input_Cam004.png",
    )

    (tmp / "views2").mkdir()
    f8 = _hci_folder(tmp / "views2")
    write_image(f8 / "input_Cam005.png", np.zeros((16, 24, 3), np.uint8))
    cases["mixed image sizes"] = (
        ["import", str(f8), "-o", str(tmp / "o8.h5")],
        str(f8 / "input_Cam005.png"),
        "expected 16x20 px (height x width)",
    )

    (tmp / "views3").mkdir()
    f9 = _hci_folder(tmp / "views3")
    (f9 / "input_Cam002.png").write_bytes(b"not a png")
    cases["corrupt image"] = (
        ["import", str(f9), "-o", str(tmp / "o9.h5")],
        str(f9 / "input_Cam002.png"),
        "not a readable image",
    )

    return cases


def _other_import_corpus(tmp: Path) -> dict[str, tuple[list[str], str, str]]:
    """A Stanford folder missing a view, a folder of no known format, a bad HCI 2013 file."""
    cases = {}
    st = tmp / "stanford"
    st.mkdir()
    for r in range(2):
        for c in range(3):
            if (r, c) != (1, 2):
                write_image(
                    st / f"out_{r:02d}_{c:02d}_{r * 10.0:.6f}_{c * 10.0:.6f}_.png",
                    np.zeros((8, 8, 3), np.uint8),
                )
    cases["stanford missing view"] = (
        ["import", str(st), "-o", str(tmp / "o10.h5")],
        str(st),
        "1 of 6 views",
    )

    empty = tmp / "empty"
    empty.mkdir()
    cases["unknown folder"] = (
        ["import", str(empty), "-o", str(tmp / "o11.h5")],
        str(empty),
        "neither an HCI 2016 scene",
    )

    h13 = tmp / "lf2013.h5"
    with h5py.File(h13, "w") as f:
        f.attrs.update(
            {"yRes": 8, "xRes": 8, "vRes": 2, "hRes": 2, "focalLength": 100.0, "dH": 0.1}
        )
        f["LF"] = np.zeros((2, 3, 8, 8, 3), np.uint8)
    cases["hci2013 wrong LF shape"] = (
        ["import", str(h13), "-o", str(tmp / "o12.h5")],
        str(h13),
        "expected (2, 2, 8, 8, 'C')",
    )
    return cases


def test_corpus_is_large_enough(tmp_path, plates_h5):
    assert len(corpus(tmp_path, plates_h5)) >= 10


@pytest.mark.parametrize(
    "name",
    [
        "not hdf5",
        "truncated hdf5",
        "hdf5 not lfsynth",
        "wrong view shape",
        "wrong view dtype",
        "missing attribute",
        "incomplete file",
        "missing file",
        "pfm wrong size",
        "pfm bad header",
        "pfm truncated data",
        "cfg missing key",
        "cfg non-numeric",
        "cfg syntax",
        "missing views",
        "mixed image sizes",
        "corrupt image",
        "stanford missing view",
        "unknown folder",
        "hci2013 wrong LF shape",
    ],
)
def test_bad_input(tmp_path, plates_h5, capsys, name):
    argv, path, problem = corpus(tmp_path, plates_h5)[name]
    code = main(argv)
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if not line.startswith("lfsynth: warning:")]
    assert code == 2, captured
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"lfsynth: error: {path}: "), lines[0]
    assert problem in lines[0], lines[0]
    assert "Traceback" not in captured.err
    # nothing that looks complete was left behind
    if "-o" in argv:
        assert not Path(argv[argv.index("-o") + 1]).exists()


def test_validate_on_unreadable_file_is_bad_input(tmp_path, capsys):
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"\x00" * 100)
    assert main(["validate", str(bad)]) == 2
    assert "not an HDF5 file" in capsys.readouterr().err
