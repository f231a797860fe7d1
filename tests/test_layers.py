"""The layers hold (docs/layers.md): import-linter's contracts in pyproject.toml run on the
package as it is installed, and the old module names still work, with a DeprecationWarning."""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _installed_layout(dst: Path) -> Path:
    """Copy the package as pyproject's ``package-dir`` maps it (``scenes/`` becomes
    ``lfsynth/scenes/`` ...): import-linter reads one folder tree a package."""
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for package, folder in sorted(setup["package-dir"].items(), key=lambda kv: kv[0].count(".")):
        target = dst.joinpath(*package.split("."))
        shutil.copytree(
            ROOT / folder, target, dirs_exist_ok=True, ignore=shutil.ignore_patterns("__pycache__")
        )
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")
    return dst


def test_the_import_contracts_hold(tmp_path):
    """Layers, analysis apart from synthesis, and no import circle at any depth: an upward
    import anywhere in the library (inside a function too) fails here."""
    tree = _installed_layout(tmp_path)
    lint = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run(
        [str(lint), "--no-cache", "pyproject.toml"],
        cwd=tree,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(tree)},
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout


def test_the_contracts_catch_an_upward_import(tmp_path):
    """The check can fail: core importing the CLI breaks the layers contract."""
    tree = _installed_layout(tmp_path)
    errors = tree / "lfsynth" / "core" / "errors.py"
    errors.write_text(
        errors.read_text() + "\n\ndef _upward():\n    import lfsynth.cli.main  # noqa\n"
    )
    lint = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run(
        [str(lint), "--no-cache", "pyproject.toml"],
        cwd=tree,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(tree)},
        timeout=300,
    )
    assert proc.returncode != 0
    assert "lfsynth.core.errors -> lfsynth.cli.main" in proc.stdout


@pytest.mark.parametrize(
    "old, new",
    [
        ("lfsynth.raycast", "lfsynth.core.raycast"),
        ("lfsynth.render.mitsuba", "lfsynth.synthesis.render.mitsuba"),
        ("lfsynth.render.job", "lfsynth.synthesis.render.pipeline"),
        ("lfsynth.capture.simulate_lytro", "lfsynth.simulation.lytro"),
        ("lfsynth.groundtruth.evaluate", "lfsynth.analysis.accuracy"),
        ("lfsynth.interop.pfm", "lfsynth.core.pfm"),
    ],
)
def test_an_old_module_name_is_the_new_module_and_warns(old, new):
    sys.modules.pop(old, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)
    assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message) for w in caught)


def test_a_moved_child_of_an_old_package_imports_from_it():
    """``from lfsynth.render import job`` names the pipeline, though ``job`` moved and renamed
    (in a fresh interpreter: no earlier import has bound the names yet)."""
    code = (
        "import importlib, warnings\n"
        "warnings.simplefilter('always')\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    from lfsynth.render import job, noise\n"
        "    from lfsynth.scene import mesh\n"
        "assert job is importlib.import_module('lfsynth.synthesis.render.pipeline')\n"
        "assert noise is importlib.import_module('lfsynth.synthesis.render.mc_noise')\n"
        "assert mesh is importlib.import_module('lfsynth.core.mesh')\n"
        "assert any('lfsynth.render.job is now' in str(w.message) for w in caught)\n"
        "try:\n"
        "    importlib.import_module('lfsynth.synthesis.render').no_such_child\n"
        "except AttributeError:\n"
        "    print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-3000:]


def test_a_moved_writer_still_writes_what_it_wrote(tmp_path, small_camera):
    """Moving a module changes no file: the test pattern still names its generator as in 0.1."""
    from lfsynth.core.lightfield import LightField
    from lfsynth.simulation.testpattern import write_test_pattern

    path = write_test_pattern(str(tmp_path / "plates.h5"), small_camera)
    with LightField(path) as lf:
        assert lf.meta("scene")["generator"] == "lfsynth.testpattern"
        assert lf.meta("provenance")["tool"] == "lfsynth.testpattern.write_test_pattern"
