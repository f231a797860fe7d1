"""What tests/test_scan_hardening*.py share: hypothesis settings, PLY headers and the check that
a scan is refused in one line."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from lfsynth.core.errors import InputError
from lfsynth.groundtruth import scans as scanlib

EXAMPLES = settings(
    max_examples=50,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def ply_header(
    vertices: int,
    fmt: str = "binary_little_endian",
    faces: int | None = None,
    vertex_props=("float x", "float y", "float z"),
) -> bytes:
    """A PLY header with ``vertices`` vertices of ``vertex_props`` and optionally ``faces``
    triangles (``list uchar int vertex_indices``)."""
    text = f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {vertices}\n" + "".join(
        f"property {p}\n" for p in vertex_props
    )
    if faces is not None:
        text += f"element face {faces}\nproperty list uchar int vertex_indices\n"
    return (text + "end_header\n").encode()


def triangle_ply(faces: bytes, count: int = 1) -> bytes:
    """A binary PLY of 3 vertices and ``count`` face records ``faces`` (raw bytes)."""
    return ply_header(3, faces=count) + np.eye(3, dtype="<f4").tobytes() + faces


def refused(path, *words):
    with pytest.raises(InputError) as info:
        scanlib.load_scan(path)
    assert info.value.path == str(path) and "\n" not in info.value.problem
    for word in words:
        assert word in info.value.problem, info.value.problem
    return info.value.problem
