"""The regression harness cannot pass by accident: missing baselines, vanished metrics, metric
directions, what a baseline records, per-metric tolerances and seeded repeats."""

from __future__ import annotations

import json
import os
import shutil

import h5py
import numpy as np
import pytest

from lfsynth.analysis.baseline import RULES, flat_metrics, rule_for, spreads, with_baseline_info
from lfsynth.analysis.report import (
    evaluate_scenes,
    regressions,
    resolve_estimator,
)  # where the harness has always looked

pytest_plugins = ["pytester"]


def _report(**layers) -> dict:
    """A one-scene report with the given ``layerN={"all": {...}}`` blocks."""
    return {
        "scenes": {
            "plates": {"metrics": {name: block for name, block in layers.items()}, "seconds": 0.1}
        }
    }


def test_a_vanished_metric_or_layer_is_a_regression():
    baseline = _report(
        layer0={"all": {"mse100": 1.0, "badpix_0.07": 5.0}},
        layer1={"all": {"mse100": 2.0, "found_pct": 90.0}},
    )
    assert regressions(baseline, baseline) == []
    no_layer1 = _report(layer0={"all": {"mse100": 1.0, "badpix_0.07": 5.0}})
    problems = regressions(no_layer1, baseline)
    assert sorted(problems) == [
        "plates: layer1.all.found_pct is in the baseline but missing from this run",
        "plates: layer1.all.mse100 is in the baseline but missing from this run",
    ]
    no_badpix = _report(
        layer0={"all": {"mse100": 1.0}}, layer1={"all": {"mse100": 2.0, "found_pct": 90.0}}
    )
    assert regressions(no_badpix, baseline) == [
        "plates: layer0.all.badpix_0.07 is in the baseline but missing from this run"
    ]
    assert regressions({"scenes": {}}, baseline) == ["plates: missing from this run"]


def test_each_metric_moves_in_its_own_direction():
    baseline = _report(
        layer0={"all": {"mse100": 1.0, "rel_depth_under_1pct": 80.0}},
        layer1={"all": {"found_pct": 90.0}},
    )
    better = _report(
        layer0={"all": {"mse100": 0.5, "rel_depth_under_1pct": 95.0}},
        layer1={"all": {"found_pct": 99.0}},
    )
    worse = _report(
        layer0={"all": {"mse100": 1.5, "rel_depth_under_1pct": 60.0}},
        layer1={"all": {"found_pct": 50.0}},
    )
    assert regressions(better, baseline) == []
    problems = regressions(worse, baseline)
    assert len(problems) == 3 and any("found_pct 90 -> 50 (higher is better" in p for p in problems)
    assert (
        rule_for("layer1.all.found_pct").higher_is_better
        and rule_for("layer0.by_material.glass.badpix_0.03") is RULES["badpix_"]
    )
    assert not rule_for("layer0.all.mse100").higher_is_better


def test_tolerances_are_per_metric_and_widen_with_the_repeated_spread():
    baseline = _report(layer0={"all": {"mse100": 10.0, "badpix_0.07": 1.0}})
    # mse100 may worsen by 2 % of itself, BadPix by 0.05 percentage points at least
    assert (
        regressions(_report(layer0={"all": {"mse100": 10.15, "badpix_0.07": 1.04}}), baseline) == []
    )
    assert (
        len(regressions(_report(layer0={"all": {"mse100": 10.25, "badpix_0.07": 1.06}}), baseline))
        == 2
    )
    # a dict sets one metric's relative tolerance; a number sets every one
    assert (
        regressions(
            _report(layer0={"all": {"mse100": 10.25, "badpix_0.07": 1.0}}),
            baseline,
            {"mse100": 0.05},
        )
        == []
    )
    assert (
        len(
            regressions(
                _report(layer0={"all": {"mse100": 10.25, "badpix_0.07": 1.0}}), baseline, 0.01
            )
        )
        == 1
    )
    # repeated runs that spread by 0.5 allow twice that
    runs = [_report(layer0={"all": {"mse100": v, "badpix_0.07": 1.0}}) for v in (10.0, 10.5, 10.2)]
    assert spreads(runs) == {
        "plates|layer0.all.mse100": pytest.approx(0.5),
        "plates|layer0.all.badpix_0.07": 0.0,
    }
    noisy = with_baseline_info(runs[0], "test", spread=spreads(runs))
    assert regressions(_report(layer0={"all": {"mse100": 10.9, "badpix_0.07": 1.0}}), noisy) == []
    assert (
        len(regressions(_report(layer0={"all": {"mse100": 11.1, "badpix_0.07": 1.0}}), noisy)) == 1
    )


