"""``--device auto|cpu|gpu``: a GPU when there is one, the same images as the CPU within noise."""

from __future__ import annotations

import numpy as np
import pytest

from lfsynth.cli.main import main
from lfsynth.synthesis.render import RenderSettings
from lfsynth.synthesis.render.devices import mitsuba_has_gpu, resolve_device
from lfsynth.synthesis.render.pipeline import make_renderer
from lfsynth.synthesis.scene.scripts import build_scene

GPU = mitsuba_has_gpu()


@pytest.mark.skipif(GPU, reason="this machine has a GPU")
@pytest.mark.parametrize("backend", ["mitsuba", "blender"])
def test_gpu_without_a_gpu_is_one_line(tmp_path, capsys, backend):
    out = tmp_path / "g.h5"
    assert (
        main(
            [
                "render",
                "lambertian_small",
                "-o",
                str(out),
                "--backend",
                backend,
                "--device",
                "gpu",
                "--grid",
                "1x1",
                "--resolution",
                "8x8",
                "--spp",
                "2",
            ]
        )
        == 2
    )
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(
        "lfsynth: error: --device: gpu: no GPU to render on"
    ), lines
    assert not out.exists()
    assert resolve_device("auto", backend) == "cpu" and resolve_device("cpu", backend) == "cpu"


@pytest.mark.skipif(not GPU, reason="no GPU: Dr.Jit's CUDA backend does not start")
def test_gpu_render_equals_the_cpu_render_within_noise():
    scene = build_scene("lambertian_small")
    camera = scene.camera.replace(grid=(1, 1), resolution=(48, 48))
    images = {}
    for device in ("cpu", "gpu"):
        renderer = make_renderer(scene, camera, RenderSettings(device=device))
        assert renderer.versions()["device"] == device
        images[device] = renderer.render_pass([(0, 0)], 1024, 1)[0]["color"]
    assert np.mean(images["gpu"]) == pytest.approx(np.mean(images["cpu"]), rel=0.01)
    assert np.median(np.abs(images["gpu"] - images["cpu"])) < 0.01
