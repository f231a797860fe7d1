"""Baselines of estimator evaluations: what one holds, and what counts as a regression.

A baseline is the report of an evaluation (``metrics.json`` of ``lfsynth evaluate``, or the file
the ``lf_regression`` pytest fixture writes) with, under ``"baseline"``, what it was made from:
the lfsynth version, the estimator and its options, each scene's GT digest and runtime, and,
from repeated seeded runs, each metric's spread. Checking a run against it (:func:`regressions`)
lists every way the run falls short: a scene, layer or metric of the baseline the run lacks, a
scene whose ground truth is not the one the baseline was made on, and every metric worse than
the baseline's by more than its tolerance (:data:`RULES`), widened to twice the spread the
baseline's repeated runs showed.
"""

from __future__ import annotations

import hashlib
import math
import random
import re
from dataclasses import dataclass

import numpy as np

from lfsynth.core import __version__
from lfsynth.core.errors import InputError
from lfsynth.core.jsontext import parse_json
from lfsynth.core.limits import read_bounded


@dataclass(frozen=True)
class Rule:
    """How one metric may move: its direction, and the worsening tolerated, the larger of
    ``relative`` × the baseline's value and ``absolute`` (in the metric's own unit)."""

    higher_is_better: bool = False
    relative: float = 0.02
    absolute: float = 1e-3

    def allowed(self, old: float, relative: float | None = None) -> float:
        return max(self.absolute, (self.relative if relative is None else relative) * abs(old))


#: Metric (the last part of its key; ``badpix_`` for every threshold) -> its :class:`Rule`.
#: Percentages (BadPix, shares of pixels) tolerate 0.05 percentage points at least.
RULES = {
    "mse100": Rule(),
    "q25": Rule(),
    "bumpiness": Rule(),
    "badpix_": Rule(absolute=0.05),
    "discontinuities": Rule(absolute=0.05),
    "invalid_pct": Rule(absolute=0.05),
    "rel_depth_under_1pct": Rule(higher_is_better=True, absolute=0.05),
    "found_pct": Rule(higher_is_better=True, absolute=0.05),
    "neither_pct": Rule(absolute=0.05),
}
#: Counts, settings and shares without a better direction (which layer an estimate locks onto
#: on a mirror is the estimator's choice): never a regression.
NOT_SCORED = ("pixels", "runtime", "runtime_log", "threshold_px", "layer0_pct", "layer1_pct")


#: Largest metrics.json read as a baseline (a report of hundreds of scenes is a few MB).
MAX_BASELINE_BYTES = 64 << 20


def read_baseline(path: str) -> dict:
    """The report stored in a baseline ``metrics.json`` (``{"scenes": {...}, ...}``).

    Raises:
        InputError: naming ``path``: missing, larger than :data:`MAX_BASELINE_BYTES`, not
            JSON, nested deeper than :data:`lfsynth.core.limits.MAX_NESTING`, or without ``scenes``.
    """
    doc = parse_json(
        read_bounded(path, MAX_BASELINE_BYTES, "baseline metrics.json"), path, "the baseline"
    )
    if not isinstance(doc.get("scenes"), dict):
        raise InputError(path, "not a metrics.json of lfsynth evaluate (no scenes)")
    return doc


def metric_name(key: str) -> str:
    """The metric of a flattened key: ``layer0.by_material.glass.badpix_0.07`` ->
    ``badpix_0.07``."""
    found = re.search(r"(badpix_[0-9.]+)$", key)
    return found.group(1) if found else key.rsplit(".", 1)[-1]


def rule_for(key: str) -> Rule:
    """The :class:`Rule` of a flattened metric key such as ``layer1.all.badpix_0.07``."""
    name = metric_name(key)
    return RULES.get(name) or (RULES["badpix_"] if name.startswith("badpix_") else Rule())


def flat_metrics(report: dict) -> dict[tuple[str, str], float]:
    """``{(scene, "layer0.all.mse100"): value}`` of every scored metric of a report."""
    flat = {}
    for scene, entry in report["scenes"].items():
        stack = [(entry["metrics"], "")]
        while stack:
            node, prefix = stack.pop()
            for key, value in node.items():
                if isinstance(value, dict):
                    stack.append((value, f"{prefix}{key}."))
                elif isinstance(value, (int, float)) and key not in NOT_SCORED:
                    flat[(scene, prefix + key)] = float(value)
    return flat


