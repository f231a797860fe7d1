"""What the command modules share: exit codes, the progress bar, option checks."""
from __future__ import annotations

import math
import sys
from contextlib import contextmanager

from ..errors import InputError

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


@contextmanager
def progress(total: int | None, desc: str, unit: str = "view"):
    """A tqdm bar on stderr (hidden when stderr is not a terminal); yields ``step(*_)``."""
    from tqdm import tqdm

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
    """The scene's default camera grid with the command-line overrides; InputError for bad values."""
    changes = {}
    for option, value in (("--grid", args.grid), ("--resolution", args.resolution)):
        if value is not None:
            changes["grid" if option == "--grid" else "resolution"] = parse_pair(option, value)
    if args.baseline_mm is not None:
        if not (math.isfinite(args.baseline_mm) and args.baseline_mm > 0):
            raise InputError("--baseline-mm", f"{args.baseline_mm}: the baseline must be a positive number of millimetres")
        changes["baseline_m"] = (args.baseline_mm / 1000.0, args.baseline_mm / 1000.0)
    if args.focus_m is not None:
        if not args.focus_m > 0:
            raise InputError("--focus-m", f"{args.focus_m}: the focus plane must lie in front of the camera (> 0 m; inf allowed)")
        changes["focus_distance_m"] = args.focus_m
    return camera.replace(**changes) if changes else camera


def default_camera():
    from ..camera import CameraGrid

    return CameraGrid(grid=(9, 9), resolution=(512, 512))
