"""Names and paths that come from inputs (lfsynth.core.paths): a scene name never becomes a path
outside the report or the submission, a link never leads out of the folder the user named, a
manifest names only files inside its dataset."""

from __future__ import annotations

import json
import os
import re
import shutil

import h5py
import pytest

from lfsynth.cli.main import main
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.core.paths import check_links, inside, plain_name
from lfsynth.interop import export_lightfield


@pytest.fixture
def hci(tmp_path, plates_h5):
    """An HCI 2016 folder of the analytic plates (scene ``plates``)."""
    with LightField(plates_h5) as lf:
        export_lightfield(lf, "hci2016", tmp_path / "hci")
    return tmp_path / "hci"


def _with_scene(hci, scene: str):
    cfg = hci / "parameters.cfg"
    cfg.write_text(re.sub(r"(?m)^scene = .*$", lambda _: f"scene = {scene}", cfg.read_text()))
    return hci


def _fails(capsys, argv) -> str:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("lfsynth: error: "), (code, err)
    return err[0]


@pytest.mark.parametrize("scene", ["../../escaped", "ABSOLUTE", "..", ".hidden", "a\\b", "x" * 300])
def test_a_scene_name_is_never_a_path_of_the_report(tmp_path, hci, capsys, scene):
    scene = str(tmp_path / "abs") if scene == "ABSOLUTE" else scene
    _with_scene(hci, scene)
    line = _fails(capsys, ["evaluate", hci, "--method", "st", "-o", tmp_path / "r"])
    assert "scene name" in line and str(hci) in line
    written = {p.name for p in tmp_path.rglob("*.png")} - {p.name for p in hci.rglob("*.png")}
    assert not written and not os.path.exists(tmp_path / "r")


def test_a_scene_attribute_is_never_a_path_either(tmp_path, plates_h5, capsys):
    with h5py.File(plates_h5, "a") as f:
        f.attrs["scene"] = "../outside"
    line = _fails(capsys, ["evaluate", plates_h5, "--method", "st", "-o", tmp_path / "r"])
    assert "'../outside'" in line and not list(tmp_path.glob("outside*"))


