"""``lfsynth render`` and ``lfsynth scenes``: a real render, and bad input (one line, exit 2, no
file)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import lfsynth
from lfsynth.cli.main import main
from lfsynth.core.validate import validate

TINY = ["--grid", "2x3", "--resolution", "16x20", "--spp", "2"]


def test_render_default_scene_from_the_cli(tmp_path, capsys):
    out = tmp_path / "d.h5"
    code = main(
        [
            "render",
            "default",
            "-o",
            str(out),
            *TINY,
            "--baseline-mm",
            "15",
            "--focus-m",
            "2.5",
            "--seed",
            "3",
            "--set",
            "mirror_alpha=0.5",
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert validate(out) == []
    with lfsynth.open(out) as lf:
        assert lf.camera.grid == (2, 3) and lf.camera.resolution == (16, 20)
        assert lf.camera.baseline_m == (0.015, 0.015) and lf.camera.focus_distance_m == 2.5
        assert lf.meta("scene")["params"]["mirror_alpha"] == 0.5
        assert lf.meta("render")["settings"]["seed"] == 3
        assert lf.layers == [0, 1]
    assert main(["render", "default", "-o", str(out), *TINY]) == 2  # exists
    assert main(["render", "default", "-o", str(out), *TINY, "--overwrite", "--mode", "batch"]) == 0


def test_scenes_list_and_show(capsys):
    assert main(["scenes", "list"]) == 0
    assert "default" in capsys.readouterr().out
    assert main(["scenes", "show", "default"]) == 0
    text = capsys.readouterr().out
    assert "--set mirror_alpha=0.85" in text and "mirror" in text and "ThinGlass" in text


def _script(tmp_path: Path, name: str, body: str) -> str:
    path = tmp_path / f"{name}.py"
    path.write_text(
        "from lfsynth.synthesis.scene import Scene, shapes, materials\n\n\ndef build():\n    s = "
        "Scene('x')\n" + body + "    return s\n"
    )
    return str(path)


def cases(tmp_path: Path) -> dict[str, tuple[list[str], str, str]]:
    """name -> (render arguments after the output, what the line must name, words of the
    problem)."""
    raising = _script(tmp_path, "raising", "    raise RuntimeError('the table has no legs')\n")
    no_mesh = _script(
        tmp_path,
        "no_mesh",
        f"    s.add('m', shapes.mesh_file({str(tmp_path / 'missing.ply')!r}), "
        "materials.Diffuse())\n",
    )
    bad_param = _script(
        tmp_path,
        "bad_param",
        "    s.add('p', shapes.rectangle(), materials.Diffuse(colour=(1, 0, 0)))\n",
    )
    empty = _script(tmp_path, "empty", "")
    open_glass = _script(
        tmp_path,
        "open_glass",
        "    s.add('bowl', shapes.spherical_cap(0.5, 60.0), materials.Glass(1.5))\n",
    )
    bad_ior = _script(
        tmp_path, "bad_ior", "    s.add('ball', shapes.sphere(0.5), materials.Glass(-1.5))\n"
    )
    zero_ior = _script(
        tmp_path, "zero_ior", "    s.add('ball', shapes.sphere(0.5), materials.Glass(0.0))\n"
    )
    syntax = tmp_path / "syntax.py"
    syntax.write_text("def build(:\n")
    return {
        "script raises": ([raising], raising, "build() raised RuntimeError: the table has no legs"),
        "missing mesh file": ([no_mesh], str(tmp_path / "missing.ply"), "mesh file not found"),
        "unknown material parameter": (
            [bad_param],
            bad_param,
            "unexpected keyword argument 'colour'",
        ),
        "scene without objects": ([empty], empty, "without objects"),
        "thick glass on an open mesh": (
            [open_glass],
            open_glass,
            "thick Glass needs a closed mesh",
        ),
        "negative ior": ([bad_ior], bad_ior, "ior must be a finite number > 0, got -1.5"),
        "zero ior": ([zero_ior], zero_ior, "ior must be a finite number > 0, got 0.0"),
        "syntax error": ([str(syntax)], str(syntax), "failed to load: SyntaxError"),
        **_option_cases(tmp_path),
    }


def _option_cases(tmp_path: Path) -> dict[str, tuple[list[str], str, str]]:
    """Unknown scenes and scripts, bad camera, sampling, environment and parameter options."""
    return {
        "unknown scene": (["no_such_scene"], "no_such_scene", "unknown scene; available: default"),
        "missing script": (
            [str(tmp_path / "gone.py")],
            str(tmp_path / "gone.py"),
            "scene script not found",
        ),
        "0x0 grid": (["default", "--grid", "0x0"], "--grid", "both sizes must be >= 1"),
        "bad grid text": (["default", "--grid", "nine"], "--grid", "expected AxB"),
        "negative baseline": (
            ["default", "--baseline-mm", "-5"],
            "--baseline-mm",
            "positive number",
        ),
        "focus behind the camera": (
            ["default", "--focus-m", "-2"],
            "--focus-m",
            "in front of the camera",
        ),
        "zero spp": (["default", "--spp", "0"], "--spp", ">= 1"),
        "zero noise target": (
            ["default", "--noise-target", "0"],
            "--noise-target",
            "positive number of 8-bit DN",
        ),
        "negative noise target": (
            ["default", "--noise-target", "-1"],
            "--noise-target",
            "positive number of 8-bit DN",
        ),
        "nan noise target": (
            ["default", "--noise-target", "nan"],
            "--noise-target",
            "positive number of 8-bit DN",
        ),
        "max spp below the start": (
            ["default", "--noise-target", "1", "--spp", "64", "--max-spp", "32"],
            "--max-spp",
            "below the first round's 64 spp",
        ),
        "one-sample noise target": (
            ["default", "--noise-target", "1", "--spp", "1"],
            "--spp",
            "at least 2 samples",
        ),
        "quality with a sample count": (
            ["default", "--quality", "benchmark", "--spp", "32"],
            "--quality",
            "benchmark quality sets the samples, the noise target and the denoiser itself; drop "
            "--spp",
        ),
        "quality with a noise target and a denoiser": (
            ["default", "--quality", "draft", "--noise-target", "2", "--denoise"],
            "--quality",
            "drop --noise-target and --denoise or the quality",
        ),
        "benchmark quality in batch mode": (
            ["default", "--quality", "benchmark", "--mode", "batch"],
            "--quality",
            "benchmark quality renders view by view",
        ),
        "unknown environment": (
            ["default", "--environment", "mars"],
            "--environment",
            "'mars': no such environment; known: city",
        ),
        "bad environment rotation": (
            ["default", "--environment", "forest:left"],
            "--environment",
            "the rotation after ':' is a number of degrees",
        ),
        "unknown parameter": (
            ["default", "--set", "colour=red"],
            "default.py",
            "unknown parameter 'colour'",
        ),
        "ill-typed parameter": (
            ["default", "--set", "mirror_alpha=shiny"],
            "default.py",
            "mirror_alpha='shiny'",
        ),
        "parameter out of range": (
            ["default", "--set", "mirror_alpha=1.5"],
            "default.py",
            "alpha must lie in [0, 1]",
        ),
        "set without =": (["default", "--set", "mirror_alpha"], "--set", "expected key=value"),
    }


CASES = [
    "script raises",
    "missing mesh file",
    "unknown material parameter",
    "scene without objects",
    "syntax error",
    "thick glass on an open mesh",
    "negative ior",
    "zero ior",
    "unknown scene",
    "missing script",
    "0x0 grid",
    "bad grid text",
    "negative baseline",
    "focus behind the camera",
    "zero spp",
    "zero noise target",
    "negative noise target",
    "nan noise target",
    "max spp below the start",
    "one-sample noise target",
    "quality with a sample count",
    "quality with a noise target and a denoiser",
    "benchmark quality in batch mode",
    "unknown environment",
    "bad environment rotation",
    "unknown parameter",
    "ill-typed parameter",
    "parameter out of range",
    "set without =",
]


def test_case_list_is_complete(tmp_path):
    assert sorted(cases(tmp_path)) == sorted(CASES)


@pytest.mark.parametrize("name", CASES)
def test_bad_render_input(tmp_path, capsys, name):
    args, named, problem = cases(tmp_path)[name]
    out = tmp_path / "out.h5"
    code = main(["render", args[0], "-o", str(out), *args[1:]])
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2, captured
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("lfsynth: error: ") and named in lines[0] and problem in lines[0], (
        lines[0]
    )
    assert "Traceback" not in captured.err
    assert not out.exists() and not os.path.exists(str(out) + ".partial")