def gt_digest(lf) -> str:
    """SHA-256 (hex) of the reference-view ground truth an evaluation reads: every GT dataset's
    name, layer, dtype, shape and values — a re-rendered or re-registered GT changes it, new
    metadata does not."""
    digest = hashlib.sha256()
    for layer in sorted(lf.layers):
        for name in sorted(lf.gt_names(layer)):
            try:
                values = np.ascontiguousarray(lf.gt(name, layer=layer))
            except KeyError:
                continue
            digest.update(f"{layer}/{name}/{values.dtype.str}/{values.shape}".encode())
            digest.update(values.tobytes())
    data = lf.benchmark  # the high-resolution GT and region masks (lfsynth.core.regions)
    if data is not None:
        digest.update(f"benchmark/{data.scale}/{data.stratified}".encode())
        for resolution in ("highres", "lowres"):
            arrays = getattr(data, resolution)
            for stem in sorted(arrays):
                values = np.ascontiguousarray(arrays[stem])
                digest.update(f"{resolution}/{stem}/{values.dtype.str}/{values.shape}".encode())
                digest.update(values.tobytes())
    return digest.hexdigest()


def seeded(seed: int) -> None:
    """The fixed-seed noise model for stochastic estimators: seeds Python's and NumPy's global
    random generators before each run."""
    random.seed(seed)
    np.random.seed(seed % 2**32)


def spreads(reports: list[dict]) -> dict[str, float]:
    """``{"scene|key": max - min}`` of every metric over repeated runs of one evaluation."""
    flats = [flat_metrics(r) for r in reports]
    out = {}
    for key in flats[0]:
        values = [f[key] for f in flats if key in f and math.isfinite(f[key])]
        if len(values) == len(flats):
            out[f"{key[0]}|{key[1]}"] = float(max(values) - min(values))
    return out


def with_baseline_info(
    report: dict, estimator: str, options: dict | None = None, spread: dict | None = None
) -> dict:
    """The report with its ``"baseline"`` record (see the module docstring)."""
    info = {
        "lfsynth_version": __version__,
        "estimator": estimator,
        "options": dict(options or {}),
        "hci_mode": report.get("hci_mode", False),
        "gt_digests": {s: e.get("gt_digest") for s, e in report["scenes"].items()},
        "runtime_s": {s: e.get("seconds") for s, e in report["scenes"].items()},
        "spread": dict(spread or {}),
    }
    return {**report, "baseline": info}


def _named_as_in(report: dict, baseline: dict) -> dict:
    """``report`` with each scene the baseline names otherwise taken under the baseline's name:
    a baseline scene missing from the run, and one run scene the baseline lacks with the same GT
    digest (a baseline of lfsynth 0.1, whose reports named scenes by their scripts rather than
    their files)."""
    unmatched = {
        e["gt_digest"]: name
        for name, e in report["scenes"].items()
        if name not in baseline["scenes"] and e.get("gt_digest")
    }
    scenes = dict(report["scenes"])
    for name, entry in baseline["scenes"].items():
        found = unmatched.pop(entry.get("gt_digest") or "", None)
        if name not in scenes and found is not None:
            scenes[name] = scenes.pop(found)
    return {**report, "scenes": scenes}


def regressions(report: dict, baseline: dict, tolerance: float | dict | None = None) -> list[str]:
    """Every way ``report`` falls short of ``baseline``, one line each (see the module docstring).

    Args:
        tolerance: ``None``: each metric's :data:`RULES`; a number: that relative tolerance for
            every metric (the absolute floors stay); a dict: metric name -> relative tolerance.
    """
    report = _named_as_in(report, baseline)
    now, before = flat_metrics(report), flat_metrics(baseline)
    info = baseline.get("baseline", {})
    spread = info.get("spread", {})
    problems = []
    for scene, entry in baseline["scenes"].items():
        if scene not in report["scenes"]:
            problems.append(f"{scene}: missing from this run")
            continue
        old_digest, new_digest = entry.get("gt_digest"), report["scenes"][scene].get("gt_digest")
        if old_digest and new_digest and old_digest != new_digest:
            problems.append(
                f"{scene}: its ground truth differs from the one the baseline was made on (digest "
                f"{old_digest[:12]} -> {new_digest[:12]}); remake the baseline"
            )
    missing = sorted({scene for scene, _ in before} - set(report["scenes"]))
    for (scene, key), old in sorted(before.items()):
        if scene in missing:
            continue
        if (scene, key) not in now:
            problems.append(f"{scene}: {key} is in the baseline but missing from this run")
            continue
        if not math.isfinite(old):
            continue
        new = now[(scene, key)]
        rule = rule_for(key)
        relative = tolerance.get(metric_name(key)) if isinstance(tolerance, dict) else tolerance
        allowed = max(rule.allowed(old, relative), 2.0 * spread.get(f"{scene}|{key}", 0.0))
        worse = (old - new) if rule.higher_is_better else (new - old)
        if not math.isfinite(new) or worse > allowed:
            problems.append(
                f"{scene}: {key} {old:.4g} -> {new:.4g} "
                f"({'higher' if rule.higher_is_better else 'lower'} is better, {allowed:.3g} "
                "allowed)"
            )
    return problems
