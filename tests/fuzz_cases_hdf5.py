"""Fuzz cases of the second hardening pass: HDF5 structure and data (issue 29, items 6, 7, 10).

Corrupt chunks of ``/views`` (the gzip stream broken; a raw chunk failing its Fletcher-32
checksum), groups nested 40 and 2000 levels deep, and chunk shapes far beyond the data on
``/views``, on a GT dataset and on an HCI 2013 ``LF``. ``validate`` must call each of them
invalid (exit 1 or 2); a command that reads the damaged data must fail in one line.
"""

from __future__ import annotations

import functools
import itertools
import math
import shutil
import zlib
from pathlib import Path

import h5py
from helpers_fuzz import Case, h5_commands

KIND = "hdf5 structure"


def _copy(src: Path, dst: Path, edit=None) -> Path:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dst)
    if edit is not None:
        with h5py.File(dst, "r+") as f:
            edit(f)
    return dst


def corrupt_chunk(path: Path, dataset: str, coord: tuple) -> Path:
    """Invert 8 bytes in the middle of the stored chunk of ``dataset`` at ``coord``."""
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info_by_coord(coord)
    data = bytearray(path.read_bytes())
    middle = info.byte_offset + info.size // 2
    data[middle : middle + 8] = bytes(b ^ 0xFF for b in data[middle : middle + 8])
    path.write_bytes(bytes(data))
    return path


def stored_again(name: str, write: bool = True, **create):
    """An edit writing dataset ``name`` again with other storage (``create``: h5py options; its
    chunks by default), its data too unless not ``write``."""

    def edit(f):
        old = f[name]
        data, attrs = old[()], dict(old.attrs)
        options = {"chunks": old.chunks, **create}
        del f[name]
        new = f.create_dataset(name, shape=data.shape, dtype=data.dtype, **options)
        if write:
            new[...] = data
        new.attrs.update(attrs)

    return edit


def nested(depth: int):
    """An edit adding ``depth`` groups, each inside the one before."""

    def edit(f):
        g = f
        for i in range(depth):
            g = g.create_group(f"g{i}")

    return edit


def _huge_chunks(name: str, chunks: tuple):
    """An edit storing dataset ``name`` again (resizable, so h5py allows any chunk shape) in gzip
    chunks of shape ``chunks``, every chunk of it written as zeros (compressed once, ~1000:1)."""

    def edit(f):
        old = f[name]
        shape, dtype, attrs = old.shape, old.dtype, dict(old.attrs)
        del f[name]
        new = f.create_dataset(
            name,
            shape=shape,
            dtype=dtype,
            chunks=chunks,
            maxshape=(None,) * len(shape),
            compression="gzip",
        )
        new.attrs.update(attrs)
        blob = _zeros_deflated(math.prod(chunks) * dtype.itemsize)
        for offset in itertools.product(*(range(0, n, c) for n, c in zip(shape, chunks))):
            new.id.write_direct_chunk(offset, blob)

    return edit


@functools.lru_cache(maxsize=4)
def _zeros_deflated(nbytes: int) -> bytes:
    """``nbytes`` zero bytes as a zlib stream (HDF5's gzip filter), compressed 1 MiB at a time."""
    z = zlib.compressobj(9, zlib.DEFLATED, 15, 9, zlib.Z_RLE)
    block = bytes(1 << 20)
    parts = [z.compress(block) for _ in range(nbytes >> 20)]
    parts += [z.compress(bytes(nbytes & ((1 << 20) - 1))), z.flush()]
    return b"".join(parts)


def _inputs(root: Path, base: dict) -> list[tuple[str, Path, tuple]]:
    """``(name, file, commands that read the damaged part)``."""
    h5 = base["h5"]
    views = corrupt_chunk(_copy(h5, root / "views_gzip.h5"), "views", (1, 1, 0, 0, 0))
    fletcher = _copy(
        h5,
        root / "views_fletcher.h5",
        stored_again("views", chunks=(1, 1, 24, 32, 3), fletcher32=True),
    )
    corrupt_chunk(fletcher, "views", (2, 0, 0, 0, 0))
    gt = corrupt_chunk(
        _copy(h5, root / "gt_gzip.h5"), "gt/disparity", (1, 1, 0, 0)
    )  # the reference view: info reads it
    every = ("info", "validate", "export", "estimate")
    return [
        ("views chunk that fails to decompress", views, ("validate", "export", "estimate")),
        ("views chunk that fails Fletcher-32", fletcher, ("validate", "export", "estimate")),
        (
            "gt disparity chunk that fails to decompress",
            gt,
            ("info", "validate", "export"),
        ),  # estimate reads no GT
        ("2000 nested groups", _copy(h5, root / "deep2000.h5", nested(2000)), every + ("preview",)),
        ("40 nested groups", _copy(h5, root / "deep40.h5", nested(40)), every),
        (
            "views chunks 4096 square (48 MiB, larger than the views)",
            _copy(h5, root / "views_chunks.h5", _huge_chunks("views", (1, 1, 4096, 4096, 3))),
            every,
        ),
        (
            "views chunks 8192 square (192 MiB)",
            _copy(h5, root / "views_chunks_huge.h5", _huge_chunks("views", (1, 1, 8192, 8192, 3))),
            every,
        ),
        (
            "gt disparity chunks 16384 square (1 GiB)",
            _copy(h5, root / "gt_chunks.h5", _huge_chunks("gt/disparity", (1, 1, 16384, 16384))),
            every,
        ),
    ]


def cases(root: Path, base: dict) -> list[Case]:
    """The cases of this class, their inputs written under ``root`` (``base``: the corpus's
    small valid inputs, :func:`helpers_fuzz.base_inputs`)."""
    out = []
    for i, (name, path, reading) in enumerate(_inputs(root / "in", base)):
        folder = root / "out" / f"{i:02d}"
        folder.mkdir(parents=True, exist_ok=True)
        for command, argv, outputs in h5_commands(
            path, folder, ("info", "validate", "export", "estimate", "preview")
        ):
            if command == "preview" and command not in reading:
                continue
            validate = command == "validate"
            out.append(
                Case(
                    KIND,
                    f"{name} / {command}",
                    argv,
                    [str(path)],
                    [str(o) for o in outputs],
                    must_fail=command in reading,
                    allowed=(1, 2) if validate else (0, 2),
                )
            )
    out += _hci2013_structure_cases(root, base)
    return out


def _hci2013_structure_cases(root: Path, base: dict) -> list[Case]:
    """``import --format hci2013`` of an ``lf.h5`` nested too deeply or chunked beyond its
    images."""
    src = base["hci2013"]
    files = [
        ("HCI 2013 with 2000 nested groups", _copy(src, root / "in" / "h13_deep.h5", nested(2000))),
        (
            "HCI 2013 LF chunks 2048 square",
            _copy(src, root / "in" / "h13_chunks.h5", _huge_chunks("LF", (1, 1, 2048, 2048, 3))),
        ),
        (
            "HCI 2013 GT_DEPTH chunks 16384 square",
            _copy(
                src,
                root / "in" / "h13_gt_chunks.h5",
                _huge_chunks("GT_DEPTH", (1, 1, 16384, 16384)),
            ),
        ),
    ]
    out = []
    for i, (name, path) in enumerate(files):
        target = root / "out" / f"h13_{i}.h5"
        out.append(
            Case(
                KIND,
                f"{name} / import",
                ["import", str(path), "--format", "hci2013", "-o", str(target)],
                [str(path)],
                [str(target)],
                must_fail=True,
            )
        )
    return out
