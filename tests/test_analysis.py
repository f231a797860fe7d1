"""Estimators on synthetic EPIs with known slopes, the metrics on hand-computed cases and on the
HCI backgammon GT, and the regression harness (CLI, report, pytest plugin)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import scene_with_materials_and_layer1

from lfsynth.analysis import (
    double_orientation,
    stereo,
    structure_tensor,
    structure_tensor_refocus,
    tv_l1,
)
from lfsynth.analysis.metrics import badpix, border_mask, bumpiness, metrics, mse100, q25
from lfsynth.analysis.report import evaluate_scenes, regressions, resolve_estimator
from lfsynth.cli.main import main
from lfsynth.core.errors import InputError
from lfsynth.core.lightfield import LightField
from lfsynth.core.pfm import read_pfm, write_pfm


def texture(x, y, seed=0, n=12):
    """A smooth band-limited random pattern in [0, 1]."""
    rng = np.random.default_rng(seed)
    out = np.zeros(np.broadcast(x, y).shape)
    for _ in range(n):
        fx, fy = rng.uniform(-0.35, 0.35, 2)
        out += rng.uniform(0.3, 1) * np.sin(fx * x + fy * y + rng.uniform(0, 6.28))
    return 0.5 + out / n


def synthetic(d, second=None, V=9, H=9, Y=48, X=64, alpha=0.5):
    """Views of a fronto-parallel pattern of disparity d (plus, optionally, a second overlaid
    one)."""
    ys, xs = np.mgrid[0:Y, 0:X].astype(np.float64)
    views = np.zeros((V, H, Y, X, 1), np.float32)
    for v in range(V):
        for h in range(H):
            img = texture(xs + d * (h - H // 2), ys + d * (v - V // 2))
            if second is not None:
                img = (1 - alpha) * img + alpha * texture(
                    xs + second * (h - H // 2), ys + second * (v - V // 2), seed=7
                )
            views[v, h, ..., 0] = img
    return views


@pytest.mark.parametrize("d", [-1.0, -0.6, 0.0, 0.35, 1.0])
def test_structure_tensor_recovers_known_slopes(d):
    est = structure_tensor(synthetic(d))
    assert np.abs(est.disparity[8:-8, 8:-8] - d).max() < 0.01
    assert est.confidence[8:-8, 8:-8].min() > 0.9


def test_structure_tensor_all_views():
    """Views on the centre row or column are as exact as the centre; towards the grid corners the
    EPI support becomes one-sided (measured up to 0.06 px at d = 0.5)."""
    est = structure_tensor(synthetic(0.5), all_views=True)
    assert est.disparity.shape == (9, 9, 48, 64)
    err = np.abs(est.disparity[:, :, 8:-8, 8:-8] - 0.5).max(axis=(2, 3))
    assert err[4, :].max() < 0.01 and err[:, 4].max() < 0.01
    assert err.max() < 0.07


@pytest.mark.parametrize("d", [-3.0, -1.7, 2.4, 3.0])
def test_refocusing_recovers_large_disparities(d):
    est = structure_tensor_refocus(synthetic(d, Y=64, X=80), disparity_range=(-4, 4))
    assert np.abs(est.disparity[15:-15, 15:-15] - d).max() < 0.01


def test_double_orientation_separates_two_layers():
    est = double_orientation(synthetic(0.4, second=-0.6))
    found = est.layer_valid[1][8:-8, 8:-8]
    assert found.mean() > 0.9
    front, back = est.disparity[8:-8, 8:-8][found], est.layers[1][8:-8, 8:-8][found]
    assert (
        np.percentile(np.abs(front - 0.4), 90) < 0.05
        and np.percentile(np.abs(back + 0.6), 90) < 0.05
    )
    single = double_orientation(synthetic(0.3))  # one layer only: no second layer claimed
    assert single.layer_valid[1][8:-8, 8:-8].mean() < 0.2
    assert np.abs(single.disparity[8:-8, 8:-8] - 0.3).max() < 0.01


def test_stereo_baseline():
    est = stereo(synthetic(1.3), disparity_range=(-2, 2), labels=41)
    assert np.abs(est.disparity[8:-8, 8:-8] - 1.3).max() < 0.05


def test_tv_l1_removes_noise_and_keeps_edges():
    truth = np.zeros((40, 60), np.float32)
    truth[:, 30:] = 1.0
    image = np.repeat(truth[..., None], 3, axis=2) * 0.8 + 0.1
    noisy = truth + np.random.default_rng(0).normal(0, 0.15, truth.shape).astype(np.float32)
    out = tv_l1(noisy, image, lam=1.0, iterations=200)
    assert np.mean((out - truth) ** 2) < 0.25 * np.mean((noisy - truth) ** 2)
    assert out[:, 27].mean() < 0.2 and out[:, 32].mean() > 0.8  # the step stays sharp


def test_metrics_by_hand():
    gt = np.zeros((4, 4), np.float32)
    est = np.zeros((4, 4), np.float32)
    est[0, :4] = [0.005, 0.02, 0.05, 0.1]
    est[1, 0] = np.nan
    mask = np.ones((4, 4), bool)
    # lfsynth mode: NaN is bad and left out of the MSE
    assert mse100(est, gt, mask) == pytest.approx(
        100 * (0.005**2 + 0.02**2 + 0.05**2 + 0.1**2) / 15
    )
    assert badpix(est, gt, mask, 0.01) == pytest.approx(100 * 4 / 16)
    assert badpix(est, gt, mask, 0.03) == pytest.approx(100 * 3 / 16)
    assert badpix(est, gt, mask, 0.07) == pytest.approx(100 * 2 / 16)
    assert q25(est, gt, mask) == pytest.approx(0.0)
    # HCI mode: NaN counts as good
    assert badpix(est, gt, mask, 0.07, hci=True) == pytest.approx(100 * 1 / 16)
    m = metrics(est, gt, mask)
    assert m["invalid_pct"] == pytest.approx(100 / 16) and m["pixels"] == 16
    # bumpiness on the toolkit's scale (derivatives 2 on a unit ramp): zero for a plane,
    # 100 * 4 * 2k for a parabola k x^2 (interior), clipped at 0.05: 0.01 x^2 scores 5.0
    ys, xs = np.mgrid[0:30, 0:30].astype(np.float32)
    inner = border_mask((30, 30), 5)
    assert bumpiness(0.01 * xs + 0.02 * ys + 3, np.zeros((30, 30)), inner) == pytest.approx(
        0.0, abs=1e-5
    )  # float32 input
    assert bumpiness(0.001 * xs**2, np.zeros((30, 30)), inner) == pytest.approx(0.8, rel=1e-5)
    assert bumpiness(0.01 * xs**2, np.zeros((30, 30)), inner) == pytest.approx(5.0, rel=1e-6)
    holed = 0.001 * xs**2
    holed[15, 15] = np.nan  # its 5 x 5 stencil scores the clip, not a smooth zero
    assert bumpiness(holed, np.zeros((30, 30)), inner) == pytest.approx(
        (0.8 * (400 - 25) + 5.0 * 25) / 400, rel=1e-5
    )
    assert bumpiness(holed, np.zeros((30, 30)), inner, hci=True) == pytest.approx(
        0.8, rel=1e-5
    )  # the toolkit drops them


def test_q25_and_infinite_estimates_follow_the_toolkit():
    """Q25 is the sorted error at index floor(0.25 n), not an interpolated percentile; in hci
    mode a NaN estimate is good in BadPix, an infinite one bad, and both are left out of MSE
    and Q25 (the toolkit's rules)."""
    gt = np.zeros(10)
    est = np.arange(1, 11) / 10.0  # errors 0.1 .. 1.0
    mask = np.ones(10, bool)
    assert q25(est, gt, mask) == pytest.approx(30.0)  # sorted[2]; np.percentile would give 32.5
    est[9] = np.inf
    est[8] = np.nan
    assert badpix(est, gt, mask, 0.85) == pytest.approx(20.0) and badpix(
        est, gt, mask, 0.85, hci=True
    ) == pytest.approx(10.0)
    assert (
        mse100(est, gt, mask, hci=True)
        == mse100(est, gt, mask)
        == pytest.approx(100 * np.mean((np.arange(1, 9) / 10.0) ** 2))
    )
    assert q25(est, gt, mask, hci=True) == pytest.approx(30.0)  # eight finite errors, sorted[2]
    assert (
        q25(np.r_[np.full(8, np.inf), est[:2]], np.zeros(10), mask) == np.inf
    )  # lfsynth: missing is worst
    assert q25(np.r_[np.full(8, np.inf), est[:2]], np.zeros(10), mask, hci=True) == pytest.approx(
        10.0
    )


def test_metrics_of_a_known_perturbation_of_backgammon(backgammon):
    gt = read_pfm(backgammon / "gt_disp_lowres.pfm")
    mask = border_mask(gt.shape)
    est = gt.copy()
    est[100:164, 200:264] += 0.05  # a 64 x 64 block inside the border
    n = mask.sum()
    assert mse100(est, gt, mask) == pytest.approx(100 * 0.05**2 * 4096 / n, rel=1e-4)
    assert badpix(est, gt, mask, 0.03) == pytest.approx(100 * 4096 / n, rel=1e-6)
    assert badpix(est, gt, mask, 0.07) == 0.0
    assert metrics(gt, gt, mask)["mse100"] == 0.0


def test_harness_catches_a_regression_and_passes_an_unchanged_estimator(scene_h5, tmp_path):
    _, st = resolve_estimator("st")
    baseline = evaluate_scenes([scene_h5], st)
    assert regressions(evaluate_scenes([scene_h5], st), baseline) == []

    def biased(views, camera):
        est = st(views, camera)
        est.disparity = est.disparity + 0.1
        return est

    problems = regressions(evaluate_scenes([scene_h5], biased), baseline)
    assert any("mse100" in p for p in problems) and any("badpix_0.07" in p for p in problems)


def test_estimate_and_evaluate_cli(scene_h5, tmp_path, capsys):
    _estimate_writes_every_format(scene_h5, tmp_path)
    report = _evaluate_and_score_the_same_as_a_submission(scene_h5, tmp_path)
    _baseline_passes_unchanged_and_fails_worse(scene_h5, tmp_path, report, capsys)
    _bad_arguments_give_one_line(scene_h5, tmp_path, capsys)


def _estimate_writes_every_format(scene_h5, tmp_path):
    for ext in ("pfm", "png", "h5"):
        assert (
            main(["estimate", scene_h5, "--method", "st", "-o", str(tmp_path / f"est.{ext}")]) == 0
        )
    assert (
        main(["estimate", scene_h5, "--method", "double", "-o", str(tmp_path / "double.h5")]) == 0
    )


def _evaluate_and_score_the_same_as_a_submission(scene_h5, tmp_path) -> Path:
    """``evaluate --method st`` writes its report; the same estimate (``est.pfm``) as a
    benchmark-style submission scores the same."""
    report = tmp_path / "report"
    assert main(["evaluate", scene_h5, "--method", "st", "-o", str(report)]) == 0
    for name in ("metrics.json", "summary.md", "index.html"):
        assert (report / name).is_file()
    scene = json.loads((report / "metrics.json").read_text())
    ((name, entry),) = scene["scenes"].items()
    assert (report / f"{name}.png").is_file()
    # the same estimate as a benchmark-style submission scores the same
    predictions = tmp_path / "submission"
    predictions.mkdir()
    (tmp_path / "est.pfm").rename(predictions / f"{name}.pfm")
    assert (
        main(["evaluate", scene_h5, "--predictions", str(predictions), "-o", str(tmp_path / "r2")])
        == 0
    )
    again = json.loads((tmp_path / "r2" / "metrics.json").read_text())["scenes"][name]["metrics"][
        "layer0"
    ]["all"]
    assert again["mse100"] == pytest.approx(entry["metrics"]["layer0"]["all"]["mse100"], rel=1e-6)
    return report


def _baseline_passes_unchanged_and_fails_worse(scene_h5, tmp_path, report, capsys):
    # an unchanged method passes its baseline; a worse one (stereo on a tiny range) exits 1
    assert (
        main(
            [
                "evaluate",
                scene_h5,
                "--method",
                "st",
                "--baseline",
                str(report / "metrics.json"),
                "-o",
                str(tmp_path / "r3"),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert (
        main(
            [
                "evaluate",
                scene_h5,
                "--method",
                "stereo",
                "--range=0:0.1",
                "--baseline",
                str(report / "metrics.json"),
                "-o",
                str(tmp_path / "r4"),
            ]
        )
        == 1
    )
    assert "regressed" in capsys.readouterr().out


def _bad_arguments_give_one_line(scene_h5, tmp_path, capsys):
    for args, named in (
        (["estimate", scene_h5, "-o", str(tmp_path / "x.txt")], "x.txt"),
        (["evaluate", scene_h5, "-o", str(tmp_path / "r5")], "give one of"),
        (
            ["evaluate", scene_h5, "--method", "st", "--method", "st", "-o", str(tmp_path / "r8")],
            "twice",
        ),
        (
            ["evaluate", scene_h5, "--estimator", "no_such_module:f", "-o", str(tmp_path / "r6")],
            "no_such_module",
        ),
        (
            [
                "evaluate",
                scene_h5,
                "--method",
                "st",
                "--baseline",
                str(tmp_path / "est.png"),
                "-o",
                str(tmp_path / "r7"),
            ],
            "est.png",
        ),
    ):
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and named in err[0], err


def test_a_submission_in_the_benchmark_layout_with_runtime_and_layer1(scene_h5, tmp_path):
    """``disp_maps/<scene>.pfm``, ``disp_maps/<scene>_layer1.pfm`` and ``runtimes/<scene>.txt``:
    the runtime reported is the one the submission states, and the second layer is scored
    against the GT's layer 1; a runtime file that is not a number is refused by name."""
    two_layer = tmp_path / "two_layer.h5"
    shutil.copy(scene_h5, two_layer)
    with h5py.File(two_layer, "r+") as f:  # a second layer: the first pushed back by 0.5 px
        layer1 = f.require_group("gt/layers/1")
        for name in ("disparity", "valid"):
            f.copy(f[f"gt/{name}"], layer1, name)
        layer1["disparity"][...] = layer1["disparity"][...] - 0.5
    with LightField(str(two_layer)) as lf:
        scene, gt, gt1 = lf.scene or "two_layer", lf.gt("disparity"), lf.gt("disparity", layer=1)
    submission = tmp_path / "method"
    (submission / "disp_maps").mkdir(parents=True)
    (submission / "runtimes").mkdir()
    write_pfm(submission / "disp_maps" / f"{scene}.pfm", gt)
    found = np.where(
        np.arange(gt1.shape[1])[None, :] < gt1.shape[1] // 2, gt1 + 0.1, np.nan
    ).astype(np.float32)  # left half found, 0.1 px off
    write_pfm(submission / "disp_maps" / f"{scene}_layer1.pfm", found)
    (submission / "runtimes" / f"{scene}.txt").write_text("12.5\n")
    report = evaluate_scenes([str(two_layer)], predictions=str(submission))
    entry = report["scenes"]["two_layer"]  # the report names the scene by its file
    assert entry["seconds"] == 12.5 and entry["metrics"]["layer0"]["all"]["mse100"] == 0.0
    layer1_metrics = entry["metrics"]["layer1"]["all"]
    assert layer1_metrics["found_pct"] == pytest.approx(50.0, abs=2.0) and layer1_metrics[
        "badpix_0.07"
    ] == pytest.approx(100.0)
    (submission / "runtimes" / f"{scene}.txt").write_text("fast\n")
    with pytest.raises(InputError) as caught:
        evaluate_scenes([str(two_layer)], predictions=str(submission))
    assert caught.value.path.endswith(f"runtimes/{scene}.txt")
    (submission / "runtimes" / f"{scene}.txt").unlink()
    assert (
        evaluate_scenes([str(two_layer)], predictions=str(submission))["scenes"]["two_layer"][
            "seconds"
        ]
        is None
    )


def test_the_documented_estimator_example_runs_from_its_file(scene_h5, tmp_path, monkeypatch):
    """docs/estimators.md's worked example, saved as ``sweep.py`` and named by its path, scores
    the analytic plates (exact GT) better than a constant guess of the range's middle."""
    text = (Path(__file__).parents[1] / "docs" / "estimators.md").read_text()
    section = text[text.index("### Your own estimator") :]
    code = section[section.index("```python\n") + 10 :]
    (tmp_path / "sweep.py").write_text(code[: code.index("```")])
    monkeypatch.chdir(tmp_path)
    with LightField(scene_h5) as lf:
        gt = lf.gt("disparity")
    low, high = np.nanpercentile(gt, 1) - 0.25, np.nanpercentile(gt, 99) + 0.25
    argv = ["evaluate", scene_h5, "--estimator", "./sweep.py:sweep", f"--range={low}:{high}"]
    assert main([*argv, "-o", str(tmp_path / "r")]) == 0
    scenes = json.loads((tmp_path / "r" / "metrics.json").read_text())["scenes"]
    score = scenes["plates"]["metrics"]["layer0"]["all"]["mse100"]
    constant = float(100 * np.nanmean((gt[15:-15, 15:-15] - 0.5 * (low + high)) ** 2))
    assert score < 0.5 * constant, (score, constant)


def test_layer_lock_by_hand():
    """Which layer an estimate is nearest where the two layers are 1 px apart (threshold
    0.15 px): ties within the threshold go to layer 0, NaN and in-between values to neither,
    and a pixel whose layers are closer than twice the threshold is not scored."""
    from lfsynth.analysis.metrics import layer_lock

    est = np.array([0.0, 0.1, 0.15, 0.2, 0.5, np.nan, 0.9, 1.0, 1.1, 1.15, 0.0])
    gt0 = np.zeros_like(est)
    gt1 = np.ones_like(est)
    gt1[-1] = 0.2  # indistinct layers
    lock = layer_lock(est, gt0, gt1, np.ones(est.shape, bool), threshold=0.15)
    assert lock == {
        "layer0_pct": 30.0,
        "layer1_pct": 40.0,
        "neither_pct": 30.0,
        "pixels": 10,
        "threshold_px": 0.15,
    }


def test_a_second_layer_that_finds_nothing_is_all_bad_also_in_hci_mode(plates_h5, tmp_path):
    """Layer 1 never takes the toolkit's NaN-is-good rule: an estimator that reports no second
    layer scores 100 % BadPix and 0 % found, and the layer lock of the mirror half says which
    layer its layer-0 estimate followed."""
    from lfsynth.analysis.estimate import Estimate
    from lfsynth.analysis.metrics import evaluate

    path = scene_with_materials_and_layer1(plates_h5, tmp_path, right="mirror")
    with LightField(str(path)) as lf:
        gt0, gt1 = lf.gt("disparity"), lf.gt("disparity", layer=1)
        right = np.zeros(gt0.shape, bool)
        right[:, gt0.shape[1] // 2 :] = True
        est = np.where(right, gt1, gt0).astype(np.float32)  # follows the reflection
        nothing = np.full(gt0.shape, np.nan, np.float32)
        for hci in (False, True):
            scores = evaluate(lf, Estimate(est, np.ones_like(est), layers={1: nothing}), hci=hci)
            assert scores["layer1"]["all"]["badpix_0.07"] == 100.0
            assert scores["layer1"]["all"]["found_pct"] == 0.0
        lock = scores["layer_lock"]
        assert set(lock) == {"all", "mirror"}
        assert lock["mirror"]["layer1_pct"] == 100.0 and lock["mirror"]["pixels"] > 0
        assert lock["all"] == lock["mirror"]


def test_evaluate_takes_an_hci_category_folder_and_names_scenes_by_their_folders(
    scene_h5, tmp_path
):
    """``evaluate DIR`` on a folder of HCI 2016 scene folders scores each, named by its folder."""
    from lfsynth.interop import export_lightfield

    category = tmp_path / "test"
    category.mkdir()
    with LightField(scene_h5) as lf:
        for name in ("plates_b", "plates_a"):
            export_lightfield(lf, "hci2016", category / name)
    (category / "README.txt").write_text("not a scene")
    assert main(["evaluate", str(category), "--method", "st", "-o", str(tmp_path / "r")]) == 0
    scenes = json.loads((tmp_path / "r" / "metrics.json").read_text())["scenes"]
    assert list(scenes) == ["plates_a", "plates_b"]
