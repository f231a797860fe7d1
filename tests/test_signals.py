"""A command stopped by a signal: its exit code says which, its last line says what it left,
the lock is released, and a stopped render resumes (README, exit codes)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from lfsynth.core.lightfield import LightField

RENDER = ["render", "lambertian_small", "--grid", "5x5", "--resolution", "48x48", "--spp", "64"]


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "lfsynth.cli.main", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _stop_after_first_view(
    proc: subprocess.Popen, partial: str, sig: int, timeout_s: float = 120.0
) -> tuple[int, str]:
    """Send ``sig`` once ``partial`` exists and holds a view; the exit code and stderr."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        if os.path.exists(partial) and os.path.getsize(partial) > 20_000:
            break
        time.sleep(0.1)
    assert proc.poll() is None, f"finished before it could be stopped: {proc.communicate()}"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.mark.parametrize(
    "sig, code, says",
    [(signal.SIGTERM, 143, "terminated by SIGTERM"), (signal.SIGINT, 130, "interrupted")],
)
def test_a_stopped_render_says_what_it_left_and_resumes(tmp_path, sig, code, says):
    out = str(tmp_path / "lf.h5")
    rc, err = _stop_after_first_view(_start([*RENDER, "-o", out]), out + ".partial", sig)
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == code, err
    assert lines == [lines[-1]] and lines[-1].startswith(f"lfsynth: {says}"), err
    assert f"{out}.partial" in lines[-1] and "resumes" in lines[-1]
    assert (
        os.path.exists(out + ".partial")
        and not os.path.exists(out + ".lock")
        and not os.path.exists(out)
    )
    done = subprocess.run(
        [sys.executable, "-m", "lfsynth.cli.main", *RENDER, "-o", out],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert not os.path.exists(out + ".partial") and not os.path.exists(out + ".lock")
    with LightField(out) as lf:  # opens only a complete light field
        assert lf.camera.grid == (5, 5) and lf.view(4, 4).std() > 0


def test_a_stopped_folder_output_leaves_nothing(tmp_path):
    """``groundtruth simulate`` writes a folder: stopped, it leaves neither the folder nor its
    partial nor its lock, and says so."""
    out = str(tmp_path / "sim")
    proc = _start(
        [
            "groundtruth",
            "simulate",
            "scanned_objects",
            "--grid",
            "5x5",
            "--resolution",
            "48x48",
            "--spp",
            "64",
            "-o",
            out,
        ]
    )
    # stopped while its light field renders (a view written, 24 to go), not at a moment guessed
    # by a clock
    rc, err = _stop_after_first_view(
        proc, os.path.join(out + ".partial", "lf.h5.partial"), signal.SIGTERM
    )
    assert rc == 143, err
    assert err.strip().splitlines()[-1] == "lfsynth: terminated by SIGTERM; nothing was written"
    assert not any(os.path.lexists(out + s) for s in ("", ".partial", ".lock"))
