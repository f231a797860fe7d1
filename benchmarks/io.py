"""I/O figures for a 9x9x512x512x3 light field: write and read throughput, open + one EPI; and
the memory needed to read and to validate a 1 GB light field.

Views come from the HCI backgammon scene when ../shared/data is present (real image content
compresses like real data), else from lfsynth's analytic test pattern. Prints one line per
figure; run with `make bench` or `.venv/bin/python benchmarks/io.py [--levels 0 1 4]`.

Memory: a 9x9 light field of 2048x2048 RGB views (1.02 GB of pixels) with per-view depth,
disparity and valid GT is written, then read in fresh processes — every view one at a time,
all views at once (``LightField.views()``), and ``lfsynth validate`` — each reporting its peak
resident memory (``VmHWM``). Target: under 1.5 GB each.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import lfsynth
from lfsynth import CameraGrid, LightFieldWriter
from lfsynth.core.images import read_image
from lfsynth.simulation.testpattern import default_plates, render_view

BACKGAMMON = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hci" / "backgammon"


def load_views(camera: CameraGrid) -> tuple[np.ndarray, str]:
    if (BACKGAMMON / "input_Cam000.png").is_file():
        views = np.stack(
            [read_image(BACKGAMMON / f"input_Cam{i:03d}.png") for i in range(81)]
        ).reshape(9, 9, 512, 512, 3)
        return views, "HCI backgammon views"
    plates = default_plates(camera)
    views = np.stack(
        [render_view(camera, plates, v, h)["image"] for v, h in camera.views()]
    ).reshape(9, 9, 512, 512, 3)
    return views, "analytic test pattern"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--levels",
        type=int,
        nargs="+",
        default=[0, 1, 4],
        help="gzip levels to measure (default 0 1 4; lfsynth writes 1)",
    )
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    camera = CameraGrid(
        grid=(9, 9),
        resolution=(512, 512),
        baseline_m=(0.03, 0.03),
        focal_length_mm=100,
        sensor_size_mm=35,
        focus_distance_m=8.3,
    )
    views, what = load_views(camera)
    mb = views.nbytes / 1e6
    print(
        f"light field: 9x9x512x512x3 uint8 = {mb:.1f} MB ({what}); {args.repeats} repeats, median"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for level in args.levels:
            path = os.path.join(tmp, f"lf{level}.h5")
            w = write_seconds(path, camera, views, level, args.repeats)
            size = os.path.getsize(path) / 1e6
            r, open_s, epi_s, view_s = read_seconds(path, args.repeats)
            print(
                f"gzip {level}: file {size:.1f} MB ({size / mb:.0%}); write {mb / w:.0f} MB/s "
                f"({w:.2f} s); read all views {mb / r:.0f} MB/s ({r:.2f} s); open "
                f"{open_s * 1e3:.1f} ms; one horizontal EPI {epi_s * 1e3:.1f} ms; one view "
                f"{view_s * 1e3:.1f} ms"
            )


def write_seconds(path: str, camera: CameraGrid, views: np.ndarray, level: int, repeats: int):
    """Median seconds to write ``views`` (uint8 [V, H, Y, X, C]) at gzip ``level``."""
    write_s = []
    for _ in range(repeats):
        t = time.perf_counter()
        with LightFieldWriter(path, camera, compression=level, overwrite=True) as w:
            for v, h in w.pending():
                w.write_view(v, h, views[v, h])
        write_s.append(time.perf_counter() - t)
    return statistics.median(write_s)


def read_seconds(path: str, repeats: int) -> tuple[float, float, float, float]:
    """Median seconds to read all views, to open the file, to read one horizontal EPI and then
    one view."""
    read_s, open_s, epi_s, view_s = [], [], [], []
    for _ in range(repeats):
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
    return tuple(statistics.median(s) for s in (read_s, open_s, epi_s, view_s))


MEMORY_TARGET_GB = 1.5
CHILD = """
import sys
import lfsynth
from lfsynth.core.validate import validate
path, what = sys.argv[1], sys.argv[2]
if what == "views one by one":
    with lfsynth.open(path) as lf:
        for v, h in lf.camera.views():
            lf.view(v, h)
            lf.gt("depth", v, h)
elif what == "all views at once":
    with lfsynth.open(path) as lf:
        lf.views()
elif validate(path) != []:
    sys.exit("not valid")
hwm = [int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")][0]
print(hwm / 1e6)
"""


def write_large(path: str) -> float:
    """A 9x9 light field of 2048x2048 RGB views with per-view GT; returns its pixel bytes (GB)."""
    camera = CameraGrid(
        grid=(9, 9),
        resolution=(2048, 2048),
        baseline_m=(0.01, 0.01),
        focal_length_mm=50,
        sensor_size_mm=36,
        focus_distance_m=3.0,
    )
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (2048, 2048 + 64, 3), dtype=np.uint8)
    ramp = np.linspace(2.0, 4.0, 2048, dtype=np.float32)[None, :].repeat(2048, 0)
    with LightFieldWriter(path, camera, gt=("depth",), overwrite=True) as w:
        for v, h in w.pending():
            w.write_view(v, h, texture[:, 4 * h : 4 * h + 2048], depth=ramp)
    return 9 * 9 * 2048 * 2048 * 3 / 1e9


def memory_check(tmp: str) -> None:
    path = os.path.join(tmp, "large.h5")
    t = time.perf_counter()
    gb = write_large(path)
    print(
        f"memory: a light field of {gb:.2f} GB of pixels plus per-view GT "
        f"({os.path.getsize(path) / 1e9:.2f} GB on disk, written in {time.perf_counter() - t:.0f} "
        "s)"
    )
    for what in ("views one by one", "all views at once", "validate"):
        t = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", CHILD, path, what], capture_output=True, text=True, check=True
        )
        peak = float(out.stdout.strip())
        verdict = "ok" if peak < MEMORY_TARGET_GB else f"ABOVE the {MEMORY_TARGET_GB} GB target"
        print(f"memory: {what}: peak {peak:.2f} GB in {time.perf_counter() - t:.1f} s ({verdict})")


if __name__ == "__main__":
    main()
    with tempfile.TemporaryDirectory() as tmp:
        memory_check(tmp)
