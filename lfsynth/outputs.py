"""The output policy of every command that writes, and the lock of an output being written.

One policy for every file and folder lfsynth writes (docs/format.md, "Outputs"):

1. An existing output is refused unless ``overwrite`` is given.
2. An output that is, or contains, one of the command's inputs is refused, with or without
   ``overwrite``: the same path once links are resolved, the same file under another name (a
   hard link), or an input inside the folder that would be replaced.
3. Everything is written beside the output (``OUT.partial``) and renamed over it when complete,
   so an interrupted command leaves the old output (or none) and never a half-written one.
4. A folder is replaced only when it holds nothing but a previous lfsynth output of the same
   kind: every folder lfsynth writes carries a marker, ``.lfsynth-output``, naming its kind and
   the files written; a folder with any other file is refused.
5. While an output is written, ``OUT.lock`` is held with an advisory lock (``flock``): a second
   writer of the same output fails at once with one line naming the process that holds it.
   The kernel releases the lock of a process that dies, so an interrupted job's ``.partial`` is
   resumed by the next run.
"""
from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import json
import os
import shutil
import socket
import sys
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator

from .errors import InputError

#: Name of the marker file in every folder lfsynth writes.
MARKER = ".lfsynth-output"


def partial_path(path: str | os.PathLike) -> str:
    """The temporary name an output is written under until it is complete."""
    return os.fspath(path) + ".partial"


def lock_path(path: str | os.PathLike) -> str:
    """The lock file held while ``path`` is written."""
    return os.fspath(path) + ".lock"


# ----- the policy ----------------------------------------------------------------------------
def check_output(path: str | os.PathLike, *, inputs: Iterable[str | os.PathLike] = (), overwrite: bool = False, kind: str | None = None) -> str:
    """Check that ``path`` may be written; returns it as an absolute path.

    Args:
        inputs: the files and folders the command reads; the output may not be one of them or
            hold one of them.
        overwrite: an existing output may be replaced (within rules 2 and 4 of the module).
        kind: None for a file output, else the kind of folder (e.g. ``"hci2016"``) written.

    Raises:
        InputError: the output exists (and ``overwrite`` is False), is an input or holds one,
            is a folder where a file is written (or the reverse), holds files that are not a
            previous output of ``kind``, or its parent folder does not exist.
    """
    text = os.fspath(path)
    if not text:
        raise InputError("-o", "the output path is empty")
    out = os.path.abspath(text)
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise InputError(text, "output folder does not exist" if not os.path.exists(parent) else "the output's parent is not a folder")
    for item in inputs:
        if item is None:
            continue
        source = os.fspath(item)
        if not os.path.exists(source):
            continue
        if _same(out, source):
            raise InputError(text, f"is also an input of this command ({source}); write the output elsewhere")
        if os.path.isdir(out) and _inside(source, out):
            raise InputError(text, f"holds the input {source}, which replacing the folder would delete; write the output elsewhere")
    if not os.path.lexists(out):
        return out
    if kind is None:
        if os.path.isdir(out) and not os.path.islink(out):
            raise InputError(text, "is a folder; the output is a file")
        if not overwrite:
            raise InputError(text, "already exists (use --overwrite to replace it)")
        return out
    if not os.path.isdir(out) or os.path.islink(out):
        raise InputError(text, f"exists and is not a folder; the output is a {kind} folder")
    if not os.listdir(out):
        return out  # an empty folder is taken as it is
    foreign = foreign_entries(out, kind)
    if not overwrite:
        raise InputError(text, "already exists (use --overwrite to replace it)")
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise InputError(text, f"holds {shown}, which a previous {kind} output of lfsynth did not write; refusing to replace the folder")
    return out


def foreign_entries(folder: str | os.PathLike, kind: str) -> list[str]:
    """Paths (relative to ``folder``) that are not part of a previous lfsynth output of ``kind``:
    everything when the folder has no marker of that kind."""
    folder = os.fspath(folder)
    entries = sorted(_walk(folder))
    marker = read_marker(folder)
    if marker is None or marker.get("kind") != kind:
        return [e for e in entries if e != MARKER]
    listed = set(marker.get("files", []))
    trees = tuple(f for f in listed if f.endswith("/"))
    return [e for e in entries if e != MARKER and e not in listed and not e.startswith(trees)]


