"""Lytro containers against an independent reader: imageio's Lytro plugins (F01 ``.lfp`` with
12-bit packing, Illum ``.lfr`` with 10-bit packing, at the cameras' full sensor sizes, which is
all imageio reads) give the same raw pixels and frame metadata as lfsynth's reader."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfsynth.capture import lfp
from lfsynth.capture.lytro import read_raw
from lfsynth.simulation.lytro import SENSOR_EXTENSIONS, SENSORS, lenslet_grid_for, metadata

imageio = pytest.importorskip("imageio.v2")

FULL_SIZE = {"f01": (3280, 3280), "illum": (5368, 7728)}
FORMAT = {"f01": "lytro-lfp", "illum": "lytro-lfr"}


@pytest.mark.parametrize("sensor", ["f01", "illum"])
def test_imageio_reads_the_same_raw_pixels_and_metadata(tmp_path, sensor):
    H, W = FULL_SIZE[sensor]
    bits = SENSORS[sensor]["bits"]
    rng = np.random.default_rng(7)
    codes = rng.integers(0, 2**bits, size=(H, W), dtype=np.uint16)
    meta = metadata(lenslet_grid_for(H, W, 10.0, 0.2), sensor)
    path = lfp.write_lfp(
        tmp_path / f"raw{SENSOR_EXTENSIONS[sensor]}",
        lfp.pack_raw(codes, bits),
        meta,
        {"camera": {"serialNumber": "x"}},
        layout=sensor,
    )
    theirs = imageio.imread(path, format=FORMAT[sensor])
    their_meta = imageio.get_reader(path, format=FORMAT[sensor]).get_meta_data()
    assert theirs.shape == (H, W)
    assert np.array_equal(np.round(np.asarray(theirs) * (2**bits - 1)).astype(np.uint16), codes)
    data, ours_meta = lfp.read_lfp(path).raw_frame()
    assert np.array_equal(lfp.unpack_raw(data, W, H, bits), codes)
    assert json.loads(json.dumps(their_meta["metadata"])) == ours_meta == meta
    # and lfsynth's normalised reading is those codes with the metadata's black and white levels
    raw = read_raw(path)
    black, white = SENSORS[sensor]["black"], SENSORS[sensor]["white"]
    expected = (codes.astype(np.float64) - black) / (white - black)
    assert np.allclose(
        raw.image, np.clip(expected, 0, None) if raw.image.min() >= 0 else expected, atol=1e-5
    )
