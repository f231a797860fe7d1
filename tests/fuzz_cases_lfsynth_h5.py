"""Fuzz cases of kind "hdf5": lfsynth files truncated, bit-flipped, or readable but breaking the
format in one way (:func:`malformed_h5`), read by info, validate, export, preview and estimate.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
from helpers_fuzz import Case, bit_flips, edited_copy, h5_commands, truncations, write

PASSWD = "/etc/passwd"


def malformed_h5(base: Path, root: Path) -> list[tuple[str, Path, bool]]:
    """``(name, path, must_fail)``: readable HDF5 files that break the format in one way."""
    root.mkdir(parents=True, exist_ok=True)
    secret = root / "secret.bin"
    secret.write_bytes(bytes(range(256)) * 1000)
    other = root / "other.h5"
    with h5py.File(other, "w") as f:
        f["data"] = np.zeros((3, 3, 24, 32, 3), np.uint8)
    edits = (
        _format_edits()
        + _camera_edits()
        + _views_edits(secret, other)
        + _link_edits(other)
        + _gt_edits()
        + _meta_edits()
        + _size_edits()
    )
    out = []
    for i, (name, edit, must_fail) in enumerate(edits):
        out.append((name, edited_copy(base, root / f"malformed_{i:02d}.h5", edit), must_fail))
    return out


# ----- edits: ``edit(h5py.File)`` ---------------------------------------------------------------
def attr(path, name, value):
    def edit(f):
        f[path].attrs[name] = value

    return edit


def delete(path):
    def edit(f):
        del f[path]

    return edit


def delete_attr(path, name):
    def edit(f):
        del f[path].attrs[name]

    return edit


def replace_group_with_dataset(name):
    def edit(f):
        del f[name]
        f[name] = np.zeros(3)

    return edit


def replace_views(make):
    def edit(f):
        del f["views"]
        make(f)

    return edit


def views_stored_in(path: str):
    """An edit storing ``/views`` in the file at ``path`` (external storage)."""

    def edit(f):
        shape = f["views"].shape
        del f["views"]
        f.create_dataset(
            "views", shape=shape, dtype=np.uint8, external=[(path, 0, h5py.h5f.UNLIMITED)]
        )

    return edit


def views_virtual_from(other: Path):
    """An edit making ``/views`` a virtual dataset of ``data`` in the file ``other``."""

    def edit(f):
        shape = f["views"].shape
        del f["views"]
        layout = h5py.VirtualLayout(shape=shape, dtype=np.uint8)
        layout[:] = h5py.VirtualSource(str(other), "data", shape=shape)
        f.create_virtual_dataset("views", layout)

    return edit


def views_never_written(f):
    attrs = dict(f["camera"].attrs)
    del f["views"]
    f.create_dataset("views", shape=(3, 3, 24, 32, 3), dtype=np.uint8, chunks=(1, 1, 24, 32, 3))
    f["camera"].attrs.update(attrs)


def huge_declared(f):  # a consistent camera of 16384² views (within no limit), never written
    f["camera"].attrs["resolution"] = np.array([16384, 16384])
    del f["views"]
    f.create_dataset(
        "views", shape=(3, 3, 16384, 16384, 3), dtype=np.uint8, chunks=(1, 1, 1024, 1024, 3)
    )


def soft_loop(f):
    f["gt/loop_a"] = h5py.SoftLink("/gt/loop_b")
    f["gt/loop_b"] = h5py.SoftLink("/gt/loop_a")


def gt_as_dataset(f):
    del f["gt"]
    f["gt"] = np.zeros(3)


def layer_dataset(f):
    f["gt"].create_group("layers")
    f["gt/layers/1"] = np.zeros(3)


def gt_shape(f):
    del f["gt/depth"]
    f["gt/depth"] = np.zeros((7, 7), np.float32)


def deep_json(f):
    del f["meta/scene"]
    f["meta/scene"] = "[" * 100000 + "]" * 100000


def view_complete_huge(f):
    del f["view_complete"]
    f.create_dataset("view_complete", shape=(100000, 100000), dtype=bool, chunks=(1000, 1000))


def many_attrs(f):
    for i in range(1500):
        f["meta"].attrs[f"a{i}"] = i


def deep_groups(f):
    g = f
    for i in range(200):
        g = g.create_group(f"g{i}")


def many_objects(f):
    g = f.create_group("junk")
    for i in range(12000):
        g.create_group(str(i))


# ----- ``(name, edit, must_fail)`` by what they break ------------------------------------------
def _format_edits() -> list[tuple]:
    return [
        ("lfsynth_format a string", attr("/", "lfsynth_format", "one"), True),
        ("lfsynth_format a float", attr("/", "lfsynth_format", 1.5), True),
        ("lfsynth_format an array", attr("/", "lfsynth_format", np.array([1, 1])), True),
        ("lfsynth_format 2", attr("/", "lfsynth_format", 2), True),
        ("complete false", attr("/", "complete", False), True),
        ("complete missing", delete_attr("/", "complete"), True),
    ]


def _camera_edits() -> list[tuple]:
    return [
        ("grid a string", attr("camera", "grid", "3x3"), True),
        ("grid strings", attr("camera", "grid", np.array([b"3", b"3"])), True),
        ("grid 3.5", attr("camera", "grid", np.array([3.5, 3.5])), True),
        ("grid negative", attr("camera", "grid", np.array([-3, 3])), True),
        ("grid three values", attr("camera", "grid", np.array([3, 3, 3])), True),
        ("grid 100000x100000", attr("camera", "grid", np.array([100000, 100000])), True),
        ("resolution 0", attr("camera", "resolution", np.array([0, 32])), True),
        ("resolution huge", attr("camera", "resolution", np.array([10**9, 10**9])), True),
        ("baseline a string", attr("camera", "baseline_m", "wide"), True),
        ("baseline nan", attr("camera", "baseline_m", np.array([np.nan, 0.01])), True),
        ("focal 0", attr("camera", "focal_length_mm", 0.0), True),
        ("focus negative", attr("camera", "focus_distance_m", -2.0), True),
        ("pose not rigid", attr("camera", "world_from_center", np.ones((4, 4))), True),
        ("pose wrong shape", attr("camera", "world_from_center", np.eye(3)), True),
        ("camera missing", delete("camera"), True),
        ("camera a dataset", replace_group_with_dataset("camera"), True),
    ]


def _views_edits(secret: Path, other: Path) -> list[tuple]:
    def views_of(dtype, shape):
        return replace_views(lambda f: f.create_dataset("views", data=np.zeros(shape, dtype)))

    return [
        ("views missing", delete("views"), True),
        ("views a group", replace_views(lambda f: f.create_group("views")), True),
        ("views wrong dtype", views_of(np.float32, (3, 3, 24, 32, 3)), True),
        ("views wrong shape", views_of(np.uint8, (3, 2, 24, 32, 3)), True),
        ("views 5 channels", views_of(np.uint8, (3, 3, 24, 32, 5)), True),
        ("views never written", views_never_written, True),
        ("views declared 16384 square, never written", huge_declared, True),
        ("views in /etc/passwd (external storage)", views_stored_in(PASSWD), True),
        ("views in a file beside (external storage)", views_stored_in(str(secret)), True),
        ("views virtual from another file", views_virtual_from(other), True),
    ]


def _link_edits(other: Path) -> list[tuple]:
    return [
        ("external link", lambda f: f.__setitem__("gt/ext", h5py.ExternalLink(PASSWD, "/x")), True),
        (
            "external link to an HDF5 file",
            lambda f: f.__setitem__("meta/ext", h5py.ExternalLink(str(other), "/data")),
            True,
        ),
        ("soft-link loop", soft_loop, True),
        (
            "dangling soft link",
            lambda f: f.__setitem__("gt/dangling", h5py.SoftLink("/nowhere")),
            True,
        ),
    ]


def _gt_edits() -> list[tuple]:
    return [
        ("reference_view outside", attr("gt", "reference_view", np.array([7, 7])), True),
        ("reference_view a string", attr("gt", "reference_view", "centre"), True),
        ("labels names bad JSON", attr("gt/labels", "names", "{not json"), True),
        ("labels names a list", attr("gt/labels", "names", "[1, 2]"), True),
        ("labels names keys", attr("gt/labels", "names", '{"one": "a"}'), True),
        ("labels names deep", attr("gt/labels", "names", "[" * 5000 + "]" * 5000), True),
        ("coverage bad", attr("gt/depth", "coverage", "some"), True),
        ("gt a dataset", gt_as_dataset, True),
        ("gt depth wrong shape", gt_shape, True),
        ("layer named abc", lambda f: f["gt"].create_group("layers/abc"), True),
        ("layer 1 a dataset", layer_dataset, True),
    ]


def _meta_edits() -> list[tuple]:
    return [
        ("meta missing", delete("meta"), False),
        ("meta a dataset", replace_group_with_dataset("meta"), True),
        (
            "meta scene not JSON",
            lambda f: (f["meta"].__delitem__("scene"), f["meta"].__setitem__("scene", "{bad")),
            True,
        ),
        (
            "meta scene a number",
            lambda f: (f["meta"].__delitem__("scene"), f["meta"].__setitem__("scene", 42)),
            True,
        ),
        ("meta scene deep JSON", deep_json, True),
        (
            "meta provenance a group",
            lambda f: (f["meta"].__delitem__("provenance"), f["meta"].create_group("provenance")),
            True,
        ),
    ]


def _size_edits() -> list[tuple]:
    return [
        ("view_complete declared 1e10", view_complete_huge, True),
        ("1500 attributes", many_attrs, False),
        ("200 nested groups", deep_groups, False),
        ("12000 objects", many_objects, True),
        ("versions not JSON", attr("/", "versions", "{"), False),
        ("source bytes", attr("/", "source", np.frombuffer(b"\xff\xfe", np.uint8)), False),
    ]


# ----- the cases ---------------------------------------------------------------------------------


def cases(root: Path, base: dict) -> list[Case]:
    data = base["h5"].read_bytes()
    found = []
    mutated = [(n, d, False) for n, d in truncations(data)]
    mutated += [(n, d, False) for n, d in bit_flips(data, range(24), span=4096, count=24)]
    mutated += [
        (n, d, False)
        for n, d in bit_flips(data, range(100, 106), span=4096, count=24, mode="random")
    ]
    mutated += [(n, d, False) for n, d in bit_flips(data, range(200, 206), count=64)]
    files = [(n, write(root / "h5" / f"m{i:03d}.h5", d), f) for i, (n, d, f) in enumerate(mutated)]
    files += malformed_h5(base["h5"], root / "h5m")
    for i, (name, path, must_fail) in enumerate(files):
        commands = (
            ("info", "validate", "export", "preview")
            if i % 3 == 0
            else ("info", "validate", "export")
        )
        if name.startswith(("views", "grid", "external", "soft", "reference")):
            commands = ("info", "validate", "export", "preview", "estimate")
        out = root / "h5out" / f"{i:03d}"
        out.mkdir(parents=True, exist_ok=True)
        for command, argv, outputs in h5_commands(path, out, commands):
            fail = must_fail and not (command == "info" and name in ("meta missing",))
            found.append(
                Case(
                    "hdf5",
                    f"{name} / {command}",
                    argv,
                    [str(path)],
                    [str(o) for o in outputs],
                    must_fail=fail,
                    allowed=(0, 1, 2) if command == "validate" else (0, 2),
                )
            )
    return found
