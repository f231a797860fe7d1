"""Atomic, resumable writes: a writer killed mid-way leaves nothing complete; a re-run finishes
it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

import lfsynth
from lfsynth import InputError
from lfsynth.core.validate import validate
from lfsynth.core.writer import partial_path
from lfsynth.simulation.testpattern import write_test_pattern

SCRIPT = """
import sys, time
from lfsynth import CameraGrid
from lfsynth.simulation.testpattern import write_test_pattern
cam = CameraGrid(grid=(9, 9), resolution=(40, 56), baseline_m=(0.01, 0.01), focus_distance_m=2.0)
def on_view(v, h):
    print(v, h, flush=True)
    time.sleep(0.05)
write_test_pattern(sys.argv[1], cam, on_view=on_view)
"""


def test_killed_writer_leaves_no_complete_file_and_rerun_resumes(tmp_path):
    out = tmp_path / "killed.h5"
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(out)], stdout=subprocess.PIPE, text=True
    )
    written = 0
    for _ in proc.stdout:
        written += 1
        if written == 20:
            proc.send_signal(signal.SIGKILL)
            break
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    partial = partial_path(out)
    assert os.path.exists(partial)
    problems = validate(partial)
    assert any("incomplete" in p for p in problems)
    with pytest.raises(InputError, match="incomplete"):
        lfsynth.open(partial)

    cam = lfsynth.CameraGrid(
        grid=(9, 9), resolution=(40, 56), baseline_m=(0.01, 0.01), focus_distance_m=2.0
    )
    rewritten = []
    write_test_pattern(str(out), cam, on_view=lambda v, h: rewritten.append((v, h)))
    assert 81 - 22 <= len(rewritten) <= 81 - 20  # the finished views were kept and skipped
    assert (0, 0) not in rewritten
    assert out.exists() and not os.path.exists(partial)
    assert validate(out) == []
    fresh = tmp_path / "fresh.h5"
    write_test_pattern(str(fresh), cam)
    with lfsynth.open(out) as a, lfsynth.open(fresh) as b:
        np.testing.assert_array_equal(a.views(), b.views())
        np.testing.assert_array_equal(a.gt_all("depth"), b.gt_all("depth"))


def test_partial_with_other_settings_starts_over(tmp_path, small_camera):
    out = tmp_path / "x.h5"
    w = lfsynth.LightFieldWriter(str(out), small_camera, gt=("depth",))
    w.write_view(0, 0, np.zeros((48, 64, 3), np.uint8), depth=np.ones((48, 64)))
    w.close()
    with pytest.warns(UserWarning, match="other settings"):
        w2 = lfsynth.LightFieldWriter(
            str(out), small_camera.replace(focus_distance_m=3.0), gt=("depth",)
        )
    assert len(w2.pending()) == 25
    w2.close()


def test_unreadable_partial_starts_over(tmp_path, small_camera):
    out = tmp_path / "y.h5"
    with open(partial_path(out), "wb") as fh:
        fh.write(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    with pytest.warns(UserWarning, match="unreadable"):
        w = lfsynth.LightFieldWriter(str(out), small_camera)
    assert len(w.pending()) == 25
    w.close()
