"""HDF5 files written so that a failed write cannot crash the process.

HDF5 cannot recover from a failed write (a full disk, a quota, a file size limit): closing the
file then fails half-way, and the second close that h5py attempts when the process exits
crashes it. lfsynth therefore writes every HDF5 file through a :class:`GuardedFile` (h5py's
``fileobj`` driver), which never reports a failure to the library but keeps it for the writer
to raise once the file is closed (:func:`h5_output`; the light-field writer uses
:class:`GuardedFile` and :func:`close_h5` directly). The output policy around it is
:mod:`lfsynth.core.outputs` (rule 7).
"""

from __future__ import annotations

import errno
import functools
import os
import signal
import stat
import threading
from contextlib import contextmanager

import h5py

from lfsynth.core.errors import InputError
from lfsynth.core.outputs import write_reason


class GuardedFile:
    """A file the HDF5 library writes through (h5py's ``fileobj`` driver) that never reports a
    failed write to the library.

    HDF5 cannot recover from a failed write: closing the file then fails half-way, and the
    second close that h5py attempts when the process exits crashes it (a segfault). Here the
    first failed write (ENOSPC, EDQUOT, EFBIG, EIO …) is kept in :attr:`error` (an OSError
    naming the file) and it and every later write are dropped as if done, so that the library
    stays consistent and closes the file; on disk the file holds what was written before the
    failure. Whoever writes checks :attr:`error` after each step (:func:`h5_output`,
    :class:`lfsynth.core.writer.LightFieldWriter`). Reads and writes go to explicit offsets
    (``pread``, ``pwrite``); once :meth:`close` d, writes are dropped and reads find nothing,
    so that a library that closes the file later (at exit) finds nothing to fail on either.

    Python code now runs inside the library's calls, so an exception that a signal handler
    raises there (Ctrl-C's KeyboardInterrupt, SIGTERM's) would reach the library as a failed
    write too: while a GuardedFile is open, such a signal is handed on until it is handled
    outside these calls (:func:`_handed_on`).

    Args:
        path: the file; opened without following a link or blocking on a FIFO, and refused
            unless it is a regular file.
        mode: ``"w"`` creates a new file (it must not exist), ``"r+"`` opens an existing one.
    """

    def __init__(self, path: str | os.PathLike, mode: str = "w"):
        self.path = os.fspath(path)
        self.error: OSError | None = None
        self.pos = 0
        flags = (
            os.O_RDWR
            | os.O_CLOEXEC
            | os.O_NOFOLLOW
            | os.O_NONBLOCK
            | (os.O_CREAT | os.O_EXCL if mode == "w" else 0)
        )
        self.fd: int | None = os.open(self.path, flags, 0o644)
        if not stat.S_ISREG(os.fstat(self.fd).st_mode):
            self.close()
            raise InputError(
                self.path, "is not a regular file; lfsynth writes HDF5 files only to regular files"
            )
        self._signals = _hand_signals_on()

    # the file-object methods h5py's driver calls
    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        if whence == os.SEEK_END:
            offset += self.pos if self.fd is None else os.fstat(self.fd).st_size
        elif whence == os.SEEK_CUR:
            offset += self.pos
        self.pos = offset
        return offset

    def tell(self) -> int:
        return self.pos

    def readinto(self, buffer) -> int:
        count = 0 if self.fd is None else os.preadv(self.fd, [buffer], self.pos)
        self.pos += count
        return count

    def read(self, size: int = -1) -> bytes:
        if self.fd is None:
            return b""
        if size is None or size < 0:
            size = max(0, os.fstat(self.fd).st_size - self.pos)
        data = os.pread(self.fd, size, self.pos)
        self.pos += len(data)
        return data

    def write(self, data) -> int:
        """Write all of ``data`` at the current position; after a failure, drop it."""
        view = memoryview(data).cast("B")
        start, size = self.pos, len(view)
        self.pos = start + size
        done = 0 if self.fd is not None else size
        try:
            while self.error is None and done < size:
                done += os.pwrite(self.fd, view[done:], start + done)
        except OSError as exc:
            self.error = OSError(exc.errno, exc.strerror, self.path)
        return size

    def truncate(self, size: int | None = None) -> int:
        """Truncate (or extend) the file; after a failure, do nothing."""
        size = self.pos if size is None else size
        if self.error is None and self.fd is not None:
            try:
                os.ftruncate(self.fd, size)
            except OSError as exc:
                self.error = OSError(exc.errno, exc.strerror, self.path)
        return size

    def flush(self) -> None:
        """Nothing is buffered here (:meth:`sync` makes the data durable)."""

    # for the writer
    def sync(self) -> None:
        """fsync; a failure is kept in :attr:`error` like a failed write."""
        if self.error is None and self.fd is not None:
            try:
                os.fsync(self.fd)
            except OSError as exc:
                self.error = OSError(exc.errno, exc.strerror, self.path)

    def fileno(self) -> int:
        return self.fd

    def close(self) -> None:
        """Close the file descriptor (idempotent)."""
        fd, self.fd = self.fd, None
        if fd is not None:
            os.close(fd)
        if getattr(self, "_signals", False):
            self._signals = False
            _hand_signals_on(release=True)