def test_a_baseline_records_its_ground_truth_and_a_changed_one_fails(scene_h5, tmp_path):
    _, st = resolve_estimator("st")
    report = evaluate_scenes([scene_h5], st)
    baseline = with_baseline_info(report, "st", {"inner": 0.8})
    ((scene, entry),) = baseline["scenes"].items()
    info = baseline["baseline"]
    assert (
        info["lfsynth_version"] and info["options"] == {"inner": 0.8} and info["estimator"] == "st"
    )
    assert (
        info["gt_digests"][scene] == entry["gt_digest"]
        and len(entry["gt_digest"]) == 64
        and info["runtime_s"][scene] == entry["seconds"]
    )
    assert regressions(evaluate_scenes([scene_h5], st), baseline) == []
    changed = tmp_path / "changed" / os.path.basename(scene_h5)  # the same scene, re-rendered
    changed.parent.mkdir()
    shutil.copy(scene_h5, changed)
    with h5py.File(changed, "r+") as f:
        f["gt/disparity"][...] = f["gt/disparity"][...] + np.float32(1e-3)
    problems = regressions(evaluate_scenes([str(changed)], st), baseline)
    assert any(
        "ground truth differs from the one the baseline was made on" in p for p in problems
    ), problems


def test_seeded_repeats_of_a_stochastic_estimator_agree(scene_h5):
    from lfsynth.analysis.baseline import seeded
    from lfsynth.analysis.structure_tensor import structure_tensor

    def noisy(views, camera):
        return structure_tensor(views, camera).disparity + np.random.normal(
            0, 0.05, views.shape[2:4]
        ).astype(np.float32)

    from lfsynth.analysis.pytest_plugin import _wrap

    runs = []
    for seed in (0, 0, 1):
        seeded(seed)
        runs.append(flat_metrics(evaluate_scenes([scene_h5], _wrap(noisy))))
    assert runs[0] == runs[1] and runs[0] != runs[2]


def _plugin_tests(pytester, scene_h5):
    pytester.makepyfile(
        f"""
        import numpy as np

        def test_baseline(lf_regression):
            lf_regression(
                "st", scenes=[{scene_h5!r}], baseline="base.json", options={{"note": "default st"}}
            )

        def test_worse(lf_regression):
            from lfsynth.analysis import structure_tensor
            worse = lambda views, camera: structure_tensor(views, camera).disparity + 0.2
            lf_regression(worse, scenes=[{scene_h5!r}], baseline="base.json")

        def test_noisy(lf_regression):
            from lfsynth.analysis import structure_tensor
            noisy = lambda views, camera: (
                structure_tensor(views, camera).disparity
                + np.random.normal(0, 0.02, views.shape[2:4])
            )
            lf_regression(noisy, scenes=[{scene_h5!r}], baseline="noisy.json", repeats=3)
        """
    )


def test_a_missing_baseline_fails_unless_asked_to_write_it_and_always_in_ci(
    pytester, scene_h5, monkeypatch
):
    monkeypatch.delenv("CI", raising=False)
    _plugin_tests(pytester, scene_h5)
    result = pytester.runpytest_subprocess("-p", "no:dash", "-k", "test_baseline")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(
        ["*base.json: no baseline; run pytest --lf-update-baselines to write it*"]
    )
    assert not (pytester.path / "base.json").exists()
    monkeypatch.setenv("CI", "true")
    result = pytester.runpytest_subprocess(
        "-p", "no:dash", "-k", "test_baseline", "--lf-update-baselines"
    )
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*CI=true*"])
    assert not (pytester.path / "base.json").exists()
    monkeypatch.delenv("CI")
    result = pytester.runpytest_subprocess(
        "-p", "no:dash", "-k", "test_baseline or test_noisy", "--lf-update-baselines"
    )
    result.assert_outcomes(passed=2)
    written = json.loads((pytester.path / "base.json").read_text())
    assert written["baseline"]["options"] == {
        "note": "default st",
        "repeats": 1,
        "seed": 0,
        "hci": False,
    } and all(written["baseline"]["gt_digests"].values())
    assert any(
        v > 0
        for v in json.loads((pytester.path / "noisy.json").read_text())["baseline"][
            "spread"
        ].values()
    )
    monkeypatch.setenv("CI", "true")  # an existing baseline is checked in CI as anywhere
    result = pytester.runpytest_subprocess("-p", "no:dash")
    result.assert_outcomes(passed=2, failed=1)
    result.stdout.fnmatch_lines(["*estimator regressed against base.json*"])


def test_a_baseline_that_named_its_scene_otherwise_is_matched_by_the_gt_digest():
    """A baseline of lfsynth 0.1 named scenes by their scripts (``plates``); a report now names
    them by their files. The scene with the baseline's GT digest is that scene; another digest is
    not, and is reported missing."""
    baseline = _report(layer0={"all": {"mse100": 1.0}})
    baseline["scenes"]["plates"]["gt_digest"] = "abc"
    renamed = {"scenes": {"plates_file": {**baseline["scenes"]["plates"]}}}
    assert regressions(renamed, baseline) == []
    worse = json.loads(json.dumps(renamed))
    worse["scenes"]["plates_file"]["metrics"]["layer0"]["all"]["mse100"] = 2.0
    assert regressions(worse, baseline) == [
        "plates: layer0.all.mse100 1 -> 2 (lower is better, 0.02 allowed)"
    ]
    other = json.loads(json.dumps(renamed))
    other["scenes"]["plates_file"]["gt_digest"] = "def"
    assert regressions(other, baseline) == ["plates: missing from this run"]
