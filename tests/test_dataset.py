"""Randomized scenes, the Dask dataset generator (worker deaths, idempotence, failures), a light
field spread over a cluster, and the dataset export."""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import signal

import numpy as np
import pytest

import lfsynth
from lfsynth.cli.main import main
from lfsynth.core.raycast import RayCaster
from lfsynth.core.validate import validate
from lfsynth.synthesis.dataset.export import assign_splits, export_dataset
from lfsynth.synthesis.dataset.generate import DatasetSettings, dask_executor, generate, scene_seed
from lfsynth.synthesis.dataset.random_scene import random_scene
from lfsynth.synthesis.render import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene

TINY = dict(grid=(3, 3), resolution=(24, 24), spp=2, threads_per_task=1)


def test_random_scene_is_seeded_and_hits_the_disparity_range():
    a, b, c = (
        random_scene(5, (-1.5, 2.5), resolution=(64, 64)),
        random_scene(5, (-1.5, 2.5), resolution=(64, 64)),
        random_scene(6, (-1.5, 2.5), resolution=(64, 64)),
    )
    assert a.describe() == b.describe() and a.describe() != c.describe()
    centre = a.camera.replace(grid=(1, 1))
    d = a.camera.disparity_from_depth(RayCaster.from_scene(a).view(centre, 0, 0)["depth"])
    assert np.nanmin(d) == pytest.approx(-1.5, abs=1e-4) and np.nanmax(d) == pytest.approx(
        2.5, abs=1e-4
    )
    only_mirrors = random_scene(1, mirror_fraction=1.0, glass_fraction=0.0, resolution=(32, 32))
    classes = {o.material.material_class for o in only_mirrors.objects}
    assert "mirror" in classes and classes <= {
        "diffuse",
        "mirror",
        "emitter",
    }  # floor, backdrop, lights
    with pytest.raises(ValueError, match="sum to"):
        random_scene(1, mirror_fraction=0.7, glass_fraction=0.6)
    assert scene_seed(1, 0) != scene_seed(1, 1) and scene_seed(1, 0) == scene_seed(
        1, 0
    ) != scene_seed(2, 0)


def test_random_scenes_sample_light_and_surfaces_widely():
    """Over 24 seeds: named HDR environments and uniform skies, 0-2 area lights, photo textures;
    every scene has light (an environment, or a lamp under a plain sky)."""
    from lfsynth.synthesis.scene import lights
    from lfsynth.synthesis.scene.materials import Emitter

    environments, lamps, photos = set(), set(), 0
    for seed in range(24):
        scene = random_scene(seed, resolution=(16, 16), grid=(1, 1))
        image = [light for light in scene.lights if isinstance(light, lights.ImageEnvironment)]
        plain = [light for light in scene.lights if isinstance(light, lights.ConstantEnvironment)]
        assert len(image) + len(plain) == 1
        count = sum(isinstance(o.material, Emitter) for o in scene.objects)
        assert count >= 1 or image
        lamps.add(count)
        environments |= {light.texture.params["name"] for light in image}
        photos += sum(
            getattr(getattr(o.material, "color", None), "params", {}).get("kind") == "photo"
            for o in scene.objects
        )
    assert len(environments) >= 4 and lamps == {0, 1, 2} and photos >= 3


@pytest.fixture(scope="module")
def cluster():
    with dask_executor(workers=2) as pair:
        yield pair


def test_killing_a_worker_still_renders_every_scene_once(tmp_path):
    with dask_executor(workers=2) as (client, executor):
        settings = DatasetSettings(count=5, seed=3, **{**TINY, "resolution": (48, 48), "spp": 8})
        killed = []

        def kill_one(name, record):
            """After the first scene, SIGKILL the other worker: it is busy with the next scene."""
            if not killed:
                pids = [
                    pid for pid in client.run(os.getpid).values() if pid != record["worker_pid"]
                ]
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        manifest = generate(str(tmp_path), settings, executor, on_scene=kill_one)
    assert killed
    scenes = manifest["scenes"]
    assert sorted(scenes) == [f"scene_{i:05d}" for i in range(5)]
    assert all(r["status"] == "done" for r in scenes.values()), scenes
    assert sorted(f for f in os.listdir(tmp_path) if f.endswith(".h5")) == [
        f"scene_{i:05d}.h5" for i in range(5)
    ]
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".partial")]
    for name in scenes:
        assert validate(str(tmp_path / f"{name}.h5")) == []
    on_disk = json.loads((tmp_path / "manifest.json").read_text())
    assert on_disk["scenes"] == json.loads(json.dumps(scenes)) and on_disk["settings"]["count"] == 5
    for record in scenes.values():
        lo, hi = record[
            "centre_disparity_range_px"
        ]  # the centre view of an odd grid is the fitted one
        assert lo == pytest.approx(-2.0, abs=1e-3) and hi == pytest.approx(2.0, abs=1e-3)
        all_lo, all_hi = record["disparity_range_px"]
        assert all_lo <= lo and all_hi >= hi
        assert {"seed", "params", "material_fractions", "timings_s", "attempts"} <= set(record)


