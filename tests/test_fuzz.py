"""The fuzzing suite: every command that reads untrusted input, on generated bad input.

The corpus (tests/fuzz_corpus.py) holds truncated and bit-flipped files, readable but malformed
structures, huge declared sizes, links and external storage, for lfsynth HDF5, HCI 2013 lf.h5,
PFM, parameters.cfg, PNG/TIFF, Stanford folders, LFP, calibration XML, scans, picks and
command-line values; and, from the second hardening pass (tests/fuzz_cases_*.py), names from
inputs used as paths and links out of the folder given, outputs that are devices, FIFOs,
sockets or links, writes that find no room (a file size limit, a full tmpfs where one can be
mounted), declared scan counts against the bytes present and non-rigid poses, HDF5 nesting
depth, chunk sizes and corrupt chunks, totals over many images, and signals while writing. Two
runner processes (tests/fuzz_runner.py, 6 GB address-space limit) work through it; a case that
does not finish within CASE_TIMEOUT_S is a hang. Every case must end
with exit 0 or one line ``lfsynth: error: <path or option>: <problem>`` and exit 2 (validate
may also report problems with exit 1): no traceback, no internal error, its inputs unchanged,
nothing left at its outputs, bounded memory and time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import fuzz_cases_disk
import fuzz_corpus
import pytest

RUNNER = Path(__file__).with_name("fuzz_runner.py")
CASE_TIMEOUT_S = 60.0
MAX_CASE_SECONDS = 30.0
MAX_CASE_PEAK_MB = 2500.0
SHARDS = 2
#: Every class of input the corpus holds; each has at least three cases.
KINDS = (
    "hdf5",
    "hdf5 (HCI 2013)",
    "pfm",
    "cfg",
    "png/tiff",
    "stanford names",
    "lfp",
    "xml",
    "scans",
    "picks",
    "cli values",
    "input names",
    "outputs",
    "disk full",
    "scan counts",
    "hdf5 structure",
    "totals",
    "signals",
)

#: Filled by the corpus fixture; printed in the terminal summary (tests/conftest.py).
SUMMARY: dict = {}


def _run_shard(
    cases_path: Path, results_path: Path, count: int, indices_offset: int = 0
) -> dict[int, dict]:
    """Run one shard to the end, restarting the runner after a case that hangs."""
    results: dict[int, dict] = {}
    first = 0
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(RUNNER.parent), os.environ.get("PYTHONPATH", "")]),
    }
    while first < count:
        proc = subprocess.Popen(
            [sys.executable, str(RUNNER), str(cases_path), str(results_path), str(first)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        started, last_change = None, time.monotonic()
        seen = 0
        while True:
            time.sleep(0.05)
            lines = results_path.read_text().splitlines() if results_path.exists() else []
            if len(lines) != seen:
                seen, last_change = len(lines), time.monotonic()
                for line in lines:
                    entry = json.loads(line)
                    if entry.get("started"):
                        started = entry["index"]
                    else:
                        results[entry["index"]] = entry
            if proc.poll() is not None:
                break
            if (
                started is not None
                and started not in results
                and time.monotonic() - last_change > CASE_TIMEOUT_S
            ):
                proc.kill()
                proc.wait()
                break
        if started is not None and started not in results:
            err = proc.stderr.read().decode("utf-8", "replace")[-2000:] if proc.stderr else ""
            results[started] = {
                "index": started,
                "code": None,
                "hang_or_crash": f"runner returned {proc.returncode}: {err}",
            }
            first = started + 1
        else:
            first = count
    return results


@pytest.fixture(scope="module")
def fuzz_results(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    try:
        yield _run_corpus(root)
    finally:
        fuzz_cases_disk.unmount(root / "fuzz_cases_disk")


def _run_corpus(root: Path) -> list:
    """Build the corpus under ``root`` and run it: ``[(case, result)]``."""
    cases = fuzz_corpus.build(root)
    shards = [cases[i::SHARDS] for i in range(SHARDS)]
    paths = []
    for k, shard in enumerate(shards):
        path = root / f"cases_{k}.json"
        path.write_text(json.dumps([c.to_json() for c in shard]))
        paths.append((path, root / f"results_{k}.jsonl", len(shard)))
    t0 = time.perf_counter()
    with ThreadPoolExecutor(SHARDS) as pool:
        outcomes = list(pool.map(lambda p: _run_shard(*p), paths))
    SUMMARY.update(
        cases=len(cases),
        kinds=dict(Counter(c.kind for c in cases)),
        seconds=round(time.perf_counter() - t0, 1),
    )
    pairs = []
    for shard, outcome in zip(shards, outcomes):
        pairs += [
            (case, outcome.get(i, {"code": None, "hang_or_crash": "no result"}))
            for i, case in enumerate(shard)
        ]
    return pairs


def problems_of(case: fuzz_corpus.Case, result: dict) -> list[str]:
    """What is wrong with one case's result (empty: fine)."""
    if result.get("code") is None:
        return [f"hang or crash: {result.get('hang_or_crash')}"]
    out = []
    code, err = result["code"], result["stderr"]
    if result["escaped"]:
        out.append(f"exception escaped main(): {result['escaped']}")
    if "Traceback" in err or "internal error" in err:
        out.append(
            "traceback or internal error: "
            f"{err.strip().splitlines()[-1][:300] if err.strip() else ''}"
        )
    if code not in case.allowed:
        out.append(f"exit {code}, allowed {case.allowed}")
    if case.must_fail and code == 0:
        out.append("exit 0 on input that must be refused")
    lines = [
        line
        for line in err.splitlines()
        if line.strip() and not line.startswith("lfsynth: warning:")
    ]
    if code == 2:
        if len(lines) != 1:
            out.append(f"{len(lines)} lines on stderr, expected one: {lines[:4]}")
        elif not lines[0].startswith("lfsynth: error: "):
            out.append(f"stderr line does not start with 'lfsynth: error: ': {lines[0][:200]}")
    if case.signal and (
        len(lines) != 1
        or not lines[0].startswith(("lfsynth: terminated by ", "lfsynth: interrupted"))
    ):
        out.append(f"stopped by {case.signal[0]}: expected one line saying so, got {lines[:4]}")
    for kept in result.get("partials_kept", []) if code != 0 else []:
        if kept not in err:
            out.append(f"{kept} left without the last line naming it: {lines[:2]}")
    if result["inputs_changed"]:
        out.append(f"inputs changed: {result['inputs_changed']}")
    if code != 0 and result["outputs_left"]:
        out.append(f"outputs left behind: {result['outputs_left']}")
    if result["seconds"] > MAX_CASE_SECONDS:
        out.append(f"took {result['seconds']:.1f} s")
    if result["peak_mb"] > MAX_CASE_PEAK_MB:
        out.append(f"peak memory {result['peak_mb']:.0f} MB")
    return out


def test_corpus_covers_every_input_kind(fuzz_results):
    kinds = Counter(case.kind for case, _ in fuzz_results)
    assert len(fuzz_results) >= 400, kinds
    for kind in KINDS:
        assert kinds[kind] >= 3, (kind, kinds)


@pytest.mark.parametrize("kind", KINDS)
def test_bad_input_of_each_kind_fails_cleanly(fuzz_results, kind):
    failures = []
    for case, result in fuzz_results:
        if case.kind != kind:
            continue
        found = problems_of(case, result)
        if found:
            failures.append(f"{case.name}: {'; '.join(found)} [lfsynth {' '.join(case.argv)}]")
    assert not failures, f"{len(failures)} failing case(s):\n" + "\n".join(failures[:40])
