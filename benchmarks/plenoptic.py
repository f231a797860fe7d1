"""Plenoptic decoding: time and peak memory per raw at real sensor sizes.

Plenoptic 1.0: Lytro F01 (3280×3280, 12-bit BGGR, ~10 px lenslet pitch) and Illum (7728×5368,
10-bit GRBG, ~14 px pitch) raws are synthesised from a smooth random light field with the
simulator's sensor model (``lfsynth.simulation.lytro.synthesize``; content does not change the
decoding cost) and written as LFP containers. Each decode (white-image calibration,
devignetting, demosaicing, slicing, hexagonal resampling, HDF5 writing) runs in a fresh process
that reports its own time and peak RSS (``VmHWM``).

Plenoptic 2.0: Raytrix R42-sized (7716×5364 RGB, 34.9 px micro-lenses) and R29-sized (6576×4384,
23 px) raws, three lens types, of a smooth random scene at one virtual depth, rendered to 3×3
all-in-focus views a third of the raw's size (``lfsynth.capture.raytrix.ingest_raytrix``: lens
grid fit, micro-image orientation, patch sizes from neighbouring micro-images, lens types, three
type images, merging, HDF5 writing), timed the same way.
Run: ``.venv/bin/python benchmarks/plenoptic.py [--sensors f01 illum r42 r29]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

CHILD_RAYTRIX = r"""
import sys, time
from lfsynth.capture.raytrix import ingest_raytrix
t = time.perf_counter()
path, provenance = ingest_raytrix(sys.argv[1], sys.argv[2], sys.argv[3], views=3)
hwm = [int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")][0]
print(
    time.perf_counter() - t,
    hwm,
    sum(provenance["patch_sizes"]["histogram_px"].values()),
    provenance["scale_raw_px_per_output_px"],
    provenance["lens_grid"]["residual_px"],
)
"""

CHILD = r"""
import sys, time
from lfsynth.capture.lytro import ingest_lytro
t = time.perf_counter()
path, provenance = ingest_lytro(sys.argv[1], sys.argv[2], sys.argv[3])
grid = provenance["lenslet_grid"]
# this process's peak (ru_maxrss keeps the parent's across exec)
hwm = [int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")][0]
print(
    time.perf_counter() - t, hwm, grid["rows"], grid["cols"], provenance["calibration"]["rms_px"]
)
"""

SIZES = {
    "f01": ((3280, 3280), 10.0),
    "illum": ((5368, 7728), 14.0),
    "r42": ((5364, 7716), 34.86),
    "r29": ((4384, 6576), 23.0),
}


def make_raytrix(folder: str, sensor: str) -> tuple[str, str]:
    from scipy.ndimage import gaussian_filter

    from lfsynth.capture.raytrix_calibration import write_calibration
    from lfsynth.core.images import write_image
    from lfsynth.simulation.raytrix import calibration_for, output_scale, synthesize

    (H, W), D = SIZES[sensor]
    rng = np.random.default_rng(0)
    calib = calibration_for(D, 0.2, rng)
    sigma = output_scale(D)
    Y, X = int(round(H / sigma)), int(round(W / sigma))
    base = gaussian_filter(rng.random((Y, X, 3)).astype(np.float32), (2, 2, 0))
    base = (base - base.min()) / (base.max() - base.min()) * 0.8 + 0.1
    views = np.broadcast_to(base, (3, 3, Y, X, 3))
    raw, *_ = synthesize(
        views, np.zeros((3, 3, Y, X)), calib, (H, W), 3.6, sigma, 0.002, rng, defocus=False
    )
    raw_path = os.path.join(folder, f"{sensor}.png")
    write_image(raw_path, np.clip(np.round(raw * 65535), 0, 65535).astype(np.uint16))
    return raw_path, write_calibration(os.path.join(folder, f"{sensor}.xml"), calib)


def make_raw(folder: str, sensor: str) -> tuple[str, str, int]:
    from scipy.ndimage import gaussian_filter

    from lfsynth.capture.lfp import pack_raw, write_lfp
    from lfsynth.capture.lytro import default_views, rect_columns
    from lfsynth.simulation.lytro import SENSORS, lenslet_grid_for, metadata, synthesize

    (H, W), pitch = SIZES[sensor]
    grid = lenslet_grid_for(H, W, pitch, 0.3, seed=1)
    n = default_views(grid)
    rng = np.random.default_rng(0)
    base = gaussian_filter(
        rng.random((grid.rows, len(rect_columns(grid)), 3)).astype(np.float32), (2, 2, 0)
    )
    base = (base - base.min()) / (base.max() - base.min()) * 0.8 + 0.1
    views = np.broadcast_to(base, (n, n, *base.shape))  # content does not change the decoding cost
    raw, white = synthesize(views, grid, sensor, seed=0, order=1)
    bits = SENSORS[sensor]["bits"]
    raw_path, white_path = (
        os.path.join(folder, f"{sensor}.lfp"),
        os.path.join(folder, f"{sensor}_white.lfp"),
    )
    write_lfp(raw_path, pack_raw(raw, bits), metadata(grid, sensor))
    write_lfp(white_path, pack_raw(white, bits), metadata(grid, sensor))
    return raw_path, white_path, n


def run_child(sensor: str, script: str, *paths: str) -> list[str] | None:
    """Run ``script`` in a fresh Python process; its five printed figures, or None (the failure
    is printed) when it fails."""
    result = subprocess.run([sys.executable, "-c", script, *paths], capture_output=True, text=True)
    if result.returncode:
        print(f"{sensor}: failed: {result.stderr.strip().splitlines()[-1]}", flush=True)
        return None
    return result.stdout.split()[-5:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument(
        "--sensors", nargs="+", choices=sorted(SIZES), default=["f01", "illum", "r42", "r29"]
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as folder:
        for sensor in args.sensors:
            t = time.perf_counter()
            if sensor in ("r42", "r29"):
                raw, calib = make_raytrix(folder, sensor)
                made = time.perf_counter() - t
                fields = run_child(
                    sensor, CHILD_RAYTRIX, raw, calib, os.path.join(folder, f"{sensor}.h5")
                )
                if fields is None:
                    continue
                seconds, rss_kb, lenses, scale, residual = fields
                (H, W), D = SIZES[sensor]
                print(
                    f"raytrix {sensor}: {W}x{H} RGB raw, {int(lenses)} micro-lenses of {D:g} "
                    f"px -> 3x3 all-in-focus views at 1/{float(scale):g} scale; "
                    f"{float(seconds):.1f} s ({W * H / float(seconds) / 1e6:.2f} Mpx/s), peak "
                    f"RSS {int(rss_kb) / 1024:.0f} MB, grid fit residual "
                    f"{float(residual):.3f} px (raw made in {made:.0f} s)",
                    flush=True,
                )
                for path in (raw, calib, os.path.join(folder, f"{sensor}.h5")):
                    if os.path.exists(path):
                        os.remove(path)
                continue
            raw, white, n = make_raw(folder, sensor)
            made = time.perf_counter() - t
            out = os.path.join(folder, f"{sensor}.h5")
            fields = run_child(sensor, CHILD, raw, white, out)
            if fields is None:
                continue
            seconds, rss_kb, rows, cols, rms = fields
            (H, W), _ = SIZES[sensor]
            print(
                f"{sensor}: {W}x{H} raw ({os.path.getsize(raw) / 1e6:.1f} MB) -> {n}x{n} "
                f"views of {rows} rows, {cols} lenslets per row; "
                f"decode {float(seconds):.1f} s ({W * H / float(seconds) / 1e6:.1f} Mpx/s), "
                f"peak RSS {int(rss_kb) / 1024:.0f} MB, "
                f"centre fit RMS {float(rms):.3f} px (raw made in {made:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