def test_rerun_renders_nothing_and_same_seed_same_scenes(tmp_path, cluster):
    _, executor = cluster
    settings = DatasetSettings(count=2, seed=9, **TINY)
    generate(str(tmp_path / "a"), settings, executor)
    stamps = {
        f: os.path.getmtime(tmp_path / "a" / f)
        for f in os.listdir(tmp_path / "a")
        if f.endswith(".h5")
    }
    again = []
    generate(str(tmp_path / "a"), settings, executor, on_scene=lambda n, r: again.append(n))
    assert again == []
    assert stamps == {f: os.path.getmtime(tmp_path / "a" / f) for f in stamps}
    generate(str(tmp_path / "b"), settings, executor)
    for name in stamps:
        with lfsynth.open(tmp_path / "a" / name) as x, lfsynth.open(tmp_path / "b" / name) as y:
            assert np.array_equal(x.views(), y.views())
    with pytest.raises(lfsynth.InputError, match="other settings"):
        generate(str(tmp_path / "a"), DatasetSettings(count=2, seed=10, **TINY), executor)


def test_a_scene_failing_twice_is_recorded_and_the_run_goes_on(tmp_path):
    """With a plain thread pool (any concurrent.futures executor works): a backend that cannot
    render."""
    settings = DatasetSettings(count=2, seed=1, **{**TINY, "backend": "no-such-renderer"})
    with cf.ThreadPoolExecutor(2) as executor:
        manifest = generate(str(tmp_path), settings, executor)
    for record in manifest["scenes"].values():
        assert record["status"] == "failed" and record["attempts"] == 2
        assert "unknown backend" in record["error"]


@pytest.mark.parametrize("source", ["pickled", "script"])
def test_one_light_field_spread_over_the_cluster_equals_a_local_render(tmp_path, cluster, source):
    """Rows of views as tasks: a Python-built scene travels pickled, a script's scene is rebuilt."""
    _, executor = cluster
    if source == "script":
        scene = build_scene("lambertian_small", {"seed": "4"})
        camera = scene.camera.replace(grid=(3, 3), resolution=(24, 32))
    else:
        scene = random_scene(2, resolution=(24, 32), grid=(3, 3))
        camera = scene.camera
    local, spread = str(tmp_path / "local.h5"), str(tmp_path / "spread.h5")
    render_lightfield(scene, local, RenderSettings(spp=4, seed=2), camera)
    render_lightfield(scene, spread, RenderSettings(spp=4, seed=2), camera, executor=executor)
    assert validate(spread) == []
    with lfsynth.open(local) as a, lfsynth.open(spread) as b:
        assert np.array_equal(a.views(), b.views())
        for name in ("depth", "labels", "edges"):
            assert np.array_equal(a.gt_all(name), b.gt_all(name), equal_nan=True)


def test_dataset_export_with_splits(tmp_path, cluster):
    _, executor = cluster
    generate(str(tmp_path / "ds"), DatasetSettings(count=4, seed=2, **TINY), executor)
    splits = export_dataset(str(tmp_path / "ds"), "hci2016", str(tmp_path / "out"), "2:1:1")
    assert sorted(splits.values()) == ["test", "train", "train", "val"]
    for name, part in splits.items():
        assert (tmp_path / "out" / part / name / "parameters.cfg").is_file()
    assert json.loads((tmp_path / "out" / "splits.json").read_text())["scenes"] == splits
    assert assign_splits(list(splits), "2:1:1", 2) == splits  # deterministic


def test_dataset_cli(tmp_path, capsys):
    out = tmp_path / "cli"
    args = [
        "dataset",
        "generate",
        "-o",
        str(out),
        "--count",
        "1",
        "--grid",
        "2x2",
        "--resolution",
        "16x16",
        "--spp",
        "2",
        "--noise-target",
        "0.01",
        "--max-spp",
        "6",
        "--denoise",
        "--workers",
        "1",
        "--disparity-range=-1:1",
    ]
    assert main(args) == 0, capsys.readouterr().err
    assert (
        json.loads((out / "manifest.json").read_text())["scenes"]["scene_00000"]["status"] == "done"
    )
    with lfsynth.open(
        out / "scene_00000.h5"
    ) as lf:  # denoised, rendered in rounds towards the target up to --max-spp
        quality = lf.image_quality()
        assert (
            quality["denoised"]
            and lf.render_data("denoised")[()].all()
            and np.all(lf.render_data("spp") == 6)
        )
        assert (
            quality["noise_target_dn"] == 0.01
            and quality["max_spp"] == 6
            and quality["views_over_target"] == 4
        )
    assert main(["dataset", "export", str(out), "--format", "hci2013", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "scene_00000.h5").is_file()
    capsys.readouterr()
    for bad, named in (
        (["--disparity-range=2:1"], "--disparity-range"),
        (["--workers", "0"], "--workers"),
        (["--mirror-fraction", "0.8", "--glass-fraction", "0.5"], "--glass-fraction"),
        (["--grid", "0x3"], "--grid"),
        (["--noise-target", "0"], "--noise-target"),
        (["--spp", "8", "--max-spp", "4"], "--max-spp"),
    ):
        assert main(["dataset", "generate", "-o", str(tmp_path / "bad"), "--count", "1", *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and named in err[0], err
    assert (
        main(
            [
                "dataset",
                "export",
                str(tmp_path / "nothing"),
                "--format",
                "hci2016",
                str(tmp_path / "y"),
            ]
        )
        == 2
    )
    assert "manifest.json" in capsys.readouterr().err
