"""HDF5 structure and data a hostile file can abuse (issue 29, items 6, 7 and 10): corrupt chunks
that ``validate`` must decode and list, groups nested without end, chunks of unbounded size.

Every reader opens HDF5 through :func:`lfsynth.core.hdf5.open_h5`, whose one bounded pass over the
structure (:func:`lfsynth.core.hdf5.check_structure`) refuses too deep nesting and too large chunks
before any data is read.
"""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from fuzz_cases_hdf5 import corrupt_chunk, nested, stored_again
from fuzz_corpus import edited_copy

from lfsynth import CameraGrid, InputError
from lfsynth.cli.main import main
from lfsynth.core import hdf5, limits
from lfsynth.core.lightfield import LightField
from lfsynth.core.validate import validate
from lfsynth.interop import export_lightfield
from lfsynth.simulation.testpattern import write_test_pattern


@pytest.fixture(scope="module")
def plates(tmp_path_factory) -> Path:
    """A valid 3x3-view light field of 24x32 px with per-view GT (written once)."""
    path = tmp_path_factory.mktemp("plates") / "plates.h5"
    write_test_pattern(
        str(path),
        CameraGrid(grid=(3, 3), resolution=(24, 32), baseline_m=(0.01, 0.01), focus_distance_m=2.0),
    )
    return path


def run(argv, capsys) -> tuple[int, list[str], str]:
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


def readers(path: Path, out: Path) -> dict[str, list]:
    """argv of every command that reads an lfsynth file."""
    return {
        "info": ["info", path],
        "validate": ["validate", path],
        "export": ["export", path, "--format", "hci2016", out / "hci"],
        "estimate": ["estimate", path, "--method", "st", "-o", out / "d.pfm"],
        "preview": ["preview", path, "-o", out / "sheet.png"],
    }


# ----- item 6: validate decodes every chunk it calls valid -------------------------------------
@pytest.mark.parametrize(
    "dataset, coord, fletcher",
    [
        ("views", (1, 1, 0, 0, 0), False),  # gzip stream broken: decompression fails
        ("views", (2, 0, 0, 0, 0), True),  # stored raw with Fletcher-32: the checksum fails
        ("gt/edges", (0, 2, 0, 0), True),  # a GT dataset no pixel check reads
    ],
)
def test_validate_lists_a_chunk_that_cannot_be_decoded(
    plates, tmp_path, capsys, dataset, coord, fletcher
):
    bad = edited_copy(
        plates,
        tmp_path / "bad.h5",
        stored_again(dataset, fletcher32=True) if fletcher else lambda f: None,
    )
    assert validate(bad) == []
    corrupt_chunk(bad, dataset, coord)
    problems = validate(bad)
    view = f"view {coord[:2]}"
    assert len(problems) == 1 and problems[0].startswith(f"/{dataset} {view}: corrupt chunk"), (
        problems
    )
    code, lines, out = run(["validate", bad], capsys)
    assert code == 1 and f"/{dataset} {view}: corrupt chunk" in out and not lines


def test_validate_decodes_one_view_at_a_time_and_reports_progress(plates, monkeypatch):
    """Every view of /views and of each per-view GT dataset is read once, as one [Y, X, ...]
    image, with progress after each view."""
    reads = []
    original = h5py.Dataset.__getitem__

    def spy(self, index):
        out = original(self, index)
        if self.ndim >= 4 and isinstance(out, np.ndarray):
            reads.append((self.name, out.shape))
        return out

    monkeypatch.setattr(h5py.Dataset, "__getitem__", spy)
    steps = []
    assert validate(plates, progress=steps.append) == []
    assert steps == list(range(1, 10))
    views = [shape for name, shape in reads if name == "/views"]
    assert views == [(24, 32, 3)] * 9
    assert all(
        shape[:2] == (24, 32) for name, shape in reads if not name.startswith("/camera/")
    )  # K, poses: [V, H, 4, 4]
    with h5py.File(plates) as f:
        per_view = [n for n, ds in f["gt"].items() if ds.ndim >= 4]
    for name in per_view:
        assert sum(1 for n, _ in reads if n == f"/gt/{name}") == 9, name


# ----- item 7: nesting depth ---------------------------------------------------------------------
@pytest.mark.parametrize("depth", [40, 2000])
def test_deep_nesting_is_refused_quickly_by_every_reader(plates, tmp_path, capsys, depth):
    deep = edited_copy(plates, tmp_path / "deep.h5", nested(depth))
    for command, argv in readers(deep, tmp_path).items():
        t0 = time.perf_counter()
        code, lines, _ = run(argv, capsys)
        assert code == 2 and time.perf_counter() - t0 < 5, (command, code, lines)
        assert len(lines) == 1 and lines[0].startswith(
            f"lfsynth: error: {deep}: groups nested more than 32 levels deep"
        ), lines
    assert not any(tmp_path.glob("hci*")) and not (tmp_path / "d.pfm").exists()


def test_hci2013_import_refuses_deep_nesting(plates, tmp_path, capsys):
    with LightField(plates) as lf:
        src = Path(export_lightfield(lf, "hci2013", tmp_path / "lf.h5"))
    with h5py.File(src, "r+") as f:
        nested(100)(f)
    code, lines, _ = run(["import", src, "--format", "hci2013", "-o", tmp_path / "out.h5"], capsys)
    assert code == 2 and "nested more than 32 levels" in lines[0] and len(lines) == 1
    assert not (tmp_path / "out.h5").exists()


