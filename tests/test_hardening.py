"""Nothing lost, nothing followed, nothing blows up: one test per problem the fuzzing pass found.

Each test reproduces a reported failure (data loss, a followed link, a traceback, a hang, a
blow-up of memory or time, a wrong acceptance) and checks the fixed behaviour; the generated
corpus of tests/test_fuzz.py keeps the general rule true.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers_hardening import REPO, edited, lfsynth_cli, make_small_h5, one_error, run

import lfsynth
import lfsynth.cli.files as cli
from lfsynth import InputError
from lfsynth.cli.main import main
from lfsynth.core import hdf5
from lfsynth.core.outputs import MARKER, OutputLock
from lfsynth.core.validate import validate
from lfsynth.interop import export_lightfield


@pytest.fixture
def small_h5(tmp_path) -> Path:
    return make_small_h5(tmp_path / "in.h5")


# ----- data loss ---------------------------------------------------------------------------------
@pytest.mark.parametrize("command", [["preview"], ["estimate", "--method", "st"]])
def test_an_output_is_never_the_input_and_never_replaced_unasked(
    small_h5, tmp_path, capsys, command
):
    before = small_h5.read_bytes()
    for extra in ([], ["--overwrite"]):
        code, lines, _ = run([command[0], small_h5, *command[1:], "-o", small_h5, *extra], capsys)
        assert code == 2
        one_error(lines, small_h5, "is also an input")
    assert small_h5.read_bytes() == before
    out = tmp_path / ("sheet.png" if command[0] == "preview" else "d.pfm")
    out.write_bytes(b"mine")
    code, lines, _ = run([command[0], small_h5, *command[1:], "-o", out], capsys)
    one_error(lines, out, "already exists", "--overwrite")
    assert out.read_bytes() == b"mine"
    assert run([command[0], small_h5, *command[1:], "-o", out, "--overwrite"], capsys)[0] == 0
    assert out.read_bytes() != b"mine"


@pytest.mark.parametrize("fmt", ["hci2016", "stanford"])
def test_export_never_deletes_the_folder_holding_its_input(small_h5, tmp_path, capsys, fmt):
    folder = small_h5.parent
    (folder / "notes.txt").write_text("keep me")
    code, lines, _ = run(["export", small_h5, "--format", fmt, folder, "--overwrite"], capsys)
    assert code == 2
    one_error(lines, folder, "holds the input")
    assert small_h5.exists() and (folder / "notes.txt").read_text() == "keep me"


def test_export_replaces_only_its_own_previous_export(small_h5, tmp_path, capsys):
    out = tmp_path / "hci"
    assert run(["export", small_h5, "--format", "hci2016", out], capsys)[0] == 0
    assert (out / MARKER).exists()
    code, lines, _ = run(["export", small_h5, "--format", "hci2016", out], capsys)
    one_error(lines, out, "already exists")
    assert run(["export", small_h5, "--format", "hci2016", out, "--overwrite"], capsys)[0] == 0
    (out / "my_mask.png").write_bytes(b"precious")
    code, lines, _ = run(["export", small_h5, "--format", "hci2016", out, "--overwrite"], capsys)
    one_error(lines, out, "my_mask.png", "refusing to replace")
    assert (out / "my_mask.png").read_bytes() == b"precious"
    plain = tmp_path / "plain"  # a folder lfsynth did not write is never replaced
    plain.mkdir()
    (plain / "input_Cam000.png").write_bytes(b"theirs")
    code, lines, _ = run(["export", small_h5, "--format", "hci2016", plain, "--overwrite"], capsys)
    assert code == 2 and (plain / "input_Cam000.png").read_bytes() == b"theirs"


def test_hci2013_export_never_replaces_its_input(small_h5, capsys):
    before = small_h5.read_bytes()
    code, lines, _ = run(
        ["export", small_h5, "--format", "hci2013", small_h5, "--overwrite"], capsys
    )
    assert code == 2
    one_error(lines, small_h5, "is also an input")
    assert small_h5.read_bytes() == before
    link = small_h5.with_name("alias.h5")
    os.link(small_h5, link)  # the same file under another name
    code, lines, _ = run(["export", small_h5, "--format", "hci2013", link, "--overwrite"], capsys)
    assert code == 2 and small_h5.read_bytes() == before


@pytest.mark.parametrize(
    "argv",
    [
        ["capture", "simulate", "gantry", "lambertian_small"],
        ["capture", "simulate", "lytro", "lambertian_small"],
        ["capture", "simulate", "raytrix", "lambertian_small"],
        ["groundtruth", "simulate", "scanned_objects"],
    ],
)
def test_simulators_never_write_into_an_existing_folder_unasked(tmp_path, capsys, argv):
    out = tmp_path / "capture"
    out.mkdir()
    (out / "picks.csv").write_text(
        "name,x_px,y_px,X_m,Y_m,Z_m\np1,1,2,0.1,0.2,1.5\n"
    )  # hand-edited
    t0 = time.perf_counter()
    code, lines, _ = run([*argv, "-o", out], capsys)
    one_error(lines, out, "already exists", "--overwrite")
    code, lines, _ = run(
        [*argv, "-o", out, "--overwrite"], capsys
    )  # not an earlier simulate's folder
    one_error(lines, out, "picks.csv", "refusing")
    assert time.perf_counter() - t0 < 20  # refused before rendering anything
    assert sorted(p.name for p in out.iterdir()) == ["picks.csv"]
    assert (out / "picks.csv").read_text().startswith("name,x_px")


HOLD = """
import sys, time
from lfsynth.core.outputs import OutputLock
lock = OutputLock(sys.argv[1]).acquire()
print("locked", flush=True)
time.sleep(60)
"""


def test_a_second_writer_fails_at_once_naming_the_first(small_h5, tmp_path, capsys):
    out = tmp_path / "busy.h5"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        t0 = time.perf_counter()
        hci = tmp_path / "hci"
        export_lightfield(lfsynth.open(small_h5), "hci2016", hci)
        code, lines, _ = run(["import", hci, "-o", out], capsys)
        assert time.perf_counter() - t0 < 10
        one_error(lines, out, "being written by another process", f"pid {holder.pid}")
        assert not out.exists() and not Path(str(out) + ".partial").exists()
        with pytest.raises(InputError, match="being written by another process"):
            OutputLock(out).acquire()
    finally:
        holder.kill()
        holder.wait()
    with OutputLock(out):  # the kernel released the dead holder's lock: free again
        pass


RENDER = ["render", "lambertian_small", "--grid", "3x3", "--resolution", "32x32", "--spp", "4"]
SLOW_RENDER = """
import sys, time
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene
scene = build_scene("lambertian_small")
camera = scene.camera.replace(grid=(3, 3), resolution=(32, 32))
render_lightfield(
    scene, sys.argv[1], RenderSettings(spp=4), camera, on_view=lambda v, h: time.sleep(1.0)
)
"""


def test_two_renders_of_one_output_at_once(tmp_path):
    out = tmp_path / "same.h5"
    first = subprocess.Popen(
        [sys.executable, "-c", SLOW_RENDER, str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while (
        not Path(str(out) + ".lock").exists()
        and first.poll() is None
        and time.monotonic() < deadline
    ):
        time.sleep(0.05)
    t0 = time.perf_counter()
    second = lfsynth_cli(*RENDER, "-o", out, timeout=60)
    assert time.perf_counter() - t0 < 30  # at once: it does not wait for the first
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert second.returncode == 2
    lines = [line for line in second.stderr.splitlines() if line.strip()]
    assert (
        len(lines) == 1
        and "being written by another process" in lines[0]
        and f"pid {first.pid}" in lines[0]
    ), second.stderr
    assert "Traceback" not in first.stderr.read()
    assert validate(out) == [] and not Path(str(out) + ".lock").exists()


# ----- security ----------------------------------------------------------------------------------
def test_external_raw_storage_is_refused_not_read(small_h5, tmp_path, capsys):
    secret = tmp_path / "secret.bin"
    secret.write_bytes(b"TOPSECRET" * 4000)

    def external(f):
        shape = f["views"].shape
        del f["views"]
        f.create_dataset(
            "views", shape=shape, dtype=np.uint8, external=[(str(secret), 0, h5py.h5f.UNLIMITED)]
        )

    bad = edited(small_h5, tmp_path / "external.h5", external)
    for argv in (
        ["export", bad, "--format", "hci2016", tmp_path / "out"],
        ["validate", bad],
        ["info", bad],
        ["preview", bad, "-o", tmp_path / "p.png"],
    ):
        code, lines, _ = run(argv, capsys)
        assert code == 2
        one_error(lines, bad, "external file", "secret.bin")
    assert not (tmp_path / "out").exists() and not (tmp_path / "p.png").exists()


def test_hci2013_with_external_storage_is_refused(small_h5, tmp_path, capsys):
    lf2013 = tmp_path / "lf.h5"
    with lfsynth.open(small_h5) as lf:
        export_lightfield(lf, "hci2013", lf2013)

    def external(f):
        shape = f["LF"].shape
        del f["LF"]
        f.create_dataset(
            "LF", shape=shape, dtype=np.uint8, external=[("/etc/passwd", 0, h5py.h5f.UNLIMITED)]
        )

    with h5py.File(lf2013, "r+") as f:
        external(f)
    code, lines, _ = run(["import", lf2013, "-o", tmp_path / "copy.h5"], capsys)
    one_error(lines, lf2013, "/etc/passwd")
    assert not (tmp_path / "copy.h5").exists()


@pytest.mark.parametrize("make", ["external link", "external link to HDF5", "virtual dataset"])
def test_links_out_of_the_file_are_refused(small_h5, tmp_path, capsys, make):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["views"] = np.zeros((3, 3, 24, 32, 3), np.uint8)

    def edit(f):
        if make == "external link":
            f["gt/passwd"] = h5py.ExternalLink("/etc/passwd", "/")
        elif make == "external link to HDF5":
            f["meta/other"] = h5py.ExternalLink(str(other), "/views")
        else:
            del f["views"]
            layout = h5py.VirtualLayout(shape=(3, 3, 24, 32, 3), dtype=np.uint8)
            layout[:] = h5py.VirtualSource(str(other), "views", shape=(3, 3, 24, 32, 3))
            f.create_virtual_dataset("views", layout)

    bad = edited(small_h5, tmp_path / "linked.h5", edit)
    for command in ("validate", "info"):
        code, lines, _ = run([command, bad], capsys)
        assert code == 2  # validate does not call it valid
        one_error(lines, bad, "other.h5" if make != "external link" else "/etc/passwd")
    with pytest.raises(InputError):
        lfsynth.open(bad)


def test_docs_say_that_scene_scripts_and_blend_files_run_code():
    for doc in (REPO / "README.md", REPO / "docs" / "rendering.md"):
        text = doc.read_text().lower()
        assert "run code" in text or "runs code" in text or "arbitrary code" in text, doc
        assert ".blend" in text


def test_project_files_cite_their_own_docs():
    for path in [
        *REPO.glob("lfsynth/**/*.py"),
        *REPO.glob("capture/*.py"),
        *REPO.glob("groundtruth/*.py"),
        *REPO.glob("docs/*.md"),
        *REPO.glob("tests/*.py"),
    ]:
        if path.name != "test_hardening.py":
            assert "DESIGN" + ".md" not in path.read_text(), path


# ----- one line instead of a traceback -----------------------------------------------------------
MALFORMED = {
    "lfsynth_format a string": (
        lambda f: f.attrs.__setitem__("lfsynth_format", "one"),
        "lfsynth_format",
    ),
    "grid of strings": (
        lambda f: f["camera"].attrs.__setitem__("grid", np.array([b"3", b"3"])),
        "grid",
    ),
    "views a group": (lambda f: (f.__delitem__("views"), f.create_group("views")), "/views"),
    "soft-link loop": (
        lambda f: (
            f.__setitem__("gt/a", h5py.SoftLink("/gt/b")),
            f.__setitem__("gt/b", h5py.SoftLink("/gt/a")),
        ),
        "soft link",
    ),
    "reference view outside the grid": (
        lambda f: f["gt"].attrs.__setitem__("reference_view", np.array([5, 5])),
        "reference_view",
    ),
    "label names bad JSON": (lambda f: f["gt/labels"].attrs.__setitem__("names", "{1: x"), "names"),
    "meta not JSON": (
        lambda f: (f["meta"].__delitem__("scene"), f["meta"].__setitem__("scene", "{oops")),
        "/meta/scene",
    ),
    "meta a dataset": (
        lambda f: (f.__delitem__("meta"), f.__setitem__("meta", np.zeros(3))),
        "/meta",
    ),
    "layer named x": (lambda f: f["gt"].create_group("layers/x"), "layers"),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
@pytest.mark.parametrize("command", ["info", "validate", "export"])
def test_readable_but_malformed_files_give_one_line(small_h5, tmp_path, capsys, name, command):
    edit, word = MALFORMED[name]
    bad = edited(small_h5, tmp_path / "bad.h5", edit)
    argv = {
        "info": ["info", bad],
        "validate": ["validate", bad],
        "export": ["export", bad, "--format", "hci2016", tmp_path / "out"],
    }[command]
    code, lines, out = run(argv, capsys)
    if command == "validate" and code == 1:  # a list of problems, one naming the defect
        assert word in out, out
    else:
        assert code == 2
        one_error(lines, bad, word)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("seed", [1, 2, 4, 6, 8, 12, 20, 24])
def test_bit_flipped_files_give_one_line(small_h5, tmp_path, capsys, seed):
    data = bytearray(small_h5.read_bytes())
    rng = np.random.default_rng(seed)
    for pos in rng.choice(4096, 24, replace=False):
        data[pos] ^= 1 << int(rng.integers(8))
    bad = tmp_path / "flipped.h5"
    bad.write_bytes(bytes(data))
    for argv in (
        ["validate", bad],
        ["info", bad],
        ["export", bad, "--format", "hci2016", tmp_path / "out"],
    ):
        code, lines, _ = run(argv, capsys)
        assert code in (0, 1, 2)
        if code == 2:
            one_error(lines, bad)


def test_render_output_problems_are_one_line(tmp_path, capsys):
    (tmp_path / "folder").mkdir()
    for argv, path, word in (
        (
            [
                "render",
                "lambertian_small",
                "-o",
                "/proc/x.h5",
                "--grid",
                "1x1",
                "--resolution",
                "8x8",
                "--spp",
                "1",
            ],
            "/proc/x.h5",
            "",
        ),
        (
            ["render", "lambertian_small", "-o", tmp_path / "folder", "--overwrite"],
            tmp_path / "folder",
            "is a folder",
        ),
        (
            [
                "render",
                "lambertian_small",
                "-o",
                tmp_path / "big.h5",
                "--resolution",
                "100000x100000",
            ],
            "--resolution",
            "limit",
        ),
        (
            ["render", "lambertian_small", "-o", tmp_path / "many.h5", "--grid", "100000x100000"],
            "--grid",
            "limit",
        ),
    ):
        t0 = time.perf_counter()
        code, lines, _ = run(argv, capsys)
        assert code == 2 and time.perf_counter() - t0 < 30
        one_error(lines, path, word)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]  # no .partial, no .lock


def test_a_closed_pipe_is_quiet(small_h5):
    proc = subprocess.Popen(
        [sys.executable, "-m", "lfsynth.cli.main", "info", str(small_h5)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # `lfsynth info x.h5 | true`
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert proc.returncode in (0, 141, -signal.SIGPIPE)


def test_an_internal_error_is_one_line_and_debug_shows_the_traceback(small_h5, capsys, monkeypatch):
    def broken(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "cmd_info", broken)
    code, lines, _ = run(["info", small_h5], capsys)
    assert code == 3 and len(lines) == 1
    assert (
        lines[0].startswith("lfsynth: internal error: RuntimeError: a bug")
        and "--debug" in lines[0]
    )
    with pytest.raises(RuntimeError, match="a bug"):
        main(["--debug", "info", str(small_h5)])


# ----- hangs -------------------------------------------------------------------------------------
def test_reading_an_hdf5_structure_is_bounded_in_time(small_h5, capsys):
    t0 = time.perf_counter()
    code, lines, _ = run(["--read-timeout", "0.0001", "validate", small_h5], capsys)
    assert code == 2 and time.perf_counter() - t0 < 10
    one_error(lines, small_h5, "did not finish within", "--read-timeout")


def test_a_child_that_loops_or_crashes_on_a_file_is_bounded(small_h5, monkeypatch):
    monkeypatch.setattr(
        hdf5.threading, "active_count", lambda: 1
    )  # the forked child, whatever pytest runs
    monkeypatch.setattr(hdf5, "_child_main", lambda path: time.sleep(3600))
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="did not finish within 0.5 s"):
        hdf5.check_in_child(str(small_h5), timeout_s=0.5)
    assert time.perf_counter() - t0 < 5
    monkeypatch.setattr(hdf5, "_child_main", lambda path: os.kill(os.getpid(), signal.SIGSEGV))
    with pytest.raises(InputError, match="crashed the HDF5 library .signal SIGSEGV"):
        hdf5.check_in_child(str(small_h5), timeout_s=10)
    # a threaded process starts a fresh interpreter instead of forking; it is bounded alike
    assert hdf5._spawned(str(small_h5), 60) == ("ok", "")
    assert hdf5._spawned(str(small_h5), 0.001)[0] == "timeout"
