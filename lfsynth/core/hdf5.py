"""Reading untrusted HDF5 files: one-line errors, nothing outside the file, bounded work.

:func:`open_h5` is how every lfsynth reader opens an HDF5 file (lfsynth light fields, HCI 2013
``lf.h5``). Before the file is handed on, its whole structure is read once in a child process
with a time limit (:data:`lfsynth.core.limits.READ_TIMEOUT_S`), so a corrupt file that makes the
HDF5 library loop or crash costs a bounded time and gives one line. The structure must stay
inside the file:

* external links (``h5py.ExternalLink``) are refused, not followed;
* datasets with external raw storage (``H5Pset_external``) are refused;
* virtual datasets whose sources lie in another file are refused;
* soft links must resolve inside the file (a loop is refused);
* at most :data:`lfsynth.core.limits.MAX_HDF5_OBJECTS` objects, nested at most
  :data:`lfsynth.core.limits.MAX_HDF5_DEPTH` groups deep (the walk never descends further);
* every chunked dataset's chunk at most :func:`lfsynth.core.limits.max_chunk_bytes` before
  compression and no larger than the dataset in any axis, so reading one view decodes one
  bounded chunk.

The structure is walked once, in that bounded pass (:func:`check_structure`): no reader walks it
again.

:func:`file_errors` turns the HDF5 library's errors while data is read (a corrupt chunk) into
:class:`InputError` naming the file.
"""

from __future__ import annotations

import faulthandler
import functools
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import h5py

from lfsynth.core import limits
from lfsynth.core.errors import InputError

#: Read the structure in a child process first (bounded time, a crash stays in the child).
#: Library users who trust their files can set this to False.
SANDBOX = True


