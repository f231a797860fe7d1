"""``groundtruth evaluate``: ETH3D accuracy, completeness and F1, against hand-computed values
and on a registered synthetic capture scored with an estimator's depth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfsynth.analysis.accuracy import (
    ViewTruth,
    accuracy_completeness,
    evaluate_depth,
    evaluate_points,
)
from lfsynth.analysis.structure_tensor import structure_tensor
from lfsynth.cli.main import main
from lfsynth.core.lightfield import LightField
from lfsynth.core.pfm import write_pfm
from lfsynth.core.writer import LightFieldWriter
from lfsynth.groundtruth.register import RegisterSettings, register
from lfsynth.simulation.scanner import simulate_scans
from lfsynth.synthesis.render.pipeline import RenderSettings, render_lightfield
from lfsynth.synthesis.scene.scripts import build_scene


def test_accuracy_completeness_and_f1_by_hand():
    """Four GT points on a line 1 m apart; three reconstruction points: 1 mm and 4 mm off the
    first two, and a stray at 5 m. Distances, reconstruction to GT: 1 mm, 4 mm, 2 m; GT to
    reconstruction: 1 mm, 4 mm, ~1 m, 2 m. At 2 mm: accuracy 1/3, completeness 1/4, F1 2/7; at
    5 mm: 2/3, 1/2 and 4/7."""
    truth = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    reconstruction = np.array([[0.0, 0, 0.001], [1, 0, 0.004], [5, 0, 0]])
    rows = accuracy_completeness(reconstruction, truth, (0.002, 0.005))
    assert [r["accuracy"] for r in rows] == pytest.approx([1 / 3, 2 / 3])
    assert [r["completeness"] for r in rows] == pytest.approx([1 / 4, 1 / 2])
    assert [r["f1"] for r in rows] == pytest.approx([2 / 7, 4 / 7])
    assert accuracy_completeness(np.zeros((0, 3)), truth, (0.01,))[0] == {
        "tolerance_m": 0.01,
        "accuracy": 0.0,
        "completeness": 0.0,
        "f1": 0.0,
    }


def _plane_truth():
    """A fronto-parallel plane 1 m in front of the centre view of a 48x64 camera, the left
    quarter invalid."""
    camera = build_scene("scanned_objects").camera.replace(grid=(3, 3), resolution=(48, 64))
    depth = np.full((48, 64), 1.0, np.float32)
    valid = np.ones((48, 64), bool)
    valid[:, :16] = False
    return ViewTruth(depth, valid, camera, camera.center_view)


def test_depth_map_scores_follow_the_offset_and_the_mask():
    """The truth scores 1 everywhere; a map 3 mm behind it is inaccurate at 2 mm (its nearest
    GT point is 3 mm away: neighbouring pixels lie farther off) and exact at 5 mm; a map that
    misses half the valid pixels is accurate but half complete; estimates on invalid pixels do
    not count."""
    truth = _plane_truth()
    assert all(r["f1"] == 1.0 for r in evaluate_depth(truth, truth.depth)["tolerances"])
    behind = evaluate_depth(truth, truth.depth + 0.003, (0.002, 0.005))["tolerances"]
    assert (
        behind[0]["accuracy"] == 0 and behind[1]["accuracy"] == 1 and behind[1]["completeness"] == 1
    )
    half = truth.depth.copy()
    half[:, 40:] = np.nan
    half[:, :16] = 7.0  # wrong, but where the GT is invalid
    scored = evaluate_depth(truth, half, (0.001,))
    row = scored["tolerances"][0]
    assert row["accuracy"] == 1 and row["completeness"] == pytest.approx(24 / 48, abs=0.03)
    assert scored["points"] == 48 * 24 and np.isnan(scored["error_m"][:, :16]).all()


def test_point_clouds_count_only_on_valid_pixels():
    truth = _plane_truth()
    on_plane = truth.points()
    hidden = truth.camera.back_project(
        np.array([[5.0, 20.0]]), np.array([1.0]), *truth.view
    )  # an invalid pixel
    behind = truth.camera.back_project(np.array([[30.0, 20.0]]), np.array([-1.0]), *truth.view)
    scored = evaluate_points(truth, np.vstack([on_plane, hidden, behind]), (0.001,))
    assert scored["points"] == len(on_plane) and scored["points_outside"] == 2
    assert scored["tolerances"][0]["f1"] == 1.0


def test_cli_scores_an_estimators_depth_on_a_registered_capture(tmp_path, capsys):
    """Render, simulate scans and picks, register (centre view), then score the structure
    tensor's disparity and the renderer's own depth against the registered GT. The renderer's
    depth agrees with the registered GT to a few mm (F1 >= 0.95 at 5 mm); the estimator's
    depth scores lower and F1 grows with the tolerance."""
    _registered_capture(tmp_path)
    scored = _estimate_scored(tmp_path, capsys)
    _rendered_depth_scores_higher(tmp_path, scored)
    _report_scores_the_same(tmp_path, capsys, scored)
    _small_depth_refused(tmp_path, capsys)


def _registered_capture(tmp_path):
    """``lf.h5`` rendered, scans and picks simulated in ``sim``, registered into ``gt.h5``; the
    structure tensor's disparity in ``st.pfm`` and the rendered depth in ``rendered.pfm``."""
    scene = build_scene("scanned_objects")
    render_lightfield(
        scene,
        str(tmp_path / "lf.h5"),
        RenderSettings(spp=8),
        scene.camera.replace(grid=(5, 5), resolution=(192, 256)),
    )
    simulate_scans(str(tmp_path / "lf.h5"), scene, str(tmp_path / "sim"), seed=1, spacing_m=2e-3)
    register(
        str(tmp_path / "lf.h5"),
        [(str(tmp_path / "sim" / "scan.ply"), "object")],
        str(tmp_path / "sim" / "picks.csv"),
        str(tmp_path / "gt.h5"),
        RegisterSettings.from_flat(coverage="center", poisson_depth=9, auto=True),
    )
    with LightField(str(tmp_path / "lf.h5")) as lf:
        estimate = structure_tensor(lf.views(), lf.camera)
        rendered = lf.gt("depth", *lf.camera.center_view)
    write_pfm(str(tmp_path / "st.pfm"), estimate.disparity.astype(np.float32))
    write_pfm(str(tmp_path / "rendered.pfm"), rendered.astype(np.float32))


