"""Atomic outputs for exporters: build beside the destination, rename when complete."""
from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from ..errors import InputError


@contextmanager
def atomic_output(dst: str | os.PathLike, overwrite: bool, folder: bool) -> Iterator[Path]:
    """Yield ``dst + ".partial"`` to write into; on success it replaces ``dst``.

    ``folder`` picks a directory (created empty) or a single file. On an exception the partial
    output is removed and ``dst`` is left as it was. Raises InputError when ``dst`` exists and
    ``overwrite`` is False.
    """
    dst = Path(dst)
    if dst.exists() and not overwrite:
        raise InputError(dst, "already exists (use --overwrite to replace it)")
    tmp = dst.with_name(dst.name + ".partial")
    _remove(tmp)
    if folder:
        tmp.mkdir(parents=True)
    else:
        tmp.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield tmp
    except BaseException:
        _remove(tmp)
        raise
    _remove(dst)
    tmp.rename(dst)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
