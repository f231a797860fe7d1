"""Run fuzz cases in this process, one after the other (started by tests/test_fuzz.py).

    python fuzz_runner.py CASES.json RESULTS.jsonl [FIRST]

Runs ``lfsynth.cli.main.main(argv)`` for each case from index FIRST on, under an address-space
limit (``RLIMIT_AS``, default 6 GB), with file descriptors 1 and 2 pointed at files so that
everything native libraries print is seen too. Writes one JSON line per finished case: exit
code, stdout and stderr, seconds, peak resident memory of the case (``VmHWM`` after resetting
it through ``/proc/self/clear_refs``), and whether its inputs changed or its outputs exist. A
case that hangs never writes its line; the parent kills this process and starts it again after
that case.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import sys
import tempfile
import threading
import time


def digest(path: str) -> str | None:
    """A digest of a file or a folder tree (names and contents); None when absent."""
    if not os.path.lexists(path):
        return None
    h = hashlib.sha1()
    if os.path.isdir(path):
        for root, dirs, files in sorted(os.walk(path)):
            dirs.sort()
            for name in sorted(files):
                full = os.path.join(root, name)
                h.update(os.path.relpath(full, path).encode())
                with open(full, "rb") as fh:
                    h.update(hashlib.sha1(fh.read()).digest())
    else:
        with open(path, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()


def peak_rss_reset() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def peak_rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def run_case(case: dict, main) -> dict:
    before = {p: digest(p) for p in case["inputs"]}
    out_fd, err_fd = tempfile.TemporaryFile(), tempfile.TemporaryFile()
    saved = os.dup(1), os.dup(2)
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(out_fd.fileno(), 1)
    os.dup2(err_fd.fileno(), 2)
    peak_rss_reset()
    timer = None
    if case.get("signal"):  # a signal that arrives while the command runs, as from kill or Ctrl-C
        name, after_s = case["signal"]
        timer = threading.Timer(float(after_s), os.kill, (os.getpid(), getattr(signal, name)))
        timer.start()
    limit = case.get("file_size_limit")
    saved_limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    if limit:  # writes past it fail with EFBIG (SIGXFSZ ignored), as on a full disk
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (int(limit), saved_limit[1]))
    t0 = time.perf_counter()
    escaped = ""
    try:
        code = main(list(case["argv"]))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 2
    except BaseException as exc:  # noqa: BLE001 - record what escaped the CLI's own handler
        code = -1
        escaped = f"{type(exc).__name__}: {exc}"
    finally:
        if timer is not None:
            timer.cancel()
        if limit:
            resource.setrlimit(resource.RLIMIT_FSIZE, saved_limit)
    seconds = time.perf_counter() - t0
    peak = peak_rss_mb()
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(saved[0], 1)
    os.dup2(saved[1], 2)
    os.close(saved[0])
    os.close(saved[1])
    texts = []
    for fd in (out_fd, err_fd):
        fd.seek(0)
        texts.append(fd.read(20000).decode("utf-8", "replace"))
        fd.close()
    changed = [p for p, d in before.items() if digest(p) != d]
    suffixes = ("", ".lock") if case.get("keeps_partial") else ("", ".partial", ".lock")
    left = [p for p in case["outputs"] if any(os.path.lexists(p + s) for s in suffixes)]
    kept = [p + ".partial" for p in case["outputs"] if os.path.lexists(p + ".partial")]
    return {
        "partials_kept": kept,
        "code": code,
        "stdout": texts[0],
        "stderr": texts[1],
        "escaped": escaped,
        "seconds": seconds,
        "peak_mb": peak,
        "inputs_changed": changed,
        "outputs_left": left,
    }


def main() -> None:
    cases_path, results_path = sys.argv[1], sys.argv[2]
    first = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    limit = int(os.environ.get("LFSYNTH_FUZZ_RLIMIT_AS", 6 << 30))
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from lfsynth.cli.main import main as lfsynth_main

    with open(cases_path) as fh:
        cases = json.load(fh)
    with open(results_path, "a") as out:
        for index in range(first, len(cases)):
            out.write(json.dumps({"index": index, "started": True}) + "\n")
            out.flush()
            result = run_case(cases[index], lfsynth_main)
            out.write(json.dumps({"index": index, **result}) + "\n")
            out.flush()


if __name__ == "__main__":
    main()
