"""``lfsynth dataset generate`` and ``lfsynth dataset export``."""

from __future__ import annotations

import os
import sys

from lfsynth.cli.common import (
    EXIT_CHECK_FAILED,
    EXIT_OK,
    camera_from_args,
    check_workers,
    default_camera,
    parse_range,
    progress,
)
from lfsynth.cli.render import check_sampling
from lfsynth.core.errors import InputError


def cmd_dataset(args) -> int:
    if args.action == "export":
        from lfsynth.synthesis.dataset.export import export_dataset, parse_split

        parse_split(args.split)
        with progress(None, f"export {args.format}", "scene") as step:
            splits = export_dataset(
                args.dir,
                args.format,
                args.output,
                args.split,
                overwrite=args.overwrite,
                on_scene=step,
            )
        counts = {
            p or "all": list(splits.values()).count(p) for p in dict.fromkeys(splits.values())
        }
        summary = ", ".join(f"{part}: {n}" for part, n in counts.items())
        print(
            f"exported {len(splits)} scene(s) of {args.dir} -> {args.output} ({args.format}; {summary})"
        )
        return EXIT_OK
    from lfsynth.synthesis.dataset.generate import DatasetSettings, dask_executor, generate

    camera = camera_from_args(args, default_camera())
    if args.count < 1:
        raise InputError("--count", f"{args.count}: at least one scene")
    check_sampling(args)
    for option, value in (
        ("--mirror-fraction", args.mirror_fraction),
        ("--glass-fraction", args.glass_fraction),
    ):
        if not 0 <= value <= 1:
            raise InputError(option, f"{value}: a fraction lies in [0, 1]")
    if args.mirror_fraction + args.glass_fraction > 1:
        raise InputError("--glass-fraction", "mirror and glass fractions add up to more than 1")
    workers = check_workers(args.workers)
    settings = DatasetSettings(
        count=args.count,
        seed=args.seed,
        backend=args.backend,
        grid=camera.grid,
        resolution=camera.resolution,
        spp=args.spp or 16,
        noise_target=args.noise_target,
        max_spp=args.max_spp or 4096,
        denoise=args.denoise,
        disparity_range=parse_range(args.disparity_range),
        mirror_fraction=args.mirror_fraction,
        glass_fraction=args.glass_fraction,
        threads_per_task=0
        if args.scheduler
        else max(1, (os.cpu_count() or 1) // (workers or max(1, (os.cpu_count() or 2) // 2))),
    )
    failed = []
    with (
        dask_executor(args.scheduler, workers) as (_, executor),
        progress(args.count, "scenes", "scene") as step,
    ):

        def on_scene(name, record):
            step()
            if record["status"] != "done":
                failed.append(name)
                print(f"lfsynth: warning: {name} failed: {record['error']}", file=sys.stderr)

        manifest = generate(args.output, settings, executor, on_scene=on_scene)
    done = sum(1 for r in manifest["scenes"].values() if r["status"] == "done")
    print(
        f"{args.output}: {done} of {args.count} scene(s) done, {len(failed)} failed this run; manifest {os.path.join(args.output, 'manifest.json')}"
    )
    return EXIT_OK if not failed else EXIT_CHECK_FAILED
