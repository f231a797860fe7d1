"""The evaluation report: the BadPix curve by hand, and the page opened in a real browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from helpers import scene_with_materials_and_layer1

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


def test_the_report_page_renders_in_a_real_browser_with_every_figure_and_table(plates_h5, tmp_path):
    """A dataset folder of two scenes (one with a glossy half, one with a mirror half), given as
    the folder: the page shows the dataset table with its mean and median rows and links its CSV
    and LaTeX files, the scenes are named by their files, and the mirror scene's layer-1 tables
    show the share found and the layer lock."""
    import csv

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.fail(
            "chromium not found: scripts/bootstrap.sh installs it (Debian package chromium)"
        )
    dataset = tmp_path / "ds"
    dataset.mkdir()
    for right in ("glossy", "mirror"):
        scene_with_materials_and_layer1(plates_h5, dataset, right=right)
    (dataset / "manifest.json").write_text("{}")  # what else a dataset folder holds is passed over
    report = tmp_path / "report"
    assert main(["evaluate", str(dataset), "--method", "double", "-o", str(report)]) == 0
    metrics = json.loads((report / "metrics.json").read_text())
    assert set(metrics["scenes"]) == {"materials_glossy", "materials_mirror"}  # not "plates"
    entry = metrics["scenes"]["materials_mirror"]["metrics"]
    assert set(entry["layer0"]["by_material"]) == {"diffuse", "mirror"} and "layer1" in entry
    assert entry["layer_lock"]["mirror"]["pixels"] > 0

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
    assert 'data-figures="4/4"' in dom, dom[-2000:]
    assert not re.search(r"Uncaught|CONSOLE.*[Ee]rror", log), log[-2000:]
    dataset_table = re.search(r"<table[^>]*id=\"dataset\".*?</table>", dom, re.S)
    assert dataset_table, dom[:3000]
    for row in ("materials_glossy", "materials_mirror", ">mean<", ">median<"):
        assert row in dataset_table.group(0), row
    for stem in ("dataset", "materials", "layer1", "layer_lock"):
        assert f'id="{stem}"' in dom, stem
        assert f'href="tables/{stem}.csv"' in dom and f'href="tables/{stem}.tex"' in dom
    for heading in (
        "by material (layer 0)",
        "layer 1 (what mirrors and glass show)",
        "layer lock of the estimate on mirrors and glass",
        "HCI benchmark protocol (the toolkit's metric ids)",
    ):
        assert heading in dom, heading
    assert "found_pct" in dom and "neither_pct" in dom and "q_25_100" in dom
    rows = list(csv.DictReader((report / "tables" / "dataset.csv").open()))
    assert [r["name"] for r in rows] == ["materials_glossy", "materials_mirror", "mean", "median"]
    mean = np.mean([float(r["mse100"]) for r in rows[:2]])
    assert float(rows[2]["mse100"]) == pytest.approx(mean)
    latex = (report / "tables" / "dataset.tex").read_text()
    assert "\\toprule" in latex and "\\bottomrule" in latex and "materials\\_mirror" in latex
    summary = (report / "summary.md").read_text()
    assert "By material (layer 0):" in summary and "Layer 1:" in summary
    # a figure that fails to load is counted and marked on the page
    (report / "materials_mirror_badpix.png").unlink()
    dom, _ = opened()
    assert 'data-figures="3/4"' in dom and "missing figure: materials_mirror_badpix.png" in dom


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
    # the paper's table: a row per method, the better of each column in bold, in every format
    table = re.search(r"<table[^>]*id=\"dataset\".*?</table>", run.stdout, re.S).group(0)
    assert ">st<" in table and ">stereo<" in table
    mse = {m: each[m]["scenes"][scene]["metrics"]["layer0"]["all"]["mse100"] for m in each}
    best = min(mse, key=mse.get)
    assert f"<b>{mse[best]:.3f}</b>" in table and f"<b>{max(mse.values()):.3f}</b>" not in table
    latex = (report / "tables" / "dataset.tex").read_text()
    assert f"\\textbf{{{mse[best]:.3f}}}" in latex and "\\toprule" in latex
    assert f"**{mse[best]:.3f}**" in summary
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
