"""pytest plugin (entry point ``pytest11: lfsynth``): regression tests for depth estimators.

In another project's tests::

    def test_my_estimator(lf_regression):
        lf_regression(my_estimator, scenes=["data/dots.h5", "data/mirror.h5"],
                      baseline="tests/baselines/my_estimator.json")

``my_estimator(views, camera)`` returns an :class:`~lfsynth.analysis.Estimate` or a disparity
array (or pass a built-in name like ``"st"``). ``pytest --lf-update-baselines`` writes the
baseline (:mod:`lfsynth.analysis.baseline`: the metrics with the GT digests, options, version
and runtime); without it a missing baseline fails, and under ``CI=true`` no baseline is ever
written. A run fails listing every regression: a worse metric (each metric's own direction
and tolerance), a vanished metric, layer or scene, a changed GT.
"""

from __future__ import annotations

import json
import os

import pytest


def pytest_addoption(parser):
    parser.addoption(
        "--lf-update-baselines",
        action="store_true",
        default=False,
        help="lfsynth: write the baselines of lf_regression (never under CI=true)",
    )


def in_ci() -> bool:
    """Whether the environment says it is CI (``CI=true``, as GitHub, GitLab and others set)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


@pytest.fixture
def lf_regression(request):
    """``check(estimator, scenes, baseline, tolerance=None, hci=False, repeats=1, seed=0,
    options=None) -> report``.

    ``tolerance``: see :func:`lfsynth.analysis.baseline.regressions`. ``repeats`` > 1 runs a
    stochastic estimator that many times, each after :func:`~lfsynth.analysis.baseline.seeded`
    (``seed``, ``seed + 1``, ...): the baseline stores each metric's spread and a later run may
    be worse by twice that. ``options`` are recorded with the baseline.
    """
    from lfsynth.analysis.baseline import (
        read_baseline,
        regressions,
        seeded,
        spreads,
        with_baseline_info,
    )
    from lfsynth.analysis.report import evaluate_scenes, resolve_estimator
    from lfsynth.core.errors import InputError

    update = request.config.getoption("--lf-update-baselines", default=False)

    def check(
        estimator,
        scenes,
        baseline,
        tolerance=None,
        hci: bool = False,
        repeats: int = 1,
        seed: int = 0,
        options: dict | None = None,
    ) -> dict:
        name, run = (
            resolve_estimator(estimator)
            if isinstance(estimator, str)
            else (getattr(estimator, "__name__", "estimator"), _wrap(estimator))
        )
        reports = []
        for k in range(max(1, repeats)):
            seeded(seed + k)
            reports.append(evaluate_scenes([os.fspath(s) for s in scenes], run, hci=hci))
        report = reports[0]
        exists = os.path.exists(baseline)
        if in_ci() and (update or not exists):
            pytest.fail(
                f"{baseline}: {'no baseline' if not exists else 'not rewritten'} (CI=true: "
                "baselines are never written in CI; write it with pytest --lf-update-baselines "
                "and commit it)",
                pytrace=False,
            )
        if update:
            _write(
                baseline,
                with_baseline_info(
                    report,
                    name,
                    {**(options or {}), "repeats": repeats, "seed": seed, "hci": hci},
                    spreads(reports),
                ),
            )
            return report
        if not exists:
            pytest.fail(
                f"{baseline}: no baseline; run pytest --lf-update-baselines to write it",
                pytrace=False,
            )
        try:
            stored = read_baseline(baseline)
        except InputError as exc:
            pytest.fail(str(exc), pytrace=False)
        problems = regressions(report, stored, tolerance)
        if problems:
            pytest.fail(
                f"estimator regressed against {baseline}:\n  " + "\n  ".join(problems),
                pytrace=False,
            )
        return report

    return check


def _write(path: str, baseline: dict) -> None:
    """The baseline JSON, written whole or not at all."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(baseline, f, indent=1, sort_keys=True, default=float)
    os.replace(tmp, path)


def _wrap(fn):
    """An estimator callable returning an Estimate (plain disparity arrays wrapped)."""
    import numpy as np

    from lfsynth.analysis.estimate import Estimate

    def run(views, camera):
        result = fn(views, camera)
        if isinstance(result, Estimate):
            return result
        d = np.asarray(result, np.float32)
        return Estimate(d, np.ones_like(d), method=getattr(fn, "__name__", "estimator"))

    return run
