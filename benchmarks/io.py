"""I/O figures for a 9x9x512x512x3 light field: write and read throughput, open + one EPI.

Views come from the HCI backgammon scene when ../shared/data is present (real image content
compresses like real data), else from lfsynth's analytic test pattern. Prints one line per
figure; run with `make bench` or `.venv/bin/python benchmarks/io.py [--levels 0 1 4]`.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import lfsynth
from lfsynth import CameraGrid, LightFieldWriter
from lfsynth.interop.images import read_image
from lfsynth.testpattern import default_plates, render_view

BACKGAMMON = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hci" / "backgammon"


def load_views(camera: CameraGrid) -> tuple[np.ndarray, str]:
    if (BACKGAMMON / "input_Cam000.png").is_file():
        views = np.stack([read_image(BACKGAMMON / f"input_Cam{i:03d}.png") for i in range(81)]).reshape(9, 9, 512, 512, 3)
        return views, "HCI backgammon views"
    plates = default_plates(camera)
    views = np.stack([render_view(camera, plates, v, h)["image"] for v, h in camera.views()]).reshape(9, 9, 512, 512, 3)
    return views, "analytic test pattern"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 1, 4], help="gzip levels to measure (default 0 1 4; lfsynth writes 1)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    camera = CameraGrid(grid=(9, 9), resolution=(512, 512), baseline_m=(0.03, 0.03), focal_length_mm=100, sensor_size_mm=35, focus_distance_m=8.3)
    views, what = load_views(camera)
    mb = views.nbytes / 1e6
    print(f"light field: 9x9x512x512x3 uint8 = {mb:.1f} MB ({what}); {args.repeats} repeats, median")
    with tempfile.TemporaryDirectory() as tmp:
        for level in args.levels:
            path = os.path.join(tmp, f"lf{level}.h5")
            write_s = []
            for _ in range(args.repeats):
                t = time.perf_counter()
                with LightFieldWriter(path, camera, compression=level, overwrite=True) as w:
                    for v, h in w.pending():
                        w.write_view(v, h, views[v, h])
                write_s.append(time.perf_counter() - t)
            size = os.path.getsize(path) / 1e6
            read_s, open_s, epi_s, view_s = [], [], [], []
            for _ in range(args.repeats):
                t = time.perf_counter()
                with lfsynth.open(path) as lf:
                    lf.views()
                read_s.append(time.perf_counter() - t)
                t = time.perf_counter()
                lf = lfsynth.open(path)
                t_open = time.perf_counter()
                lf.epi_h(256)
                t_epi = time.perf_counter()
                lf.view(2, 7)
                t_view = time.perf_counter()
                lf.close()
                open_s.append(t_open - t)
                epi_s.append(t_epi - t_open)
                view_s.append(t_view - t_epi)
            w, r = statistics.median(write_s), statistics.median(read_s)
            print(
                f"gzip {level}: file {size:.1f} MB ({size / mb:.0%}); write {mb / w:.0f} MB/s ({w:.2f} s); "
                f"read all views {mb / r:.0f} MB/s ({r:.2f} s); open {statistics.median(open_s) * 1e3:.1f} ms; "
                f"one horizontal EPI {statistics.median(epi_s) * 1e3:.1f} ms; one view {statistics.median(view_s) * 1e3:.1f} ms"
            )


if __name__ == "__main__":
    main()
