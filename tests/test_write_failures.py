"""Writing outputs when writing fails or the output is not a file (docs/format.md, "Outputs",
rules 6 and 7): a full disk, a quota or a file size limit is one line naming the output (exit 2),
never a crash; devices, FIFOs, sockets and links at an output, ``OUT.partial`` or ``OUT.lock``
are refused without being opened."""

from __future__ import annotations

import hashlib
import os
import re
import resource
import shutil
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

import lfsynth
from lfsynth import InputError
from lfsynth.cli.main import main
from lfsynth.core.outputs import check_output
from lfsynth.core.validate import validate
from lfsynth.interop import export_lightfield

RENDER = ["render", "lambertian_small", "--grid", "3x3", "--resolution", "32x32", "--spp", "1"]


# ----- helpers -----------------------------------------------------------------------------------
def cli(*argv, fsize: int | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """The real command line in a subprocess; ``fsize``: RLIMIT_FSIZE in bytes (EFBIG beyond)."""
    limit = (
        None
        if fsize is None
        else (lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize)))
    )
    return subprocess.run(
        [sys.executable, "-m", "lfsynth.cli.main", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=limit,
    )


def one_error(proc: subprocess.CompletedProcess, path, *words: str) -> str:
    """The single stderr line of a failed command: exit 2, names ``path`` and ``words``."""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert lines[0].startswith(f"lfsynth: error: {path}"), lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def in_process(argv, capsys, path, *words: str) -> str:
    """Run ``main(argv)`` here: exit 2 and one stderr line naming ``path`` and ``words``."""
    capsys.readouterr()
    code = main([str(a) for a in argv])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, (code, lines)
    assert lines[0].startswith(f"lfsynth: error: {path}"), lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def no_leftovers(out) -> None:
    assert not os.path.lexists(f"{out}.lock") and not os.path.lexists(f"{out}.partial")


@pytest.fixture
def small_disk(tmp_path):
    """A folder on a tmpfs of 200 KiB (``mount -t tmpfs``; skipped where mounting is not
    permitted), unmounted afterwards; :func:`resize` changes its size."""
    where = tmp_path / "disk"
    where.mkdir()
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(where)],
            capture_output=True,
            text=True,
        )
    except FileNotFoundError:
        pytest.skip("no mount command here to make a small tmpfs")
    if done.returncode != 0:
        pytest.skip(
            f"cannot mount a small tmpfs here ({done.stderr.strip() or 'mount failed'}); needs root"
        )
    try:
        yield where
    finally:
        if subprocess.run(["umount", str(where)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(where)], capture_output=True)


def resize(disk: Path, kib: int) -> None:
    """Give the tmpfs of :func:`small_disk` ``kib`` KiB."""
    subprocess.run(
        ["mount", "-o", f"remount,size={kib}k", str(disk)], check=True, capture_output=True
    )


def fill(folder: Path, leave_bytes: int) -> None:
    """Fill the file system of ``folder`` up to ``leave_bytes`` free."""
    free = os.statvfs(folder).f_bavail * os.statvfs(folder).f_frsize
    with open(folder / "filler", "wb") as fh:
        fh.write(b"\0" * max(0, free - leave_bytes))


# ----- a full disk (tmpfs) -----------------------------------------------------------------------
def test_render_on_a_full_disk_is_one_line_and_the_next_run_resumes(small_disk):
    out = small_disk / "out.h5"
    first = cli(*RENDER, "-o", out)
    line = one_error(first, out, "no space left on device while writing")
    assert not os.path.lexists(f"{out}.lock") and not out.exists()
    kept = os.path.exists(f"{out}.partial")
    assert kept == ("kept in" in line), line  # kept exactly when the line says so
    resize(small_disk, 4096)
    again = cli(*RENDER, "-o", out)
    assert again.returncode == 0, again.stderr
    assert validate(out) == [] and not os.path.exists(f"{out}.partial")
    if kept:  # the views written before the disk filled were not rendered again
        with lfsynth.open(out) as lf:
            assert lf.meta("provenance")["views_rendered"] < 9


def test_render_overwrite_on_a_full_disk_keeps_the_old_output(small_disk, plates_h5):
    out = small_disk / "out.h5"
    resize(small_disk, 400)
    shutil.copy(plates_h5, out)  # an existing output of about the size of the new one
    before = digest(out)
    one_error(
        cli(*RENDER, "-o", out, "--overwrite"),
        out,
        "no space left on device while writing",
        "existing output is unchanged",
    )
    assert digest(out) == before
    no_leftovers(out)  # --overwrite starts afresh: no partial file to resume


