"""The randomized dataset generator: one task per scene on Dask (or any executor), idempotent,
with a manifest.

``DIR/manifest.json`` records the run's settings and, per scene, its seed, parameters, status
(``done`` or ``failed``), measured disparity range, material fractions, timings and error. It is
rewritten atomically after every finished scene, so an interrupted run loses nothing; running
the same command again skips every scene whose file is complete and renders the rest.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import os
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from lfsynth.core import signals
from lfsynth.core.errors import InputError
from lfsynth.core.jsontext import parse_json
from lfsynth.core.lightfield import LightField
from lfsynth.synthesis.dataset.random_scene import random_scene
from lfsynth.synthesis.render import RenderSettings, render_lightfield

MANIFEST = "manifest.json"
MANIFEST_VERSION = 1


@dataclass(frozen=True)
class DatasetSettings:
    """What every scene of a generated dataset shares."""

    count: int
    seed: int = 0
    backend: str = "mitsuba"
    grid: tuple[int, int] = (9, 9)
    resolution: tuple[int, int] = (512, 512)
    spp: int = 16  # samples per pixel, or the first round's with a noise target
    noise_target: float | None = None  # 8-bit DN for 99% of each view's pixels, or None for spp
    max_spp: int = 4096  # the cap while aiming at noise_target
    denoise: bool = False  # OpenImageDenoise with see-through guides on every view
    cross_view: bool = False  # diffuse pixels: the mean of every view's estimate of their point
    disparity_range: tuple[float, float] = (-2.0, 2.0)
    mirror_fraction: float = 0.15
    glass_fraction: float = 0.15
    threads_per_task: int = 0  # renderer threads per task, 0 = the renderer's default
    quality: str | None = None  # draft or benchmark when the sampling is that quality's preset

    def __post_init__(self):
        if self.count < 1:
            raise ValueError(f"count must be >= 1, got {self.count}")


@dataclass(frozen=True)
class SceneTask:
    """One scene to render: its name, seed and the shared settings."""

    name: str
    seed: int
    settings: DatasetSettings
    path: str = field(default="")


def scene_seed(seed: int, index: int) -> int:
    """The seed of scene ``index`` of a dataset with ``seed`` (independent streams per scene)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0] % 2**31)


def scene_name(index: int) -> str:
    return f"scene_{index:05d}"


def render_task(task: SceneTask) -> dict:
    """Render one randomized scene to ``task.path`` (runs in a worker); returns its manifest
    record."""
    t0 = time.perf_counter()
    if task.settings.threads_per_task:
        import drjit

        drjit.set_thread_count(task.settings.threads_per_task)
    s = task.settings
    scene = random_scene(
        task.seed,
        s.disparity_range,
        s.mirror_fraction,
        s.glass_fraction,
        grid=s.grid,
        resolution=s.resolution,
    )
    t1 = time.perf_counter()
    # Idempotent: a worker that died after finishing the file but before reporting it left a
    # complete file; the rerun of its task only reads it back.
    reused = _complete(task.path)
    if not reused:
        render_lightfield(
            scene,
            task.path,
            RenderSettings(
                backend=s.backend,
                spp=s.spp,
                noise_target=s.noise_target,
                max_spp=s.max_spp,
                denoise=s.denoise,
                cross_view=s.cross_view,
                quality=s.quality,
                seed=task.seed % 2**24,
                linear="float16",
            ),
            overwrite=False,
        )
    t2 = time.perf_counter()
    with LightField(task.path, sandbox=False) as lf:  # just rendered here
        d = lf.gt_all("disparity")
        centre = lf.gt("disparity")
        classes = lf.material_classes
        material = lf.gt("material")
    fractions = {
        c: float((material == i).mean()) for i, c in enumerate(classes) if (material == i).any()
    }
    return {
        "status": "done",
        "seed": task.seed,
        "file": os.path.basename(task.path),
        "params": scene.params,
        "disparity_range_px": [float(np.nanmin(d)), float(np.nanmax(d))],  # over all views
        "centre_disparity_range_px": [float(np.nanmin(centre)), float(np.nanmax(centre))],
        "material_fractions": fractions,
        "objects": len(scene.objects),
        "timings_s": {"scene": round(t1 - t0, 3), "render": round(t2 - t1, 3)},
        "worker_pid": os.getpid(),
        "reused_file": reused,
    }