def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of a folder lfsynth wrote, or None."""
    path = os.path.join(os.fspath(folder), MARKER)
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.loads(fh.read(1 << 20))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


def write_marker(folder: str | os.PathLike, kind: str, files: Iterable[str] | None = None) -> None:
    """Write the marker of a folder of ``kind``; ``files`` default: everything in it now."""
    from . import __version__

    folder = os.fspath(folder)
    names = sorted(_walk(folder)) if files is None else sorted(files)
    doc = {"kind": kind, "files": [n for n in names if n != MARKER], "lfsynth": __version__,
           "written": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    with open(os.path.join(folder, MARKER), "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)


def _walk(folder: str) -> Iterator[str]:
    for root, dirs, files in os.walk(folder):
        rel = os.path.relpath(root, folder)
        for name in files + [d for d in dirs if os.path.islink(os.path.join(root, d))]:
            yield name if rel == "." else f"{rel}/{name}".replace(os.sep, "/")
        if not files and not dirs and rel != ".":
            yield rel.replace(os.sep, "/") + "/"


def _same(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.exists(a) and os.path.samefile(a, b)
    except OSError:
        return False


def _inside(item: str, folder: str) -> bool:
    item, folder = os.path.realpath(item), os.path.realpath(folder)
    return os.path.commonpath([item, folder]) == folder


# ----- the lock ------------------------------------------------------------------------------
class OutputLock:
    """An advisory lock on ``OUT.lock`` held while ``OUT`` is written (see the module docstring).

    The lock file holds one line naming the holder (pid, host, command, start time), which the
    error of a second writer shows. Use as a context manager, or :meth:`acquire` /
    :meth:`release`.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self.lock = lock_path(self.path)
        self.fd: int | None = None

    def acquire(self) -> "OutputLock":
        """Take the lock; InputError naming the holder when another process has it."""
        for _ in range(10):  # the holder may remove the file between our open and our flock
            try:
                fd = os.open(self.lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise InputError(self.path, f"cannot create the lock file {self.lock}: {exc.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_holder(fd)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise InputError(self.path, f"is being written by another process ({holder or 'unknown'}); wait for it to finish or stop it") from None
                raise InputError(self.path, f"cannot lock {self.lock}: {exc.strerror}") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # the file we locked was removed by its previous holder: try again
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            started = _dt.datetime.now().isoformat(timespec="seconds")
            os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}, {_command()}, since {started}\n".encode("utf-8", "replace"))
            self.fd = fd
            return self
        raise InputError(self.path, f"cannot take the lock {self.lock} (it keeps being replaced)")

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        if self.fd is None:
            return
        try:
            os.unlink(self.lock)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_holder(fd: int) -> str:
    try:
        return os.pread(fd, 400, 0).decode("utf-8", "replace").strip()
    except OSError:
        return ""


def _command() -> str:
    argv = [os.path.basename(sys.argv[0])] + sys.argv[1:] if sys.argv and sys.argv[0] else ["python"]
    text = " ".join(argv)
    return text if len(text) <= 160 else text[:157] + "..."


# ----- writing beside and renaming -----------------------------------------------------------
@contextmanager
def atomic_output(dst: str | os.PathLike, *, overwrite: bool = False, kind: str | None = None, inputs: Iterable[str | os.PathLike] = ()) -> Iterator[Path]:
    """Yield ``dst.partial`` to write into; when the block completes it replaces ``dst``.

    ``kind`` None writes a file; a string writes a folder of that kind (created empty, given the
    marker when complete). The policy of :func:`check_output` applies and ``dst`` is locked
    throughout. On an exception the partial output is removed and ``dst`` is left as it was.
    """
    out = check_output(dst, inputs=inputs, overwrite=overwrite, kind=kind)
    with OutputLock(out):
        check_output(dst, inputs=inputs, overwrite=overwrite, kind=kind)  # again, now that we hold the lock
        tmp = Path(partial_path(out))
        _remove(tmp)
        if kind is not None:
            tmp.mkdir()
        try:
            yield tmp
            if kind is not None:
                write_marker(tmp, kind)
            replace(tmp, Path(out))
        except BaseException:
            _remove(tmp)
            raise


def replace(tmp: Path, dst: Path) -> None:
    """Move the finished ``tmp`` over ``dst``; a folder ``dst`` is swapped out, then removed."""
    if dst.is_dir() and not dst.is_symlink():
        old = dst.with_name(f"{dst.name}.old-{uuid.uuid4().hex[:8]}")
        dst.rename(old)
        tmp.rename(dst)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, dst)
    _fsync_folder(dst.parent)


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
