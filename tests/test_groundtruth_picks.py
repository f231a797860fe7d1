"""Picked correspondences for the pose: CSV / JSON round trips and the refusal of too few,
outside, collinear or duplicate picks."""

from __future__ import annotations

import numpy as np
import pytest

from lfsynth.core.errors import InputError
from lfsynth.groundtruth.picks import Picks, check_picks, read_picks, write_picks


def test_picks_round_trip_csv_and_json(tmp_path):
    rng = np.random.default_rng(4)
    pixels, points = rng.uniform(0, 100, (8, 2)), rng.normal(size=(8, 3))
    for name in ("p.csv", "p.json"):
        write_picks(tmp_path / name, pixels, points)
        back = read_picks(tmp_path / name)
        assert np.allclose(back.pixels, pixels, atol=1e-3) and np.allclose(
            back.points, points, atol=1e-6
        )
    write_picks(tmp_path / "template.csv", pixels)  # unfilled rows are skipped
    assert len(read_picks(tmp_path / "template.csv")) == 0


@pytest.mark.parametrize(
    "case, message",
    [
        ("few", "a pose needs at least 6"),
        ("outside", "lies outside the"),
        ("collinear", "lie on one line"),
        ("duplicate", "duplicate"),
    ],
)
def test_bad_picks_are_rejected(case, message):
    rng = np.random.default_rng(6)
    pixels, points = rng.uniform(5, 40, (10, 2)), rng.normal(size=(10, 3))
    if case == "few":
        pixels, points = pixels[:4], points[:4]
    elif case == "outside":
        pixels[3] = (70.0, 20.0)
    elif case == "collinear":
        points = np.outer(np.arange(10.0), [1.0, 2.0, 3.0])
    elif case == "duplicate":
        pixels[5] = pixels[2]
    with pytest.raises(InputError, match=message):
        check_picks(
            Picks(pixels, points, tuple(f"p{i}" for i in range(len(pixels))), "picks.csv"), (48, 64)
        )