def load_manifest(path: str) -> dict:
    if not os.path.exists(path):
        return {}
    try:
        with open(path, "rb") as f:
            manifest = parse_json(f.read(), path, "the manifest")
    except OSError as exc:
        raise InputError(path, f"unreadable manifest ({exc.strerror})") from None
    if manifest.get("version") != MANIFEST_VERSION or not isinstance(manifest.get("scenes"), dict):
        raise InputError(path, "not an lfsynth dataset manifest")
    return manifest


def write_manifest(path: str, manifest: dict) -> None:
    """Write the manifest atomically (temporary file, fsync, rename)."""
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1, sort_keys=True)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _complete(path: str) -> bool:
    try:
        with LightField(path, sandbox=False):  # a file this generator wrote
            return True
    except Exception:  # noqa: BLE001 - missing, partial or broken: render it again
        signals.raise_if_stopped()
        return False


def generate(
    out_dir: str, settings: DatasetSettings, executor: cf.Executor, on_scene=None, attempts: int = 2
) -> dict:
    """Render ``settings.count`` random scenes into ``out_dir`` with ``executor``; returns the
    manifest.

    Scenes whose file is already complete are skipped. A scene whose task raises is submitted
    again; after ``attempts`` failures it is recorded as failed with its error and the run goes
    on. (A Dask worker that dies is handled by the scheduler, which reruns its tasks.)
    ``on_scene(name, record)`` is called after each scene finishes or fails.
    """
    manifest_path = os.path.join(out_dir, MANIFEST)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise InputError(out_dir, "exists and is not a folder; a dataset is a folder")
    if os.path.isdir(out_dir) and os.listdir(out_dir) and not os.path.exists(manifest_path):
        raise InputError(
            out_dir,
            f"holds files but no {MANIFEST}: not a dataset folder (give a new or empty folder, or "
            "the folder of an earlier run)",
        )
    os.makedirs(out_dir, exist_ok=True)
    manifest = load_manifest(manifest_path)
    shared = {k: v for k, v in asdict(settings).items() if k not in ("count", "threads_per_task")}
    shared = json.loads(json.dumps(shared))  # tuples as lists, as stored
    defaults = json.loads(
        json.dumps({f.name: f.default for f in fields(DatasetSettings) if f.name in shared})
    )
    if manifest and {k: manifest["settings"].get(k, defaults.get(k)) for k in shared} != shared:
        raise InputError(out_dir, "holds a dataset made with other settings; use another folder")
    manifest = manifest or {"version": MANIFEST_VERSION, "scenes": {}}
    manifest["settings"] = {
        **shared,
        "count": max(settings.count, manifest.get("settings", {}).get("count", 0)),
    }
    tasks = []
    for i in range(settings.count):
        name = scene_name(i)
        path = os.path.join(out_dir, f"{name}.h5")
        if manifest["scenes"].get(name, {}).get("status") == "done" and _complete(path):
            continue
        if _complete(path) and name not in manifest["scenes"]:
            manifest["scenes"][name] = {
                "status": "done",
                "seed": scene_seed(settings.seed, i),
                "file": f"{name}.h5",
                "note": "found complete on disk",
            }
            continue
        tasks.append(SceneTask(name, scene_seed(settings.seed, i), settings, path))
    write_manifest(manifest_path, manifest)
    failures: dict[str, int] = {}
    pending = {executor.submit(render_task, task): task for task in tasks}
    started = time.time()
    while pending:
        done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
        for future in done:
            task = pending.pop(future)
            try:
                record = future.result()
                record["attempts"] = failures.get(task.name, 0) + 1
            except Exception as exc:  # noqa: BLE001 - a scene's failure is recorded, the run goes on
                signals.raise_if_stopped()
                failures[task.name] = failures.get(task.name, 0) + 1
                if failures[task.name] < attempts:
                    pending[executor.submit(render_task, task)] = task
                    continue
                record = {
                    "status": "failed",
                    "seed": task.seed,
                    "attempts": failures[task.name],
                    "error": f"{type(exc).__name__}: {exc}",
                }
            manifest["scenes"][task.name] = record
            manifest["elapsed_s"] = round(time.time() - started, 2)
            write_manifest(manifest_path, manifest)
            if on_scene is not None:
                on_scene(task.name, record)
    return manifest


@contextmanager
def dask_executor(scheduler: str | None = None, workers: int | None = None):
    """Context manager yielding ``(client, executor)`` of a Dask cluster: the one at ``scheduler``
    (``tcp://host:8786``), or a new LocalCluster of ``workers`` spawned worker processes with one
    task slot each (default: one per 2 cores), closed again on exit."""
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        n = workers or max(1, (os.cpu_count() or 2) // 2)
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,
        )
        client = Client(cluster)
    try:
        yield client, client.get_executor()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
