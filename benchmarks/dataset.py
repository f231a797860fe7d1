"""Dataset generator throughput: scenes per hour at 9x9x256² (16 spp) with 1 and 2 Dask workers.

Each configuration renders ``--count`` random scenes into a fresh folder; renderer threads per
task = CPU cores / workers. Run: ``.venv/bin/python benchmarks/dataset.py [--count 4]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from lfsynth.synthesis.dataset.generate import DatasetSettings, dask_executor, generate


def run(workers: int, count: int, resolution: int, spp: int) -> float:
    threads = max(1, (os.cpu_count() or 1) // workers)
    settings = DatasetSettings(
        count=count,
        seed=11,
        grid=(9, 9),
        resolution=(resolution, resolution),
        spp=spp,
        threads_per_task=threads,
    )
    with tempfile.TemporaryDirectory() as tmp, dask_executor(workers=workers) as (_, executor):
        t = time.perf_counter()
        manifest = generate(tmp, settings, executor)
        elapsed = time.perf_counter() - t
    done = sum(1 for r in manifest["scenes"].values() if r["status"] == "done")
    rate = done / elapsed * 3600
    print(
        f"{workers} worker(s) x {threads} thread(s): {done} scenes of 9x9x{resolution}² at {spp} "
        f"spp in {elapsed:.1f} s -> {rate:.0f} scenes/hour"
    )
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=4)
    parser.add_argument("--resolution", type=int, default=256)
    parser.add_argument("--spp", type=int, default=16)
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPU cores")
    one = run(1, args.count, args.resolution, args.spp)
    two = run(2, args.count, args.resolution, args.spp)
    print(f"speed-up from 1 to 2 workers: {two / one:.2f}x")


if __name__ == "__main__":
    main()