#: Signals whose Python handlers :func:`_hand_signals_on` wraps, and how many GuardedFiles are open.
_HANDED_ON = tuple(
    getattr(signal, name)
    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGALRM", "SIGUSR1", "SIGUSR2")
    if hasattr(signal, name)
)
_handing = {"open": 0, "saved": {}}


def _hand_signals_on(release: bool = False) -> bool:
    """Count a GuardedFile opened (or, ``release``, closed) in the main thread. Each opening
    wraps those Python handlers of :data:`_HANDED_ON` that are not wrapped yet with
    :func:`_handed_on` (a handler installed while a file is open, or left by a file that was
    never closed, is wrapped too); the last closing puts them back. False (nothing done) outside
    the main thread, where no handler runs."""
    if threading.current_thread() is not threading.main_thread():
        return False
    if release:
        _handing["open"] = max(0, _handing["open"] - 1)
        if _handing["open"] == 0:
            for sig, (handler, wrapper) in _handing["saved"].items():
                if signal.getsignal(sig) is wrapper:  # not replaced meanwhile
                    signal.signal(sig, handler)
            _handing["saved"] = {}
        return True
    _handing["open"] += 1
    for sig in _HANDED_ON:
        handler = signal.getsignal(sig)
        if callable(handler) and not _is_wrapper(handler):
            wrapper = functools.partial(_handed_on, handler)
            signal.signal(sig, wrapper)
            _handing["saved"][sig] = (handler, wrapper)
    return True


def _is_wrapper(handler) -> bool:
    return isinstance(handler, functools.partial) and handler.func is _handed_on


def _handed_on(handler, signum: int, frame) -> None:
    """Run ``handler``, unless the signal arrived inside a call of a :class:`GuardedFile` (the
    HDF5 library between): then send it again a moment later, from another thread (sent from
    here, it would be handled again at once, still inside), until the library has returned."""
    caller = frame
    while caller is not None:
        if caller.f_code.co_filename == __file__ and caller.f_code.co_qualname.startswith(
            "GuardedFile."
        ):
            again = threading.Timer(
                0.005, signal.pthread_kill, (threading.main_thread().ident, signum)
            )
            again.daemon = True
            again.start()
            return None
        caller = caller.f_back
    return handler(signum, frame)


@contextmanager
def h5_output(path: str | os.PathLike, mode: str = "w"):
    """An ``h5py.File`` at ``path`` written through a :class:`GuardedFile` (``mode`` ``"w"``: a
    new file, ``"r+"``: an existing one), closed when the block ends.

    A failed write raises its OSError (naming ``path``; errno ENOSPC …) once the file is closed,
    in place of whatever the block raised after it; nothing is written after the failure. Use it
    inside :func:`atomic_output`, which turns that error into one line naming the output.
    """
    guard = GuardedFile(path, mode)
    try:
        f = h5py.File(guard, mode)
    except BaseException:
        guard.close()
        raise
    try:
        yield f
    except BaseException:
        close_h5(f, guard)
        if guard.error is not None:
            raise guard.error from None
        raise
    close_h5(f, guard)
    if guard.error is not None:
        raise guard.error


def close_h5(f, guard: GuardedFile) -> None:
    """Close the h5py file ``f`` written through ``guard``, then ``guard``; never raises (a
    failed write is in ``guard.error``)."""
    try:
        if f is not None and f.id.valid:
            f.close()
    except Exception as exc:  # noqa: BLE001 - the library's words on a file it could not close
        if guard.error is None:
            guard.error = OSError(errno.EIO, write_reason(exc), guard.path)
    try:
        guard.close()
    except OSError as exc:
        if guard.error is None:
            guard.error = OSError(exc.errno, exc.strerror, guard.path)