def _estimate_scored(tmp_path, capsys) -> dict:
    """``groundtruth evaluate --disparity st.pfm``: its scores, F1 growing with the tolerance."""
    assert (
        main(
            [
                "groundtruth",
                "evaluate",
                str(tmp_path / "gt.h5"),
                "--disparity",
                str(tmp_path / "st.pfm"),
            ]
        )
        == 0
    )
    shown = capsys.readouterr().out
    assert "accuracy  completeness" in shown and "st_eval.json" in shown
    scored = json.loads((tmp_path / "st_eval.json").read_text())
    assert (tmp_path / "st_eval.png").stat().st_size > 10000
    f1 = [r["f1"] for r in scored["tolerances"]]
    assert f1 == sorted(f1) and f1[-1] > 0.5 and f1[0] < f1[-1]
    return scored


def _rendered_depth_scores_higher(tmp_path, scored):
    assert (
        main(
            [
                "groundtruth",
                "evaluate",
                str(tmp_path / "gt.h5"),
                "--depth",
                str(tmp_path / "rendered.pfm"),
                "-o",
                str(tmp_path / "rendered.json"),
            ]
        )
        == 0
    )
    exact = json.loads((tmp_path / "rendered.json").read_text())
    at_5mm = next(r for r in exact["tolerances"] if r["tolerance_m"] == 0.005)
    assert (
        at_5mm["f1"] >= 0.95
        and at_5mm["f1"] > next(r for r in scored["tolerances"] if r["tolerance_m"] == 0.005)["f1"]
    )


def _report_scores_the_same(tmp_path, capsys, scored):
    # the evaluation report scores an estimator against the registered GT the same way
    assert (
        main(
            ["evaluate", str(tmp_path / "gt.h5"), "--method", "st", "-o", str(tmp_path / "report")]
        )
        == 0
    )
    capsys.readouterr()
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    entry = next(iter(metrics["scenes"].values()))["accuracy_completeness"]
    assert [r["tolerance_m"] for r in entry["tolerances"]] == [
        r["tolerance_m"] for r in scored["tolerances"]
    ] and entry["truth_points"] == scored["truth_points"]
    assert "Against the registered scans" in (tmp_path / "report" / "index.html").read_text()


