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