def test_predictions_are_read_only_inside_the_submission(tmp_path, hci, capsys):
    """A scene name that climbs out, a prediction linked from outside, a disp_maps folder
    linked from outside: each refused, naming the file."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy(hci / "gt_disp_lowres.pfm", elsewhere / "plates.pfm")
    linked_file = tmp_path / "s1"
    (linked_file / "disp_maps").mkdir(parents=True)
    os.symlink(elsewhere / "plates.pfm", linked_file / "disp_maps" / "plates.pfm")
    line = _fails(capsys, ["evaluate", hci, "--predictions", linked_file, "-o", tmp_path / "r1"])
    assert "prediction" in line and "outside" in line
    linked_folder = tmp_path / "s2"
    linked_folder.mkdir()
    os.symlink(elsewhere, linked_folder / "disp_maps")
    assert "outside" in _fails(
        capsys, ["evaluate", hci, "--predictions", linked_folder, "-o", tmp_path / "r2"]
    )
    runtime_linked = tmp_path / "s3"
    (runtime_linked / "disp_maps").mkdir(parents=True)
    (runtime_linked / "runtimes").mkdir()
    shutil.copy(hci / "gt_disp_lowres.pfm", runtime_linked / "disp_maps" / "plates.pfm")
    (elsewhere / "plates.txt").write_text("1.5\n")
    os.symlink(elsewhere / "plates.txt", runtime_linked / "runtimes" / "plates.txt")
    assert "runtime file" in _fails(
        capsys, ["evaluate", hci, "--predictions", runtime_linked, "-o", tmp_path / "r3"]
    )
    # the same submission with real files is scored
    os.remove(runtime_linked / "runtimes" / "plates.txt")
    assert (
        main(
            ["evaluate", str(hci), "--predictions", str(runtime_linked), "-o", str(tmp_path / "r4")]
        )
        == 0
    )


@pytest.mark.parametrize("which", ["input_Cam004.png", "parameters.cfg", "gt_disp_lowres.pfm"])
def test_an_hci_folder_with_a_file_linked_out_is_refused(tmp_path, hci, capsys, which):
    target = tmp_path / f"outside_{which}"
    shutil.move(hci / which, target)
    os.symlink(target, hci / which)
    line = _fails(capsys, ["import", hci, "--format", "hci2016", "-o", tmp_path / "x.h5"])
    assert which in line and "outside" in line and not os.path.exists(tmp_path / "x.h5")


def test_links_inside_the_folder_are_followed(tmp_path, hci):
    """A link that stays inside the folder is an ordinary file (archives unpacked with links)."""
    os.rename(hci / "input_Cam004.png", hci / "real_Cam004.png")
    os.symlink("real_Cam004.png", hci / "input_Cam004.png")
    assert main(["import", str(hci), "--format", "hci2016", "-o", str(tmp_path / "x.h5")]) == 0


def test_a_view_folder_and_a_stanford_folder_with_a_link_out_are_refused(
    tmp_path, plates_h5, capsys
):
    with LightField(plates_h5) as lf:
        export_lightfield(lf, "stanford", tmp_path / "st")
    views = sorted((tmp_path / "st").glob("out_*.png"))
    outside = tmp_path / "outside.png"
    shutil.move(views[3], outside)
    os.symlink(os.path.relpath(outside, views[3].parent), views[3])
    assert "outside" in _fails(
        capsys, ["import", tmp_path / "st", "--format", "stanford", "-o", tmp_path / "s.h5"]
    )
    folder = tmp_path / "views"
    folder.mkdir()
    for i, path in enumerate(views):
        if path != views[3]:
            shutil.copy(path, folder / f"{i // 5}_{i % 5}.png")
    os.symlink(outside, folder / f"{3 // 5}_{3 % 5}.png")
    assert "outside" in _fails(
        capsys, ["import", folder, "--format", "folder", "-o", tmp_path / "f.h5"]
    )


def test_a_dataset_manifest_names_only_plain_scenes_and_files_inside(tmp_path, plates_h5, capsys):
    dataset = tmp_path / "ds"
    dataset.mkdir()
    shutil.copy(plates_h5, dataset / "s0.h5")
    for scenes, says in (
        ({"../../escaped": {"status": "done"}}, "scene name"),
        ({"s0": {"status": "done", "file": "/etc/passwd"}}, "outside"),
        ({"s0": {"status": "done", "file": "../s0.h5"}}, "outside"),
        ({"s0": "done"}, "not a JSON object"),
    ):
        (dataset / "manifest.json").write_text(
            json.dumps({"version": 1, "settings": {"seed": 0}, "scenes": scenes})
        )
        assert says in _fails(
            capsys, ["dataset", "export", dataset, "--format", "hci2016", tmp_path / "out"]
        )
        assert not list(tmp_path.glob("escaped*")) and not os.path.exists(tmp_path / "out")


def test_plain_name_and_inside_by_hand(tmp_path):
    assert (
        plain_name("backgammon", "x") == "backgammon"
        and plain_name("my scene (2)", "x") == "my scene (2)"
    )
    for bad in ("", " ", "a/b", "..", ".", ".x", "a\x00b", "a\nb", "/abs", 7, None):
        with pytest.raises(InputError):
            plain_name(bad, "src")
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "a").write_text("x")
    os.symlink("/etc", tmp_path / "f" / "etc")
    assert inside(tmp_path / "f", "a") == os.path.realpath(tmp_path / "f" / "a")
    for bad in ("../f/../x", "/etc/passwd", "etc/passwd"):
        with pytest.raises(InputError, match="outside"):
            inside(tmp_path / "f", bad)
    with pytest.raises(InputError, match="etc"):
        check_links(tmp_path / "f")
