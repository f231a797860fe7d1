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
from lfsynth.cli.render import add_quality_option, check_sampling, sampling_settings
from lfsynth.core.errors import InputError
from lfsynth.interop import FORMATS
from lfsynth.synthesis.dataset.export import export_dataset, parse_split
from lfsynth.synthesis.dataset.generate import DatasetSettings, dask_executor, generate
from lfsynth.synthesis.render import BACKENDS
from lfsynth.synthesis.render.quality import Quality


def cmd_dataset(args) -> int:
    return _export(args) if args.action == "export" else _generate(args)


def _export(args) -> int:
    """``lfsynth dataset export``: every finished scene to ``OUT/<split>/<scene>``."""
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
    counts = {p or "all": list(splits.values()).count(p) for p in dict.fromkeys(splits.values())}
    summary = ", ".join(f"{part}: {n}" for part, n in counts.items())
    print(
        f"exported {len(splits)} scene(s) of {args.dir} -> {args.output} ({args.format}; {summary})"
    )
    return EXIT_OK


def _settings(args) -> tuple[DatasetSettings, int | None]:
    """``(settings, LocalCluster workers)`` of ``lfsynth dataset generate``'s options, checked."""
    camera = camera_from_args(args, default_camera())
    if args.count < 1:
        raise InputError("--count", f"{args.count}: at least one scene")
    for option, value in (
        ("--mirror-fraction", args.mirror_fraction),
        ("--glass-fraction", args.glass_fraction),
    ):
        if not 0 <= value <= 1:
            raise InputError(option, f"{value}: a fraction lies in [0, 1]")
    if args.mirror_fraction + args.glass_fraction > 1:
        raise InputError("--glass-fraction", "mirror and glass fractions add up to more than 1")
    workers = check_workers(args.workers)
    if args.benchmark:
        args.quality = args.quality or Quality.BENCHMARK
    check_sampling(args)
    settings = DatasetSettings(
        count=args.count,
        seed=args.seed,
        backend=args.backend,
        grid=camera.grid,
        resolution=camera.resolution,
        **sampling_settings(args),
        disparity_range=parse_range(args.disparity_range),
        mirror_fraction=args.mirror_fraction,
        glass_fraction=args.glass_fraction,
        threads_per_task=0
        if args.scheduler
        else max(1, (os.cpu_count() or 1) // (workers or max(1, (os.cpu_count() or 2) // 2))),
    )
    return settings, workers


def _generate(args) -> int:
    """``lfsynth dataset generate``: render the scenes, a warning line for each that fails."""
    settings, workers = _settings(args)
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
        f"{args.output}: {done} of {args.count} scene(s) done, {len(failed)} failed this run; "
        f"manifest {os.path.join(args.output, 'manifest.json')}"
    )
    return EXIT_OK if not failed else EXIT_CHECK_FAILED


def add_dataset_parser(sub) -> None:
    """The ``dataset generate|export`` commands' parser."""
    p = sub.add_parser(
        "dataset",
        help="generate or export a randomized dataset",
        description="Generate a randomized training set (one Dask task per scene, idempotent, "
        "with a manifest) or export one.",
    )
    dataset_sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    _add_generate_parser(dataset_sub)
    _add_export_parser(dataset_sub)
    p.set_defaults(run=cmd_dataset)


def _add_generate_parser(dataset_sub) -> None:
    """``lfsynth dataset generate``'s options."""
    gen = dataset_sub.add_parser(
        "generate",
        help="render N random scenes",
        description="Render N randomized scenes into DIR (scene_NNNNN.h5 + manifest.json). "
        "Finished scenes are skipped on a re-run; a scene failing twice is recorded "
        "as failed.",
    )
    gen.add_argument("-o", "--output", required=True, help="dataset folder")
    gen.add_argument("--count", type=int, required=True, help="number of scenes")
    gen.add_argument("--seed", type=int, default=0, help="dataset seed (same seed, same scenes)")
    gen.add_argument("--backend", choices=BACKENDS, default="mitsuba")
    gen.add_argument(
        "--scheduler", help="an existing Dask cluster (tcp://host:8786); default: a LocalCluster"
    )
    gen.add_argument(
        "--workers", type=int, help="LocalCluster worker processes (default: one per 2 cores)"
    )
    gen.add_argument(
        "--disparity-range",
        default="-2:2",
        help="MIN:MAX disparity of every scene's centre view in px; write --disparity-range=-1:3 "
        "(default -2:2)",
    )
    gen.add_argument("--grid", default="9x9", help="views VxH (default 9x9)")
    gen.add_argument("--resolution", default="512x512", help="image YxX (default 512x512)")
    add_quality_option(gen)
    gen.add_argument(
        "--benchmark",
        action="store_true",
        help="a dataset for benchmarking: benchmark quality unless --quality says otherwise",
    )
    gen.add_argument(
        "--spp",
        type=int,
        help="samples per pixel (default 16); with --noise-target the first round's",
    )
    gen.add_argument(
        "--noise-target",
        type=float,
        nargs="?",
        const=0.5,
        metavar="DN",
        help="render each view to this noise (see `lfsynth render --noise-target`; 0.5 without a "
        "value)",
    )
    gen.add_argument(
        "--max-spp",
        type=int,
        help="most samples per pixel a view gets while aiming at --noise-target (default 4096)",
    )
    gen.add_argument(
        "--denoise",
        action="store_true",
        help="OpenImageDenoise on every view (see `lfsynth render --denoise`)",
    )
    gen.add_argument(
        "--mirror-fraction",
        type=float,
        default=0.15,
        help="chance that an object is a mirror (default 0.15)",
    )
    gen.add_argument(
        "--glass-fraction",
        type=float,
        default=0.15,
        help="chance that an object is glass (default 0.15)",
    )
    gen.set_defaults(baseline_mm=None, focus_m=None)


def _add_export_parser(dataset_sub) -> None:
    """``lfsynth dataset export``'s options."""
    exp = dataset_sub.add_parser(
        "export",
        help="export a generated dataset",
        description="Export every finished scene of a dataset to OUT/<split>/<scene> and write "
        "OUT/splits.json.",
    )
    exp.add_argument("dir", help="dataset folder (with manifest.json)")
    exp.add_argument("--format", choices=FORMATS, required=True)
    exp.add_argument("output", help="output folder")
    exp.add_argument("--split", help="train:val:test ratios, e.g. 8:1:1 (seeded shuffle)")
    exp.add_argument("--overwrite", action="store_true")