def _small_depth_refused(tmp_path, capsys):
    # bad input: one line, non-zero exit, nothing written
    write_pfm(str(tmp_path / "small.pfm"), np.zeros((10, 10), np.float32))
    assert (
        main(
            [
                "groundtruth",
                "evaluate",
                str(tmp_path / "gt.h5"),
                "--depth",
                str(tmp_path / "small.pfm"),
            ]
        )
        != 0
    )
    err = capsys.readouterr().err
    assert "small.pfm" in err and "10x10 px" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "small_eval.json").exists()


@pytest.mark.parametrize(
    "argv, named, problem",
    [
        (
            ["groundtruth", "simulate", "scanned_objects", "--intensity-only"],
            "--intensity-only",
            "PLY holds no intensity",
        ),
        (
            [
                "groundtruth",
                "simulate",
                "scanned_objects",
                "--stations",
                "2",
                "--scan-format",
                "e57",
                "--intensity-only",
                "--scanner-colors",
            ],
            "--intensity-only",
            "has no colours",
        ),
        (
            ["groundtruth", "simulate", "scanned_objects", "--unaligned"],
            "--unaligned",
            "needs --stations",
        ),
        (
            ["groundtruth", "evaluate", "gt.h5"],
            "gt.h5",
            "exactly one of --depth, --disparity or --points",
        ),
        (
            ["groundtruth", "evaluate", "gt.h5", "--depth", "d.pfm", "--tolerances-mm", "1,-2"],
            "--tolerances-mm",
            "positive tolerances",
        ),
        (
            ["groundtruth", "evaluate", "gt.h5", "--depth", "d.pfm", "--view", "1"],
            "--view",
            "expected V,H",
        ),
        (
            [
                "groundtruth",
                "register",
                "lf.h5",
                "--scan",
                "s.ply",
                "--points",
                "p.csv",
                "--min-overlap",
                "1.5",
            ],
            "--min-overlap",
            "<= 1",
        ),
    ],
)
def test_bad_new_options_are_one_line(tmp_path, capsys, monkeypatch, argv, named, problem):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "-o", str(tmp_path / "out")]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("lfsynth:")]
    assert len(lines) == 1 and named in lines[0] and problem in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_evaluate_scores_rendered_truth_and_refuses_a_file_without_ground_truth(tmp_path, capsys):
    """A rendered light field's own GT (depth and validity) scores its depth at F1 = 1; a
    capture without GT is refused with one line naming it, and nothing is written."""
    scene = build_scene("scanned_objects")
    camera = scene.camera.replace(grid=(3, 3), resolution=(24, 32))
    render_lightfield(scene, str(tmp_path / "lf.h5"), RenderSettings(spp=1), camera)
    with LightField(str(tmp_path / "lf.h5")) as lf:
        write_pfm(str(tmp_path / "d.pfm"), lf.gt("depth", *camera.center_view).astype(np.float32))
    assert (
        main(
            [
                "groundtruth",
                "evaluate",
                str(tmp_path / "lf.h5"),
                "--depth",
                str(tmp_path / "d.pfm"),
                "--tolerances-mm",
                "0.1",
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "d_eval.json").read_text())["tolerances"][0]["f1"] == 1.0
    with LightFieldWriter(
        str(tmp_path / "capture.h5"), camera, source="test", scene="grey", category="capture"
    ) as writer:
        for v, h in writer.pending():
            writer.write_view(v, h, np.full((24, 32, 3), 128, np.uint8))
    capsys.readouterr()
    assert (
        main(
            [
                "groundtruth",
                "evaluate",
                str(tmp_path / "capture.h5"),
                "--depth",
                str(tmp_path / "d.pfm"),
                "-o",
                str(tmp_path / "c.json"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert (
        "capture.h5: holds no registered ground truth" in err
        and len(err.strip().splitlines()) == 1
        and not (tmp_path / "c.json").exists()
    )
