"""What tests/test_hardening*.py share: running the CLI in this process or a child, checking
its one error line, a small analytic light field and edited copies of it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py

from lfsynth import CameraGrid
from lfsynth.cli.main import main
from lfsynth.simulation.testpattern import write_test_pattern

REPO = Path(__file__).resolve().parents[1]


def run(argv, capsys) -> tuple[int, list[str], str]:
    """``main(argv)``: exit code, the stderr lines that are not warnings, stdout."""
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return (
        code,
        [
            line
            for line in captured.err.splitlines()
            if line.strip() and not line.startswith("lfsynth: warning:")
        ],
        captured.out,
    )


def one_error(lines: list[str], path, *words) -> str:
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"lfsynth: error: {path}: "), lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def digest(path: Path) -> bytes:
    return (
        path.read_bytes()
        if path.is_file()
        else b"".join(
            sorted(p.name.encode() + p.read_bytes() for p in path.rglob("*") if p.is_file())
        )
    )


def lfsynth_cli(*argv, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfsynth.cli.main", *map(str, argv)],
        capture_output=True,
        text=True,
        **kwargs,
    )


def make_small_h5(path: Path) -> Path:
    """An analytic light field of 3 x 3 views of 24 x 32 px (Y x X) at ``path``."""
    write_test_pattern(
        str(path),
        CameraGrid(grid=(3, 3), resolution=(24, 32), baseline_m=(0.01, 0.01), focus_distance_m=2.0),
    )
    return path


def edited(src: Path, dst: Path, edit) -> Path:
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst
