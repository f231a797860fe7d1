"""Gantry ingest throughput: MP/s and peak RSS for 25 and 81 views of 24 MP (6000x4000) images.

The images are one synthetic 24 MP PNG hard-linked per view (content does not change the cost of
undistorting, remapping and writing); the rig manifest gives the orientation and focus, so only
the streaming rectification is timed. Each run is a fresh process reporting its own peak RSS.
Run: ``.venv/bin/python benchmarks/capture.py [--counts 25 81]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

CHILD = r"""
import sys, time
from lfsynth.capture.gantry import ingest
t = time.perf_counter()
ingest(sys.argv[1], sys.argv[2])
# this process's peak (ru_maxrss keeps the parent's across exec)
hwm = [int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")][0]
print(time.perf_counter() - t, hwm)
"""


def make_capture(folder: str, count: int, image: str, size: tuple[int, int]) -> str:
    rows = int(round(count**0.5))
    cols = count // rows
    for i in range(rows * cols):
        os.link(image, os.path.join(folder, f"v{i:03d}.png"))
    W, H = size
    f = W * 50.0 / 36.0
    calibration = {
        "K": [[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1]],
        "dist": [-0.05, 0.01, 0, 0, 0],
        "image_size": [W, H],
        "rms": 0.1,
        "std_intrinsics": [0] * 9,
        "images": 10,
        "board": "chessboard:9x6:25",
    }
    with open(os.path.join(folder, "calib.json"), "w") as fh:
        json.dump(calibration, fh)
    rig = os.path.join(folder, "rig.toml")
    with open(rig, "w") as fh:
        fh.write(
            f"[grid]\nrows = {rows}\ncols = {cols}\nstep_mm = [10, 10]\n\n"
            '[images]\npattern = "v{index:03d}.png"\n\n[calibration]\nfile = "calib.json"\n\n'
            "[rectify]\nfocus_m = 3.0\nstage_from_camera = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n"
        )
    return rig


def main() -> None:
    import cv2

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[25, 81])
    parser.add_argument("--size", type=int, nargs=2, default=[6000, 4000], metavar=("W", "H"))
    args = parser.parse_args()
    W, H = args.size
    with tempfile.TemporaryDirectory() as tmp:
        small = np.random.default_rng(0).integers(0, 255, (H // 8, W // 8, 3), dtype=np.uint8)
        image = os.path.join(tmp, "source.png")
        cv2.imwrite(
            image,
            cv2.resize(small, (W, H), interpolation=cv2.INTER_CUBIC),
            [cv2.IMWRITE_PNG_COMPRESSION, 1],
        )
        for count in args.counts:
            folder = os.path.join(tmp, f"c{count}")
            os.mkdir(folder)
            rig = make_capture(folder, count, image, (W, H))
            t = time.perf_counter()
            result = subprocess.run(
                [sys.executable, "-c", CHILD, rig, os.path.join(folder, "out.h5")],
                capture_output=True,
                text=True,
            )
            if result.returncode != 0:
                print(result.stderr[-2000:])
                raise SystemExit(1)
            seconds, rss_kb = (float(x) for x in result.stdout.split()[-2:])
            views = len([f for f in os.listdir(folder) if f.startswith("v")])
            mp = views * W * H / 1e6
            print(
                f"{views} views of {W * H / 1e6:.0f} MP: {seconds:.1f} s ingest "
                f"({time.perf_counter() - t:.1f} s with start-up) -> {mp / seconds:.1f} MP/s, "
                f"peak RSS {rss_kb / 1024:.0f} MiB"
            )


if __name__ == "__main__":
    main()