def open_h5(path: str | os.PathLike, mode: str = "r", *, sandbox: bool | None = None) -> h5py.File:
    """Open an HDF5 file for reading after checking its structure; every failure is one
    :class:`InputError` naming the file (see the module docstring).

    ``sandbox`` (default :data:`SANDBOX`): read the structure in a child process first, with a
    time limit. Files lfsynth has just written itself can skip it.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(path, "no such file")
    if os.path.isdir(path):
        raise InputError(path, "is a folder, expected an HDF5 file")
    try:
        if not h5py.is_hdf5(path):
            raise InputError(path, "not an HDF5 file")
    except OSError as exc:
        raise InputError(path, f"cannot read the file ({exc.strerror or exc})") from None
    in_child = SANDBOX if sandbox is None else sandbox
    if in_child:
        check_in_child(path)  # runs check_structure there: the structure is not walked twice
    try:
        f = h5py.File(path, mode)
    except OSError as exc:
        raise InputError(path, _open_problem(exc)) from None
    if not in_child:
        try:
            with file_errors(path):
                check_structure(f, path)
        except BaseException:
            f.close()
            raise
    return f


def _open_problem(exc: Exception) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if "truncated" in text.lower():
        return "truncated HDF5 file (incomplete copy or interrupted write)"
    if "lock" in text.lower():
        return f"cannot open HDF5 file: it is locked by another process ({text})"
    return f"cannot open HDF5 file ({text})"


def check_structure(f: h5py.File, path: str, *, thorough: bool = False) -> None:
    """Walk every link and object of ``f`` once, iteratively, without following links out of
    the file and without descending below :data:`lfsynth.core.limits.MAX_HDF5_DEPTH` groups.

    ``thorough`` (the child process of :func:`check_in_child`): also decode every attribute,
    dataspace, datatype and chunk index, what can loop or crash the library on a corrupt file.

    Raises:
        InputError: an external link, external storage, a virtual dataset with sources in
            another file, a soft link that does not resolve (or loops), too many objects, groups
            nested too deeply, a chunk too large (:func:`check_chunks`).
    """
    seen: set = set()
    count = 0
    stack: list[tuple[h5py.Group, int]] = [(f, 0)]  # (group, its depth: 0 for the root)
    _check_attributes(f, path, "/", thorough)
    while stack:
        group, depth = stack.pop()
        for name in group:
            count += 1
            if count > limits.MAX_HDF5_OBJECTS:
                raise InputError(
                    path,
                    f"holds more than {limits.MAX_HDF5_OBJECTS} HDF5 objects; not a light field",
                )
            where = f"{group.name.rstrip('/')}/{name}"
            if depth + 1 > limits.MAX_HDF5_DEPTH:
                at = where if len(where) <= 60 else where[:57] + "..."
                raise InputError(
                    path,
                    f"groups nested more than {limits.MAX_HDF5_DEPTH} levels deep (at "
                    f"{at}); not a light field",
                )
            obj = _member(group, name, path, where)
            if obj is None:
                continue  # a soft link: its target is walked where it is hard-linked
            key = hash(obj.id)
            if key in seen:
                continue
            seen.add(key)
            _check_attributes(obj, path, where, thorough)
            if isinstance(obj, h5py.Group):
                stack.append((obj, depth + 1))
            elif isinstance(obj, h5py.Dataset):
                _check_dataset(obj, path, where, thorough)


def _member(group: h5py.Group, name: str, path: str, where: str):
    """The object ``group[name]`` links to by a hard link; None for a soft link that resolves."""
    link = group.get(name, getlink=True)
    if isinstance(link, h5py.ExternalLink):
        raise InputError(
            path,
            f"{where} is an external link to {link.filename}:{link.path}; lfsynth does not "
            "follow links out of a file",
        )
    if isinstance(link, h5py.SoftLink):
        try:
            target = group.get(name)
        except (KeyError, RuntimeError, OSError, ValueError):
            target = None
        if target is None:
            raise InputError(
                path,
                f"{where} is a soft link to {link.path} that does not resolve (a loop or a "
                "dangling link)",
            )
        return None
    return group.get(name)


def _check_attributes(obj, path: str, where: str, thorough: bool = False) -> None:
    if len(obj.attrs) > 1000:
        raise InputError(path, f"{where} has {len(obj.attrs)} attributes; not a light field")
    if thorough:
        for key in obj.attrs:
            obj.attrs.get(key)


def _check_dataset(ds: h5py.Dataset, path: str, where: str, thorough: bool = False) -> None:
    plist = ds.id.get_create_plist()
    if plist.get_external_count() > 0:
        name = plist.get_external(0)[0].decode("utf-8", "replace")
        raise InputError(
            path,
            f"{where} stores its data in the external file {name}; lfsynth reads data from "
            "inside the file only",
        )
    if ds.is_virtual:
        for source in ds.virtual_sources():
            if source.file_name not in (".", "", os.path.basename(path)) and os.path.abspath(
                source.file_name
            ) != os.path.abspath(path):
                raise InputError(
                    path,
                    f"{where} is a virtual dataset with data in {source.file_name}; lfsynth "
                    "reads data from inside the file only",
                )
    check_chunks(ds, path, where)
    if thorough:
        ds.dtype  # noqa: B018 - decodes the datatype message
        if ds.chunks is not None:
            ds.id.get_num_chunks()  # walks the chunk index


def check_chunks(ds: h5py.Dataset, path: str, where: str) -> None:
    """InputError when a chunk of ``ds`` holds more than :func:`lfsynth.core.limits.max_chunk_bytes`
    before compression (chunk shape times the datatype's size in bytes) or is larger than the
    dataset's shape in any axis: reading one element decodes a whole chunk."""
    chunks = ds.chunks
    if chunks is None:
        return
    nbytes = math.prod(chunks) * ds.id.get_type().get_size()
    if nbytes > limits.max_chunk_bytes():
        raise InputError(
            path,
            f"{where} is stored in chunks {chunks} of {limits.byte_text(nbytes)} each, more "
            "than the "
            f"{limits.byte_text(limits.max_chunk_bytes())} lfsynth decodes at once (one "
            "image at --max-pixels); not a light field",
        )
    if nbytes > 1 << 28:  # a large chunk must also fit the memory there is
        limits.check_memory(path, nbytes, f"decoding one chunk of {where}")
    shape = ds.shape
    if len(shape) != len(chunks) or any(c > max(n, 1) for c, n in zip(chunks, shape)):
        raise InputError(
            path,
            f"{where} is stored in chunks {chunks} larger than the dataset's shape {shape}; "
            "not a light field",
        )


# ----- the child process -------------------------------------------------------------------------
def check_in_child(path: str, timeout_s: float | None = None) -> None:
    """Run :func:`check_structure` (thorough: every attribute and chunk index decoded) in a child
    process; InputError when it reports a problem, crashes or exceeds ``timeout_s``."""
    timeout_s = limits.READ_TIMEOUT_S if timeout_s is None else timeout_s
    if threading.active_count() == 1 and hasattr(os, "fork"):
        code, message = _forked(path, timeout_s)
    else:  # forking a threaded process can deadlock the child: start a fresh interpreter
        code, message = _spawned(path, timeout_s)
    if code == "timeout":
        raise InputError(
            path,
            f"reading the HDF5 structure did not finish within {timeout_s:g} s (a corrupt "
            "file?); raise the bound with --read-timeout",
        )
    if code == "crash":
        raise InputError(
            path, f"corrupt HDF5 file: reading its structure crashed the HDF5 library ({message})"
        )
    if code == "error":
        raise InputError(path, message)


def _child_main(path: str) -> tuple[str, str]:
    """What the child does: ``("ok", "")`` or ``("error", one-line problem)``."""
    try:
        with h5py.File(path, "r") as f:
            with file_errors(path):
                check_structure(f, path, thorough=True)
    except InputError as exc:
        return "error", exc.problem
    except OSError as exc:
        return "error", _open_problem(exc)
    except Exception as exc:  # noqa: BLE001 - whatever the library raises on a corrupt file
        return (
            "error",
            f"corrupt HDF5 file ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})",
        )
    return "ok", ""


def _forked(path: str, timeout_s: float) -> tuple[str, str]:
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        try:
            os.close(read_fd)
            faulthandler.disable()  # a crash is reported by the parent, in one line
            null = os.open(os.devnull, os.O_WRONLY)  # whatever a crashing library prints stays here
            os.dup2(null, 1)
            os.dup2(null, 2)
            code, message = _child_main(path)
            os.write(write_fd, f"{code}\n{message}".encode("utf-8", "replace")[:4000])
        finally:
            os._exit(0)
    os.close(write_fd)
    try:
        return _collect(pid, read_fd, timeout_s)
    finally:
        os.close(read_fd)


def _collect(pid: int, read_fd: int, timeout_s: float) -> tuple[str, str]:
    deadline = time.monotonic() + timeout_s
    chunks = []
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", ""
        ready, _, _ = select.select([read_fd], [], [], min(left, 0.5))
        if ready:
            data = os.read(read_fd, 4096)
            if data:
                chunks.append(data)
                continue
            break  # end of file: the child has finished writing
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        return "crash", f"signal {signal.Signals(os.WTERMSIG(status)).name}"
    text = b"".join(chunks).decode("utf-8", "replace")
    code, _, message = text.partition("\n")
    return (code, message) if code in ("ok", "error") else ("crash", "no report")


def _spawned(path: str, timeout_s: float) -> tuple[str, str]:
    try:
        code = (
            "import sys; from lfsynth.core.hdf5 import _child_main; "
            "print(*_child_main(sys.argv[1]), sep='\\n')"
        )
        bounds = {
            "LFSYNTH_MAX_PIXELS": limits.MAX_PIXELS,
            "LFSYNTH_MAX_VIEWS": limits.MAX_VIEWS,
            "LFSYNTH_MAX_TOTAL_PIXELS": limits.MAX_TOTAL_PIXELS,
        }
        env = {
            **os.environ,
            **{key: str(value) for key, value in bounds.items()},
        }  # this process's bounds (--max-pixels …), not the defaults
        run = subprocess.run(
            [sys.executable, "-c", code, path],
            capture_output=True,
            timeout=timeout_s,
            text=True,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return "timeout", ""
    if run.returncode < 0:
        return "crash", f"signal {signal.Signals(-run.returncode).name}"
    code, _, message = run.stdout.partition("\n")
    return (code, message.strip()) if code in ("ok", "error") else ("crash", "no report")


# ----- errors while data is read -----------------------------------------------------------------
def attr_text(value) -> str | None:
    """An HDF5 attribute as text (h5py gives ``str`` or ``bytes``); None when it is not text."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return value if isinstance(value, str) else None


def is_library_error(exc: BaseException) -> bool:
    """True for the exceptions h5py raises on a corrupt or malformed file."""
    if isinstance(exc, (OSError, RuntimeError)):
        return True
    return isinstance(exc, (KeyError, ValueError, TypeError)) and "synchronously" in str(exc)


@contextmanager
def file_errors(path: str) -> Iterator[None]:
    """Turn the HDF5 library's errors inside the block into one-line InputErrors naming ``path``."""
    try:
        yield
    except InputError:
        raise
    except RecursionError:
        raise InputError(path, "HDF5 structure nested too deeply (a corrupt file?)") from None
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        if not is_library_error(exc):
            raise
        raise InputError(path, f"corrupt HDF5 file ({library_message(exc)})") from None


def library_message(exc: BaseException) -> str:
    """The first line of an HDF5 library error, for a one-line message."""
    return str(exc).strip("'\"").splitlines()[0] if str(exc) else type(exc).__name__


def guarded(method):
    """Decorator for reader methods of objects with a ``path``: library errors become InputError."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with file_errors(self.path):
            return method(self, *args, **kwargs)

    return wrapper
