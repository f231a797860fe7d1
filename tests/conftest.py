"""Shared fixtures: small camera grids, analytic light fields, the HCI benchmark scene.

What tests import (paths, helpers) lives in ``helpers.py``; this file holds fixtures only."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import BACKGAMMON

from lfsynth import CameraGrid
from lfsynth.simulation.testpattern import write_test_pattern


@pytest.fixture
def small_camera() -> CameraGrid:
    """5x5 views of 48x64 px (Y x X), 10 mm baseline, focus at 2 m."""
    return CameraGrid(
        grid=(5, 5),
        resolution=(48, 64),
        baseline_m=(0.01, 0.01),
        focal_length_mm=50.0,
        sensor_size_mm=36.0,
        focus_distance_m=2.0,
    )


@pytest.fixture
def render_camera() -> CameraGrid:
    """3x3 views of 48x64 px (Y x X), 30 mm baseline, 40 mm lens, focus at 2.5 m: small renders."""
    return CameraGrid(
        grid=(3, 3),
        resolution=(48, 64),
        baseline_m=(0.03, 0.03),
        focal_length_mm=40,
        sensor_size_mm=36,
        focus_distance_m=2.5,
    )


@pytest.fixture
def plates_h5(tmp_path, small_camera) -> Path:
    """An analytic light field with per-view depth, normals, labels and edges."""
    path = tmp_path / "plates.h5"
    write_test_pattern(str(path), small_camera)
    return path


@pytest.fixture
def scene_h5(plates_h5) -> str:
    """plates.h5 as a path string: an analytic light field with exact GT (fast to estimate)."""
    return str(plates_h5)


@pytest.fixture
def backgammon() -> Path:
    if not (BACKGAMMON / "parameters.cfg").is_file():
        pytest.skip("../shared/data/hci/backgammon not present")
    return BACKGAMMON


def pytest_terminal_summary(terminalreporter):
    """Report the size of the fuzzing corpus when tests/test_fuzz.py ran."""
    import sys

    fuzz = sys.modules.get("test_fuzz")
    if fuzz is not None and getattr(fuzz, "SUMMARY", None):
        s = fuzz.SUMMARY
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(s["kinds"].items()))
        terminalreporter.write_line(f"fuzzing: {s['cases']} cases in {s['seconds']} s ({kinds})")
