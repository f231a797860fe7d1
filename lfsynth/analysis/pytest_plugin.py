"""pytest plugin (entry point ``pytest11: lfsynth``): regression tests for depth estimators.

In another project's tests::

    def test_my_estimator(lf_regression):
        lf_regression(my_estimator, scenes=["data/dots.h5", "data/mirror.h5"],
                      baseline="tests/baselines/my_estimator.json")

``my_estimator(views, camera)`` returns an :class:`~lfsynth.analysis.Estimate` or a disparity
array (or pass a built-in name like ``"st"``). The first run, or ``pytest --lf-update-baselines``,
writes the baseline; later runs fail listing every metric worse than the baseline by more than
``tolerance`` (relative).
"""
from __future__ import annotations

import json
import os

import pytest


def pytest_addoption(parser):
    parser.addoption("--lf-update-baselines", action="store_true", default=False, help="lfsynth: rewrite the baselines of lf_regression")


@pytest.fixture
def lf_regression(request):
    """``check(estimator, scenes, baseline, tolerance=0.02, hci=False) -> report``."""
    from .report import evaluate_scenes, regressions, resolve_estimator

    update = request.config.getoption("--lf-update-baselines", default=False)

    def check(estimator, scenes, baseline, tolerance: float = 0.02, hci: bool = False) -> dict:
        _, run = resolve_estimator(estimator) if isinstance(estimator, str) else (None, _wrap(estimator))
        report = evaluate_scenes([os.fspath(s) for s in scenes], run, hci=hci)
        if update or not os.path.exists(baseline):
            os.makedirs(os.path.dirname(os.path.abspath(baseline)), exist_ok=True)
            with open(baseline, "w", encoding="utf-8") as f:
                json.dump(report, f, indent=1, sort_keys=True, default=float)
            return report
        with open(baseline, encoding="utf-8") as f:
            problems = regressions(report, json.load(f), tolerance)
        if problems:
            pytest.fail(f"estimator regressed against {baseline}:\n  " + "\n  ".join(problems), pytrace=False)
        return report

    return check


def _wrap(fn):
    """An estimator callable returning an Estimate (plain disparity arrays wrapped)."""
    import numpy as np

    from .estimate import Estimate

    def run(views, camera):
        result = fn(views, camera)
        if isinstance(result, Estimate):
            return result
        d = np.asarray(result, np.float32)
        return Estimate(d, np.ones_like(d), method=getattr(fn, "__name__", "estimator"))

    return run