def test_groundtruth_simulate_on_a_full_disk_is_one_line(small_disk):
    out = small_disk / "sim"
    resize(small_disk, 400)  # the light field fits, the scans do not (Open3D's PLY writer fails)
    one_error(
        cli(
            "groundtruth",
            "simulate",
            "lambertian_small",
            "-o",
            out,
            "--grid",
            "3x3",
            "--resolution",
            "32x32",
            "--spp",
            "1",
        ),
        out,
        "while writing",
        "removed",
    )
    assert os.listdir(small_disk) == []


@pytest.mark.parametrize("fmt, name", [("hci2016", "hci"), ("hci2013", "lf.h5")])
def test_export_on_a_full_disk_is_one_line(small_disk, plates_h5, fmt, name):
    out = small_disk / name
    fill(small_disk, 32 << 10)
    one_error(
        cli("export", plates_h5, "--format", fmt, out),
        out,
        "no space left on device while writing",
        "removed",
    )
    assert os.listdir(small_disk) == ["filler"]


def test_estimate_on_a_full_disk_keeps_the_old_output(small_disk, plates_h5):
    out = small_disk / "d.pfm"
    out.write_bytes(b"an earlier estimate")
    fill(small_disk, 4096)  # the 48x64 float PFM needs 12 KB
    one_error(
        cli("estimate", plates_h5, "-o", out, "--overwrite"),
        out,
        "no space left on device while writing",
        "existing output is unchanged",
    )
    assert out.read_bytes() == b"an earlier estimate"
    no_leftovers(out)


# ----- a file size limit (RLIMIT_FSIZE: EFBIG, no mount needed) ----------------------------------
def test_a_file_size_limit_is_one_line(tmp_path, plates_h5):
    for argv, out in (
        (["estimate", plates_h5, "-o"], tmp_path / "d.pfm"),
        (["export", plates_h5, "--format", "hci2013"], tmp_path / "lf.h5"),
    ):
        one_error(cli(*argv, out, fsize=8192), out, "file too large while writing")
        assert not out.exists()
        no_leftovers(out)


def test_a_render_stopped_by_a_file_size_limit_keeps_its_views_for_the_next_run(tmp_path):
    out = tmp_path / "out.h5"
    line = one_error(
        cli(*RENDER, "-o", out, fsize=150_000),
        out,
        "file too large while writing",
        "views written so far are kept in",
        f"{out}.partial",
    )
    assert not out.exists() and not os.path.lexists(f"{out}.lock")
    assert any("incomplete" in p for p in validate(f"{out}.partial"))  # never opens as complete
    again = cli(*RENDER, "-o", out)
    assert again.returncode == 0, again.stderr
    assert validate(out) == [] and not os.path.exists(f"{out}.partial")
    kept = int(re.search(r"the (\d+) of 9 views", line).group(1))
    assert 0 < kept < 9
    with lfsynth.open(out) as lf:
        assert lf.meta("provenance")["views_rendered"] == 9 - kept


# ----- devices, FIFOs, sockets and links (rule 6) ------------------------------------------------
def test_dev_null_is_never_replaced(tmp_path, plates_h5, capsys):
    with pytest.raises(InputError, match="character device"):  # before anything could touch it
        check_output("/dev/null", overwrite=True)
    for argv in (
        ["render", "lambertian_small", "-o", "/dev/null", "--overwrite"],
        ["export", plates_h5, "--format", "hci2016", "/dev/null", "--overwrite"],
        ["export", plates_h5, "--format", "hci2013", "/dev/null", "--overwrite"],
        ["preview", plates_h5, "-o", "/dev/null", "--overwrite"],
    ):
        in_process(argv, capsys, "/dev/null", "character device")
    assert stat.S_ISCHR(os.lstat("/dev/null").st_mode)
    no_leftovers("/dev/null")
    device = tmp_path / "null.pfm"  # estimate wants an extension: a device node of its own
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        return
    in_process(
        ["estimate", plates_h5, "-o", device, "--overwrite"], capsys, device, "character device"
    )
    assert stat.S_ISCHR(os.lstat(device).st_mode)


