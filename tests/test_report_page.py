"""The evaluation report: the BadPix curve by hand, and the page opened in a real browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import h5py
import numpy as np
import pytest

from lfsynth.analysis.metrics import badpix, badpix_curve
from lfsynth.cli.main import main


def test_badpix_curve_by_hand():
    gt = np.zeros(10)
    est = np.arange(1, 11) / 10.0  # errors 0.1 .. 1.0
    est[9] = np.nan  # bad in lfsynth mode, good in hci mode
    mask = np.ones(10, bool)
    curve = badpix_curve(est, gt, mask, thresholds=(0.05, 0.15, 0.55, 2.0))
    assert curve == {"threshold_px": [0.05, 0.15, 0.55, 2.0], "percent": [100.0, 90.0, 50.0, 10.0]}
    assert badpix_curve(est, gt, mask, thresholds=(0.55, 2.0), hci=True)["percent"] == [40.0, 0.0]
    assert badpix_curve(est, gt, mask, thresholds=(0.15,))["percent"][0] == badpix(
        est, gt, mask, 0.15
    )


def _scene_with_materials_and_layer1(plates_h5, tmp_path):
    """plates.h5 with a material GT (left half diffuse, right half glossy) and a second layer
    (the first pushed back by 0.5 px)."""
    path = tmp_path / "materials.h5"
    shutil.copy(plates_h5, path)
    with h5py.File(path, "r+") as f:
        disparity = f["gt/disparity"]
        material = f["gt"].create_dataset("material", shape=disparity.shape, dtype=np.uint8)
        for key, value in disparity.attrs.items():
            material.attrs[key] = value
        values = np.ones(disparity.shape, np.uint8)
        values[..., values.shape[-1] // 2 :] = 2
        material[...] = values
        material.attrs["classes"] = json.dumps(
            ["none", "diffuse", "glossy", "mirror", "glass", "emitter"]
        )
        layer1 = f.require_group("gt/layers/1")
        for name in ("disparity", "valid"):
            f.copy(f[f"gt/{name}"], layer1, name)
        layer1["disparity"][...] = layer1["disparity"][...] - 0.5
    return path


def test_the_report_page_renders_in_a_real_browser_with_every_figure_and_table(plates_h5, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.fail(
            "chromium not found: scripts/bootstrap.sh installs it (Debian package chromium)"
        )
    scene = _scene_with_materials_and_layer1(plates_h5, tmp_path)
    report = tmp_path / "report"
    assert main(["evaluate", str(scene), "--method", "double", "-o", str(report)]) == 0
    metrics = json.loads((report / "metrics.json").read_text())
    ((name, entry),) = metrics["scenes"].items()
    assert (
        set(entry["metrics"]["layer0"]["by_material"]) == {"diffuse", "glossy"}
        and "layer1" in entry["metrics"]
    )

    def opened() -> tuple[str, str]:
        run = subprocess.run(
            [
                chromium,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--enable-logging=stderr",
                "--v=0",
                "--virtual-time-budget=5000",
                "--dump-dom",
                (report / "index.html").as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert run.returncode == 0, run.stderr[-2000:]
        return run.stdout, run.stderr

    dom, log = opened()
    assert 'data-figures="2/2"' in dom, dom[-2000:]
    assert not re.search(r"Uncaught|CONSOLE.*[Ee]rror", log), log[-2000:]
    for heading in (
        "by material (layer 0)",
        "layer 1 (what mirrors and glass show)",
        "HCI benchmark protocol (the toolkit's metric ids)",
    ):
        assert heading in dom
    assert dom.count("<table") == 4 and "glossy" in dom and "found_pct" in dom and "q_25_100" in dom
    summary = (report / "summary.md").read_text()
    assert "By material (layer 0):" in summary and "Layer 1:" in summary
    # a figure that fails to load is counted and marked on the page
    (report / f"{name}_badpix.png").unlink()
    dom, _ = opened()
    assert 'data-figures="1/2"' in dom and f"missing figure: {name}_badpix.png" in dom


def test_several_methods_get_a_folder_each_and_one_comparison_page(plates_h5, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.fail(
            "chromium not found: scripts/bootstrap.sh installs it (Debian package chromium)"
        )
    report = tmp_path / "compared"
    assert (
        main(
            [
                "evaluate",
                str(plates_h5),
                "--method",
                "st",
                "--method",
                "stereo",
                "--range=-1:1.5",
                "-o",
                str(report),
            ]
        )
        == 0
    )
    each = {
        name: json.loads((report / name / "metrics.json").read_text()) for name in ("st", "stereo")
    }
    ((scene, st_entry),) = each["st"]["scenes"].items()
    assert (
        each["stereo"]["scenes"][scene]["metrics"]["layer0"]["all"]["mse100"]
        != st_entry["metrics"]["layer0"]["all"]["mse100"]
    )
    assert (report / f"{scene}_badpix_methods.png").is_file() and (
        report / "st" / "index.html"
    ).is_file()
    run = subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=5000",
            "--dump-dom",
            (report / "index.html").as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (
        'data-figures="1/1"' in run.stdout
        and 'href="st/index.html"' in run.stdout
        and 'href="stereo/index.html"' in run.stdout
    )
    summary = (report / "summary.md").read_text()
    assert f"{st_entry['metrics']['layer0']['all']['mse100']:.3f}" in summary
    assert (
        main(
            [
                "evaluate",
                str(plates_h5),
                "--method",
                "st",
                "--method",
                "stereo",
                "--baseline",
                str(report / "st" / "metrics.json"),
                "-o",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
