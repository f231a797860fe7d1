"""The lfsynth command: each subcommand end to end, exit codes, help everywhere."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import h5py

from lfsynth.cli.main import main

LFSYNTH = [sys.executable, "-m", "lfsynth.cli.main"]


def run(*argv):
    return subprocess.run([*LFSYNTH, *map(str, argv)], capture_output=True, text=True)


def test_help_everywhere():
    for command in (
        [],
        ["render"],
        ["scenes"],
        ["info"],
        ["validate"],
        ["import"],
        ["export"],
        ["preview"],
        ["demo"],
    ):
        result = run(*command, "--help")
        assert result.returncode == 0 and "usage: lfsynth" in result.stdout


def test_bad_usage_exits_2():
    assert run().returncode == 2
    assert run("frobnicate").returncode == 2
    assert run("export", "x.h5").returncode == 2  # --format missing


def test_info_and_validate(plates_h5, capsys):
    assert main(["info", str(plates_h5)]) == 0
    text = capsys.readouterr().out
    assert "5x5 of 48x64 px (height x width)" in text and "labels" in text
    assert main(["info", "--json", str(plates_h5)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["grid"] == [5, 5] and info["ground_truth"]["depth"] == "all"
    assert main(["validate", str(plates_h5)]) == 0
    with h5py.File(plates_h5, "r+") as f:
        f["gt/disparity"][0, 0, 0, 0] = 50.0
        f["gt/valid"][0, 0, 1, 1] = True
        f["gt/depth"][0, 0, 1, 1] = float("nan")
        f["gt/disparity"][0, 0, 1, 1] = float("nan")
    assert main(["validate", str(plates_h5)]) == 1
    out = capsys.readouterr().out
    assert "2 problem(s)" in out and "conversion of depth" in out and "without finite depth" in out


def test_import_export_preview(backgammon, tmp_path):
    out = tmp_path / "bg.h5"
    result = run("import", backgammon, "-o", out)
    assert result.returncode == 0, result.stderr
    assert run("validate", out).returncode == 0
    png = tmp_path / "bg.png"
    assert run("preview", out, "-o", png).returncode == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
    assert run("export", out, "--format", "hci2013", tmp_path / "lf.h5").returncode == 0
    assert run("import", tmp_path / "lf.h5", "-o", tmp_path / "again.h5").returncode == 0
    assert run("validate", tmp_path / "again.h5").returncode == 0
    again = run("import", backgammon, "-o", out)
    assert again.returncode == 2 and "already exists" in again.stderr
    assert run("import", backgammon, "-o", out, "--overwrite").returncode == 0


def test_preview_with_layers(tmp_path, small_camera):
    import numpy as np

    from lfsynth import LightFieldWriter

    path = tmp_path / "two.h5"
    with LightFieldWriter(str(path), small_camera, gt=("depth", "edges"), layers=(1,)) as w:
        for v, h in w.pending():
            depth = np.full((48, 64), 2.0, np.float32)
            w.write_view(
                v,
                h,
                np.zeros((48, 64, 3), np.uint8),
                depth=depth,
                edges=np.zeros((48, 64), bool),
                layers={1: {"depth": depth + 1}},
            )
    assert (
        main(["preview", str(path), "-o", str(tmp_path / "p.png"), "--row", "3", "--col", "60"])
        == 0
    )
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert main(["preview", str(path), "-o", str(tmp_path / "q.png"), "--row", "480"]) == 2


def test_demo(tmp_path):
    result = run(
        "demo", "-o", tmp_path / "d", "--grid", "3x3", "--resolution", "32x32", "--spp", "2"
    )
    assert result.returncode == 0, result.stderr
    assert "validate: ok" in result.stdout
    files = set(os.listdir(tmp_path / "d"))
    assert {"default.h5", "default.png", "default_hci2016"} <= files
    assert len(os.listdir(tmp_path / "d" / "default_hci2016")) >= 9


def test_core_imports_no_renderer():
    """Backends load lazily: importing lfsynth and its CLI pulls in neither bpy nor mitsuba."""
    code = (
        "import sys, lfsynth, lfsynth.cli.main, lfsynth.interop; "
        "print('bpy' in sys.modules, 'mitsuba' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.stdout.split() == ["False", "False"], result.stderr