def test_fifos_sockets_and_links_are_never_outputs(tmp_path, plates_h5, capsys):
    victim = tmp_path / "victim.pfm"
    victim.write_bytes(b"someone else's file")
    fifo, sock, link = tmp_path / "fifo.pfm", tmp_path / "sock.pfm", tmp_path / "link.pfm"
    os.mkfifo(fifo)
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock))
    link.symlink_to(victim)
    for path, word in ((fifo, "FIFO"), (sock, "socket"), (link, "symbolic link")):
        for overwrite in ([], ["--overwrite"]):
            in_process(["estimate", plates_h5, "-o", path, *overwrite], capsys, path, word)
    assert (
        stat.S_ISFIFO(os.lstat(fifo).st_mode)
        and stat.S_ISSOCK(os.lstat(sock).st_mode)
        and link.is_symlink()
    )
    assert victim.read_bytes() == b"someone else's file"
    with pytest.raises(InputError, match="FIFO"):
        check_output(fifo, kind="hci2016", overwrite=True)


def test_planted_lock_files_are_refused_unopened(tmp_path, plates_h5, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "d.pfm"
    lock = Path(f"{out}.lock")
    for plant, word in (
        (lambda: os.mkfifo(lock), "FIFO"),
        (lambda: lock.symlink_to(victim), "symbolic link"),
        (lambda: os.link(victim, lock), "hard link"),
    ):
        plant()
        in_process(["estimate", plates_h5, "-o", out], capsys, lock, word)
        assert victim.read_text() == "precious" and not out.exists()
        lock.unlink()


def test_planted_partial_outputs_are_refused_unopened(tmp_path, plates_h5, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "d.pfm"
    partial = Path(f"{out}.partial")
    for plant, word in (
        (lambda: os.mkfifo(partial), "FIFO"),
        (lambda: partial.symlink_to(victim), "symbolic link"),
        (lambda: partial.mkdir(), "folder"),
    ):
        plant()
        in_process(["estimate", plates_h5, "-o", out], capsys, partial, word)
        assert (
            victim.read_text() == "precious"
            and not out.exists()
            and not os.path.lexists(f"{out}.lock")
        )
        if partial.is_dir() and not partial.is_symlink():
            partial.rmdir()
        else:
            partial.unlink()


def test_a_fifo_at_a_light_fields_partial_file_neither_blocks_nor_is_resumed(tmp_path, plates_h5):
    hci = tmp_path / "hci"
    with lfsynth.open(plates_h5) as lf:
        export_lightfield(lf, "hci2016", hci)
    out = tmp_path / "x.h5"
    os.mkfifo(f"{out}.partial")  # opening it to resume would block forever
    one_error(cli("import", hci, "-o", out, timeout=60), f"{out}.partial", "FIFO")
    assert (
        stat.S_ISFIFO(os.lstat(f"{out}.partial").st_mode)
        and not out.exists()
        and not os.path.lexists(f"{out}.lock")
    )


# ----- what the HDF5 library sees ----------------------------------------------------------------
def test_ctrl_c_inside_an_hdf5_write_is_raised_after_the_library_returns(tmp_path, monkeypatch):
    import signal

    import h5py
    import numpy as np

    from lfsynth.core import h5write

    real, sent, after = os.pwrite, [], []
    # Python's own Ctrl-C handler and no file open, whatever an earlier test in this process left
    monkeypatch.setitem(h5write._handing, "open", 0)
    monkeypatch.setitem(h5write._handing, "saved", {})
    signal.signal(signal.SIGINT, signal.default_int_handler)

    def interrupting_once(fd, data, offset):  # Ctrl-C arriving while the library writes
        if not sent:
            sent.append(True)
            signal.raise_signal(signal.SIGINT)
        return real(fd, data, offset)

    with pytest.raises(KeyboardInterrupt):
        with h5write.h5_output(tmp_path / "x.h5") as f:
            f["a"] = np.arange(1000)
            monkeypatch.setattr(h5write.os, "pwrite", interrupting_once)
            f.flush()  # the library sees no failure; the interrupt comes once it has returned
            time.sleep(2)
            after.append(True)  # not reached
    monkeypatch.undo()
    assert sent and not after
    with h5py.File(tmp_path / "x.h5", "r") as f:  # the library never saw it: the file is whole
        assert f["a"][()].tolist() == list(range(1000))
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handed back