def test_nesting_up_to_the_bound_is_read(plates, tmp_path):
    """Objects at depth MAX_HDF5_DEPTH (a group 31 deep holding a dataset) are fine, one level
    more is not."""

    def at_depth(levels):
        def edit(f):
            nested(levels - 1)(f)
            f["/".join(f"g{i}" for i in range(levels - 1)) + "/data"] = np.zeros(3)

        return edit

    ok = edited_copy(plates, tmp_path / "ok.h5", at_depth(limits.MAX_HDF5_DEPTH))
    with LightField(ok) as lf:
        assert lf.shape[:2] == (3, 3)
    too_deep = edited_copy(plates, tmp_path / "deep.h5", at_depth(limits.MAX_HDF5_DEPTH + 1))
    with pytest.raises(InputError, match="nested more than 32 levels deep"):
        LightField(too_deep)


def test_the_walk_never_descends_below_the_bound(plates, tmp_path, monkeypatch):
    deep = edited_copy(plates, tmp_path / "deep.h5", nested(2000))
    listed = []
    original = h5py.Group.__iter__
    monkeypatch.setattr(
        h5py.Group, "__iter__", lambda self: (listed.append(self.name), original(self))[1]
    )
    with h5py.File(deep) as f, pytest.raises(InputError, match="nested more than 32"):
        hdf5.check_structure(f, str(deep))
    assert max(name.count("/") for name in listed if name != "/") <= limits.MAX_HDF5_DEPTH


def test_the_structure_is_walked_once_in_the_bounded_pass(plates, monkeypatch):
    """No recursive walk of the library (visit/visititems: 2000 nested groups took 28 s) and, after
    the child's pass, no second walk in the reader's process."""

    def refused(*args, **kwargs):
        raise AssertionError("an unbounded walk of the HDF5 structure")

    monkeypatch.setattr(
        hdf5.threading, "active_count", lambda: 1
    )  # fork, so the child sees the patches
    monkeypatch.setattr(h5py.Group, "visititems", refused)
    monkeypatch.setattr(h5py.Group, "visit", refused)
    walks = []
    original = hdf5.check_structure
    monkeypatch.setattr(
        hdf5, "check_structure", lambda *a, **k: (walks.append(1), original(*a, **k))[1]
    )
    hdf5.open_h5(plates, sandbox=True).close()
    assert walks == []  # walked in the child only
    hdf5.open_h5(plates, sandbox=False).close()
    assert walks == [1]


# ----- item 10: chunk shapes ---------------------------------------------------------------------
def rechunked(name: str, chunks: tuple, write: bool = True):
    """An edit storing ``name`` again (resizable, so any chunk shape is allowed) with ``chunks``."""
    return stored_again(
        name, write, maxshape=(None,) * len(chunks), chunks=chunks, compression="gzip"
    )


def test_chunks_larger_than_the_dataset_are_refused_by_every_reader(plates, tmp_path, capsys):
    bad = edited_copy(plates, tmp_path / "chunky.h5", rechunked("gt/disparity", (1, 1, 256, 256)))
    for command, argv in readers(bad, tmp_path).items():
        code, lines, _ = run(argv, capsys)
        assert code == 2, (command, lines)
        assert len(lines) == 1 and lines[0].startswith(
            f"lfsynth: error: {bad}: /gt/disparity is stored in chunks (1, 1, 256, 256) larger than"
        ), lines


def test_chunks_over_the_byte_bound_are_refused_before_anything_is_read(
    plates, tmp_path, capsys, monkeypatch
):
    def declared(f):  # 128 MiB chunks of a large dataset that nothing reads, never written
        f.create_dataset("junk", shape=(8192, 8192), dtype=np.float32, chunks=(8192, 4096))

    bad = edited_copy(plates, tmp_path / "junk.h5", declared)
    monkeypatch.setattr(
        h5py.Dataset,
        "__getitem__",
        lambda *a: pytest.fail("data read before the chunks were checked"),
    )
    monkeypatch.setattr(
        limits, "MAX_PIXELS", 2**22
    )  # one image of 4 MP in 4 float32 channels: 67.1 MB
    for sandbox in (True, False):
        with pytest.raises(
            InputError,
            match=r"/junk is stored in chunks \(8192, 4096\) of 134.2 MB each, more than the 67.1 "
            r"MB",
        ):
            hdf5.open_h5(bad, sandbox=sandbox)


def test_hci2013_import_refuses_chunks_larger_than_its_images(plates, tmp_path, capsys):
    with LightField(plates) as lf:
        src = Path(export_lightfield(lf, "hci2013", tmp_path / "lf.h5"))
    with h5py.File(src, "r+") as f:
        rechunked("LF", (1, 1, 1024, 1024, 3), write=False)(f)
    code, lines, _ = run(["import", src, "--format", "hci2013", "-o", tmp_path / "out.h5"], capsys)
    assert (
        code == 2
        and len(lines) == 1
        and "LF is stored in chunks (1, 1, 1024, 1024, 3) larger than" in lines[0]
    ), lines
    assert not (tmp_path / "out.h5").exists()


def test_a_fresh_child_checks_with_this_process_bounds(plates, tmp_path, monkeypatch):
    """Where the structure is checked in a fresh interpreter (the process has threads), the
    bounds set here (``--max-pixels``) reach it."""

    def declared(f):
        f.create_dataset("junk", shape=(8192, 8192), dtype=np.float32, chunks=(8192, 4096))

    bad = edited_copy(plates, tmp_path / "junk.h5", declared)
    monkeypatch.setattr(limits, "MAX_PIXELS", 2**22)
    code, message = hdf5._spawned(str(bad), 60.0)
    assert code == "error" and "more than the 67.1 MB" in message, (code, message)
