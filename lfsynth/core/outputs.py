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
6. Only regular files (and lfsynth's folders) are written or replaced: an output, ``OUT.partial``
   or ``OUT.lock`` that is a device, a FIFO, a socket or a symbolic link is refused, with or
   without ``overwrite``, without being opened (so nothing blocks on a FIFO or writes through a
   link); ``OUT.partial`` and ``OUT.lock`` must also have no other name (a hard link).
7. A write that fails (a full disk, a quota, a file size limit, an I/O error) ends the command
   with one line naming the output (:class:`WriteFailed`); the partial output is removed (a
   light field's ``OUT.partial`` is kept when it can be resumed, :mod:`lfsynth.core.writer`). HDF5
   files are written through :mod:`lfsynth.core.h5write`, so that the HDF5 library never sees a
   failed write, which leaves it unable to close the file and crashes the process.
"""

from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import json
import os
import re
import shutil
import socket
import stat
import sys
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from lfsynth.core import __version__
from lfsynth.core.errors import InputError

#: Name of the marker file in every folder lfsynth writes.
MARKER = ".lfsynth-output"

#: errno values of a write that failed for want of room: a full disk, a quota, a size limit.
NO_ROOM = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


class WriteFailed(InputError):
    """Writing the output ``path`` failed: ``reason`` (e.g. "no space left on device") and
    ``outcome``, what is left (the partial output removed, or kept for a resume)."""

    def __init__(self, path: str | os.PathLike, reason: str, outcome: str):
        self.reason = reason
        self.outcome = outcome
        super().__init__(path, f"{reason} while writing; {outcome}")


def write_reason(exc: BaseException) -> str:
    """The one-line reason of a failed write, e.g. ``"no space left on device"``."""
    if isinstance(exc, OSError) and exc.errno:
        text = os.strerror(exc.errno)
    else:
        text = (str(exc).splitlines() or [type(exc).__name__])[0]
    return text[:1].lower() + text[1:]


def removed_outcome(path: str | os.PathLike) -> str:
    """The outcome of a failed write whose partial output was removed."""
    old = os.path.lexists(os.fspath(path))
    return "the partial output was removed" + (
        " and the existing output is unchanged" if old else ""
    )


def partial_path(path: str | os.PathLike) -> str:
    """The temporary name an output is written under until it is complete."""
    return os.fspath(path) + ".partial"


def lock_path(path: str | os.PathLike) -> str:
    """The lock file held while ``path`` is written."""
    return os.fspath(path) + ".lock"


# ----- the policy ----------------------------------------------------------------------------
def check_output(
    path: str | os.PathLike,
    *,
    inputs: Iterable[str | os.PathLike] = (),
    overwrite: bool = False,
    kind: str | None = None,
) -> str:
    """Check that ``path`` may be written; returns it as an absolute path.

    Args:
        inputs: the files and folders the command reads; the output may not be one of them or
            hold one of them.
        overwrite: an existing output may be replaced (within rules 2 and 4 of the module).
        kind: None for a file output, else the kind of folder (e.g. ``"hci2016"``) written.

    Raises:
        InputError: the output exists (and ``overwrite`` is False), is an input or holds one,
            is a folder where a file is written (or the reverse), holds files that are not a
            previous output of ``kind``, or its parent folder does not exist; the output,
            ``OUT.partial`` or ``OUT.lock`` is a device, FIFO, socket or link (rule 6).
    """
    text = os.fspath(path)
    if not text:
        raise InputError("-o", "the output path is empty")
    out = os.path.abspath(text)
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise InputError(
            text,
            "output folder does not exist"
            if not os.path.exists(parent)
            else "the output's parent is not a folder",
        )
    for item in inputs:
        if item is None:
            continue
        source = os.fspath(item)
        if not os.path.exists(source):
            continue
        if _same(out, source):
            raise InputError(
                text, f"is also an input of this command ({source}); write the output elsewhere"
            )
        if os.path.isdir(out) and _inside(source, out):
            raise InputError(
                text,
                f"holds the input {source}, which replacing the folder would delete; write "
                "the output elsewhere",
            )
    _check_existing(out, text, overwrite, kind)
    check_companion(partial_path(out), "folder" if kind is not None else "file", "a partial output")
    check_companion(lock_path(out), "file", "a lock file")
    return out


def _check_existing(out: str, text: str, overwrite: bool, kind: str | None) -> None:
    """Rules 1, 4 and 6 for an output that exists (nothing for one that does not)."""
    try:
        st = os.lstat(out)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise InputError(
            text,
            f"is {node_kind(out, st)}; lfsynth never writes through or replaces a link, "
            "with or without --overwrite (write to its target or elsewhere)",
        )
    if not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
        raise InputError(
            text,
            f"is {node_kind(out, st)}, not a regular file; lfsynth never writes to or "
            "replaces one, with or without --overwrite",
        )
    if kind is None:
        if stat.S_ISDIR(st.st_mode):
            raise InputError(text, "is a folder; the output is a file")
        if not overwrite:
            raise InputError(text, "already exists (use --overwrite to replace it)")
        return
    if not stat.S_ISDIR(st.st_mode):
        raise InputError(text, f"exists and is not a folder; the output is a {kind} folder")
    if not os.listdir(out):
        return  # an empty folder is taken as it is
    foreign = foreign_entries(out, kind)
    if not overwrite:
        raise InputError(text, "already exists (use --overwrite to replace it)")
    if foreign:
        shown = ", ".join(foreign[:3]) + (
            f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        )
        raise InputError(
            text,
            f"holds {shown}, which a previous {kind} output of lfsynth did not write; "
            "refusing to replace the folder",
        )


def check_companion(path: str, expected: str, role: str) -> None:
    """Rule 6 for ``OUT.partial`` and ``OUT.lock``: absent, or a ``"file"`` (regular, no other
    name) or a ``"folder"`` (a real one) that lfsynth left there; anything else is refused
    without being opened.

    Raises:
        InputError: naming ``path``: a device, FIFO, socket, link, or the wrong kind of entry.
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if expected == "folder" and stat.S_ISDIR(st.st_mode):
        return
    if expected == "file" and stat.S_ISREG(st.st_mode) and st.st_nlink == 1:
        return
    what = node_kind(path, st)
    if stat.S_ISREG(st.st_mode) and st.st_nlink > 1:
        what = f"a file with {st.st_nlink - 1} other name(s) (hard links)"
    raise InputError(
        path,
        f"is {what}, not {role} that lfsynth left; lfsynth neither opens nor removes it "
        "(remove it, then run again)",
    )


def node_kind(path: str, st: os.stat_result | None = None) -> str:
    """What a directory entry is, for messages: "a FIFO (named pipe)", "a character device" …
    (``st``: its ``lstat``)."""
    st = os.lstat(path) if st is None else st
    mode = st.st_mode
    if stat.S_ISLNK(mode):
        try:
            return f"a symbolic link (to {os.readlink(path)})"
        except OSError:
            return "a symbolic link"
    for test, name in (
        (stat.S_ISREG, "a regular file"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "a special file"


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
    folder = os.fspath(folder)
    names = sorted(_walk(folder)) if files is None else sorted(files)
    doc = {
        "kind": kind,
        "files": [n for n in names if n != MARKER],
        "lfsynth": __version__,
        "written": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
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

    def acquire(self) -> OutputLock:
        """Take the lock; InputError naming the holder when another process has it, or naming
        ``OUT.lock`` when it is not a lock file (rule 6 of the module: never opened then)."""
        for _ in range(10):  # the holder may remove the file between our open and our flock
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_holder(fd)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise InputError(
                        self.path,
                        f"is being written by another process ({holder or 'unknown'}); wait "
                        "for it to finish or stop it",
                    ) from None
                raise InputError(self.path, f"cannot lock {self.lock}: {exc.strerror}") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # the file we locked was removed by its previous holder: try again
                os.close(fd)
                continue
            self.fd = fd
            self._write_holder()
            return self
        raise InputError(self.path, f"cannot take the lock {self.lock} (it keeps being replaced)")

    def _open(self) -> int:
        """Open (or create) ``OUT.lock`` without following a link or blocking on a FIFO; a
        file descriptor of a regular file with no other name."""
        check_companion(self.lock, "file", "a lock file")
        try:
            fd = os.open(
                self.lock,
                os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK,
                0o644,
            )
        except OSError as exc:
            if exc.errno == errno.ELOOP:  # a link put there since the check
                check_companion(self.lock, "file", "a lock file")
            raise InputError(
                self.path, f"cannot create the lock file {self.lock}: {exc.strerror}"
            ) from None
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:  # replaced since the check
            os.close(fd)
            check_companion(self.lock, "file", "a lock file")
            raise InputError(
                self.lock, "changed while it was opened; not a lock file that lfsynth left there"
            )
        return fd

    def _write_holder(self) -> None:
        """Write the holder line; WriteFailed (lock released) when the disk is full."""
        started = _dt.datetime.now().isoformat(timespec="seconds")
        line = (
            f"pid {os.getpid()} on {socket.gethostname()}, {_command()}, since {started}\n".encode(
                "utf-8", "replace"
            )
        )
        try:
            os.ftruncate(self.fd, 0)
            os.write(self.fd, line)
        except OSError as exc:
            self.release()
            raise WriteFailed(
                self.path,
                write_reason(exc),
                f"the lock file {self.lock} could not be written; nothing was written",
            ) from None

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

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_holder(fd: int) -> str:
    try:
        return os.pread(fd, 400, 0).decode("utf-8", "replace").strip()
    except OSError:
        return ""


def _command() -> str:
    argv = (
        [os.path.basename(sys.argv[0])] + sys.argv[1:] if sys.argv and sys.argv[0] else ["python"]
    )
    text = " ".join(argv)
    return text if len(text) <= 160 else text[:157] + "..."


# ----- writing beside and renaming -----------------------------------------------------------
@contextmanager
def atomic_output(
    dst: str | os.PathLike,
    *,
    overwrite: bool = False,
    kind: str | None = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Iterator[Path]:
    """Yield ``dst.partial`` to write into; when the block completes it replaces ``dst``.

    ``kind`` None writes a file; a string writes a folder of that kind (created empty, given the
    marker when complete). The policy of :func:`check_output` applies and ``dst`` is locked
    throughout. On an exception the partial output is removed and ``dst`` is left as it was; a
    failed write (rule 7 of the module) becomes one :class:`WriteFailed` naming ``dst``.
    """
    out = check_output(dst, inputs=inputs, overwrite=overwrite, kind=kind)
    with OutputLock(out):
        check_output(
            dst, inputs=inputs, overwrite=overwrite, kind=kind
        )  # again, now that we hold the lock
        tmp = Path(partial_path(out))
        try:
            _remove(tmp)  # what an interrupted run left (check_output vouched for what it is)
            if kind is not None:
                tmp.mkdir()
            yield tmp
            if kind is not None:
                write_marker(tmp, kind)
            elif tmp.is_file():
                _fsync_file(tmp)  # a write the file system accepted but cannot store fails here
            replace(tmp, Path(out))
        except BaseException as exc:
            _remove(tmp)
            failure = _write_failure(exc, tmp, out)
            if failure is None:
                raise
            raise failure from None


def _write_failure(exc: BaseException, tmp: Path, out: str) -> WriteFailed | None:
    """The one-line error of ``exc``, raised while ``tmp`` (the partial ``out``) was written, when
    it is a failed write: an errno of :data:`NO_ROOM` anywhere, any OSError naming a file in
    ``tmp``, a :class:`WriteFailed` of a file in it (a light field inside a folder output) or
    another InputError naming one (a writer that could not write it: no input lies there).
    None for anything else (bad input, an interruption, a bug)."""
    if isinstance(exc, WriteFailed):
        return (
            WriteFailed(out, exc.reason, removed_outcome(out)) if _within(exc.path, tmp) else None
        )
    if isinstance(exc, InputError):
        return (
            WriteFailed(out, _errno_less_reason(OSError(exc.problem), tmp), removed_outcome(out))
            if _within(exc.path, tmp)
            else None
        )
    code = getattr(exc, "errno", None) if isinstance(exc, OSError) else None
    code = code or _hdf5_errno(exc)
    if code in NO_ROOM:
        return WriteFailed(out, write_reason(OSError(code, "")), removed_outcome(out))
    if not isinstance(exc, OSError):
        return None
    named = [
        os.fsdecode(n)
        for n in (exc.filename, exc.filename2)
        if isinstance(n, (str, bytes, os.PathLike))
    ]
    if any(_within(n, tmp) for n in named):
        return WriteFailed(out, write_reason(exc), removed_outcome(out))
    return None


def _hdf5_errno(exc: BaseException) -> int | None:
    """The errno an error of the HDF5 library quotes in its text (``errno = 28``), if any."""
    if not isinstance(exc, (OSError, RuntimeError)):
        return None
    found = re.search(r"errno = (\d+)", str(exc))
    return int(found.group(1)) if found else None


def _errno_less_reason(exc: OSError, tmp: Path) -> str:
    """The reason of a failed write reported without an errno: "no space left on device" when
    the file system has (almost) nothing left, else the library's words, relative to ``tmp``."""
    try:
        st = os.statvfs(tmp.parent)
        if st.f_bavail * st.f_frsize < (1 << 20):
            return write_reason(OSError(errno.ENOSPC, ""))
    except OSError:
        pass
    text = str(exc).replace(os.fspath(tmp) + os.sep, "").replace(os.fspath(tmp), tmp.name)
    return write_reason(OSError(text))


def _within(path: str | os.PathLike, folder: Path) -> bool:
    path, folder = os.path.abspath(os.fspath(path)), os.fspath(folder)
    return path == folder or path.startswith(folder + os.sep)


def _fsync_file(path: Path) -> None:
    """fsync ``path``; an OSError naming it when the file system cannot store what it accepted."""
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK)
    try:
        os.fsync(fd)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, os.fspath(path)) from None
    finally:
        os.close(fd)


def replace(tmp: Path, dst: Path) -> None:
    """Move the finished ``tmp`` over ``dst``; a folder ``dst`` is swapped out, then removed (and
    moved back when ``tmp`` cannot take its place)."""
    if dst.is_dir() and not dst.is_symlink():
        old = dst.with_name(f"{dst.name}.old-{uuid.uuid4().hex[:8]}")
        dst.rename(old)
        try:
            tmp.rename(dst)
        except BaseException:
            old.rename(dst)
            raise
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
