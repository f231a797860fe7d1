"""What the command modules share: exit codes, the progress bar, option checks."""

from __future__ import annotations

import math
import sys
from contextlib import contextmanager

from lfsynth.core.camera import CameraGrid
from lfsynth.core.errors import InputError

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


@contextmanager
def progress(total: int | None, desc: str, unit: str = "view"):
    """A tqdm bar on stderr (hidden when stderr is not a terminal); yields ``step(*_)``."""
    from tqdm import tqdm

    tqdm.monitor_interval = (
        0  # no monitor thread: the process stays single-threaded (see lfsynth.core.hdf5)
    )
    bar = tqdm(total=total, desc=desc, unit=unit, leave=False, disable=None, file=sys.stderr)
    try:
        yield lambda *_: bar.update(1)
    finally:
        bar.close()


def parse_range(text: str, option: str = "--disparity-range") -> tuple[float, float]:
    try:
        lo, hi = (float(t) for t in text.split(":"))
    except ValueError:
        raise InputError(option, f"expected MIN:MAX in px, got {text!r}") from None
    if not hi > lo:
        raise InputError(option, f"{text}: MAX must be larger than MIN")
    return lo, hi


def check_workers(value: int | None) -> int | None:
    if value is not None and value < 1:
        raise InputError("--workers", f"{value}: at least one worker is needed")
    return value


def parse_pair(option: str, text: str, minimum: int = 1) -> tuple[int, int]:
    """``"AxB"`` → ``(A, B)``, both at least ``minimum``; InputError naming ``option`` otherwise."""
    try:
        a, b = (int(t) for t in text.lower().split("x"))
    except ValueError:
        raise InputError(option, f"expected AxB with integers, got {text!r}") from None
    if a < minimum or b < minimum:
        raise InputError(option, f"{text}: both sizes must be >= {minimum}")
    return a, b


def camera_from_args(args, camera):
    """The scene's default camera grid with the command-line overrides; InputError for bad
    values."""
    changes = {}
    for option, value in (("--grid", args.grid), ("--resolution", args.resolution)):
        if value is not None:
            changes["grid" if option == "--grid" else "resolution"] = parse_pair(option, value)
    if args.baseline_mm is not None:
        if not (math.isfinite(args.baseline_mm) and args.baseline_mm > 0):
            raise InputError(
                "--baseline-mm",
                f"{args.baseline_mm}: the baseline must be a positive number of millimetres",
            )
        changes["baseline_m"] = (args.baseline_mm / 1000.0, args.baseline_mm / 1000.0)
    if args.focus_m is not None:
        if not args.focus_m > 0:
            raise InputError(
                "--focus-m",
                f"{args.focus_m}: the focus plane must lie in front of the camera (> 0 m; inf "
                "allowed)",
            )
        changes["focus_distance_m"] = args.focus_m
    for key, option in (("grid", "--grid"), ("resolution", "--resolution")):
        if key in changes:
            try:
                camera.replace(**{key: changes[key]})
            except ValueError as exc:
                raise InputError(option, str(exc)) from None
    try:
        return camera.replace(**changes) if changes else camera
    except ValueError as exc:
        raise InputError("camera", str(exc)) from None


def default_camera():
    return CameraGrid(grid=(9, 9), resolution=(512, 512))


def check_number(
    option: str,
    value,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
    allow_inf: bool = False,
) -> None:
    """InputError naming ``option`` unless ``value`` (None: not given) is a number (finite
    unless ``allow_inf``) with ``minimum <= value <= maximum`` and ``value > above``."""
    if value is None:
        return
    ok = (
        isinstance(value, (int, float))
        and not math.isnan(value)
        and (allow_inf or math.isfinite(value))
    )
    ok = (
        ok
        and (minimum is None or value >= minimum)
        and (maximum is None or value <= maximum)
        and (above is None or value > above)
    )
    if not ok:
        bounds = [
            f">= {minimum:g}" if minimum is not None else "",
            f"> {above:g}" if above is not None else "",
            f"<= {maximum:g}" if maximum is not None else "",
        ]
        wanted = " and ".join(b for b in bounds if b)
        raise InputError(
            option,
            f"{value}: expected a "
            f"{'' if allow_inf else 'finite '}number{' ' + wanted if wanted else ''}",
        )
