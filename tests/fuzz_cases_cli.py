"""Fuzz cases of kind "cli values": command-line values out of range, of the wrong type or
naming the wrong thing, for every command.
"""

from __future__ import annotations

import os
from pathlib import Path

from helpers_fuzz import Case


def cases(root: Path, base: dict) -> list[Case]:
    """One case per bad command line; its outputs are the paths under ``root / "cli_out"`` it
    names (and ``x.h5``), its inputs the corpus's valid inputs it may read."""
    out = root / "cli_out"
    out.mkdir(parents=True, exist_ok=True)
    (out / "existing_dir").mkdir(exist_ok=True)
    x = str(out / "x.h5")
    values = (
        _render_values(base, out, x)
        + _capture_values(base, out, x)
        + _groundtruth_values(base, out, x)
        + _reader_values(base, out, x)
        + _dataset_and_import_values(base, out, x)
        + _global_option_values(base)
    )
    inputs = [
        str(base["h5"]),
        str(base["hci2016"]),
        str(base["stanford"]),
        str(base["picks"]),
        str(base["scan"]),
        str(base["xml"]),
        str(base["raytrix_raw"]),
        str(base["lfp_raw"]),
    ]
    found = []
    for argv in values:
        outputs = sorted(
            {a for a in argv if a.startswith(str(out) + os.sep) and "existing_dir" not in a} | {x}
        )
        found.append(Case("cli values", " ".join(argv), argv, inputs, outputs, must_fail=True))
    return found


def _render_values(base: dict, out: Path, x: str) -> list[list[str]]:
    """``render`` with bad grid, resolution, samples, seed, camera, parameters and outputs."""
    render = ["render", "lambertian_small", "-o", x]
    options = [
        ["--grid", "-3x3"],
        ["--grid", "0x3"],
        ["--grid", "3x"],
        ["--grid", "abc"],
        ["--grid", "100000x100000"],
        ["--grid", "3.5x3"],
        ["--resolution", "100000x100000"],
        ["--resolution", "-64x64"],
        ["--resolution", "64"],
        ["--spp", "0"],
        ["--spp", "-1"],
        ["--spp", "abc"],
        ["--seed", "-1"],
        ["--seed", str(2**40)],
        ["--baseline-mm", "nan"],
        ["--baseline-mm", "-1"],
        ["--baseline-mm", "inf"],
        ["--focus-m", "0"],
        ["--focus-m", "nan"],
        ["--focus-m", "-2"],
        ["--set", "nonsense"],
        ["--set", "no_such_param=1"],
        ["--mode", "batch", "--backend", "blender"],
        ["--workers", "0"],
    ]
    return [render + o for o in options] + [
        ["render", "lambertian_small", "-o", "/proc/x.h5", "--grid", "3x3"]
        + ["--resolution", "16x16"],
        ["render", "lambertian_small", "-o", str(out / "existing_dir"), "--overwrite"],
        ["render", "lambertian_small", "-o", str(out / "missing" / "x.h5")],
        ["render", "no_such_scene", "-o", x],
        ["render", str(base["h5"]), "-o", x],
    ]


def _capture_values(base: dict, out: Path, x: str) -> list[list[str]]:
    """``capture raytrix``, ``capture lytro`` and ``capture simulate`` with bad values."""
    raytrix = ["capture", "raytrix", str(base["raytrix_raw"]), "--calib", str(base["xml"])]
    raytrix += ["-o", x]
    lytro = ["capture", "lytro", str(base["lfp_raw"]), "--white", str(base["lfp_white"])]
    lytro += ["-o", x]
    simulate = ["capture", "simulate"]
    return [
        raytrix + ["--views", "99"],
        raytrix + ["--views", "2"],
        raytrix + ["--views", "-1"],
        raytrix + ["--view-step-px", "nan"],
        raytrix + ["--view-step-px", "0"],
        raytrix + ["--view-step-px", "-inf"],
        lytro + ["--views", "4"],
        lytro + ["--views", "99"],
        lytro + ["--black", "nan"],
        lytro + ["--white-level", "-5"],
        simulate + ["lytro", "lambertian_small", "-o", str(out / "s1"), "--size", "0x0"],
        simulate + ["lytro", "lambertian_small", "-o", str(out / "s2"), "--pitch-px", "nan"],
        simulate + ["lytro", "lambertian_small", "-o", str(out / "s3"), "--rotation-deg", "inf"],
        simulate + ["raytrix", "lambertian_small", "-o", str(out / "s4"), "--diameter-px", "0"],
        simulate + ["gantry", "lambertian_small", "-o", str(out / "s5"), "--jitter-mm", "-1"],
        simulate + ["gantry", "lambertian_small", "-o", str(out / "s6"), "--spp", "0"],
    ]


def _groundtruth_values(base: dict, out: Path, x: str) -> list[list[str]]:
    """``groundtruth simulate``, ``register`` and ``pick`` with bad values."""
    h5, scan = str(base["h5"]), str(base["scan"])
    simulate = ["groundtruth", "simulate", "scanned_objects", "-o"]
    register = ["groundtruth", "register", h5, "--scan", scan, "--points", str(base["picks"])]
    register += ["-o", x]
    return [
        simulate + [str(out / "s7"), "--spacing-mm", "0"],
        simulate + [str(out / "s8"), "--picks", "-3"],
        register + ["--max-incidence-deg", "nan"],
        register + ["--band-px", "-1"],
        register + ["--intrinsics-std", "a,b"],
        register + ["--poisson-depth", "99"],
        ["groundtruth", "pick", h5, "--scan", scan, "-o", str(out / "p.csv"), "--count", "0"],
    ]


def _reader_values(base: dict, out: Path, x: str) -> list[list[str]]:
    """``estimate``, ``evaluate`` and ``preview`` with bad values."""
    h5 = str(base["h5"])
    return [
        ["estimate", h5, "-o", str(out / "e.txt")],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--range", "nan:1"],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--range", "1:0"],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--range", "-4"],
        ["estimate", h5, "-o", str(out / "e.pfm"), "--method", "double", "--all-views"],
        ["evaluate", h5, "--method", "st", "-o", str(out / "r1"), "--tolerance", "nan"],
        ["evaluate", h5, "--method", "st", "-o", str(out / "r2"), "--tolerance", "-1"],
        ["evaluate", h5, "-o", str(out / "r3")],
        ["evaluate", h5, "--predictions", str(out / "nothing"), "-o", str(out / "r4")],
        ["evaluate", h5, "--method", "st", "--baseline", str(base["picks"]), "-o", str(out / "r5")],
        ["preview", h5, "-o", str(out / "s.png"), "--row", "-1"],
        ["preview", h5, "-o", str(out / "s.png"), "--col", "100000"],
    ]


def _dataset_and_import_values(base: dict, out: Path, x: str) -> list[list[str]]:
    """``dataset``, ``import``, ``info``, ``validate`` with bad values, and commands whose output
    is their own input."""
    h5, stanford = str(base["h5"]), str(base["stanford"])
    generate = ["dataset", "generate", "-o", str(out / "ds")]
    return [
        generate + ["--count", "0"],
        generate + ["--count", "1", "--disparity-range", "nan:1"],
        generate + ["--count", "1", "--mirror-fraction", "2"],
        generate + ["--count", "1", "--glass-fraction", "nan"],
        generate + ["--count", "1", "--grid", "0x0"],
        ["dataset", "export", str(out / "nope"), "--format", "hci2016", str(out / "dx")],
        ["dataset", "export", h5, "--format", "hci2016", str(out / "dx"), "--split", "a:b"],
        ["import", str(out / "nope"), "-o", x],
        ["import", h5, "-o", x],
        ["import", stanford, "--format", "stanford", "-o", x, "--focal-mm", "nan"],
        ["import", stanford, "--format", "stanford", "-o", x, "--sensor-mm", "-1"],
        ["info", str(out)],
        ["info", "/dev/null"],
        ["validate", str(out / "nope.h5")],
        ["export", h5, "--format", "hci2013", h5, "--overwrite"],
        ["preview", h5, "-o", h5, "--overwrite"],
        ["estimate", h5, "-o", h5, "--overwrite"],
        ["export", h5, "--format", "hci2016", str(base["h5"].parent), "--overwrite"],
    ]


def _global_option_values(base: dict) -> list[list[str]]:
    """Bad global options and limits, a command without its arguments, an unknown command."""
    h5 = str(base["h5"])
    return [
        ["--max-pixels", "abc", "info", h5],
        ["--max-pixels", "0", "info", h5],
        ["--max-views", "-1", "info", h5],
        ["--read-timeout", "nan", "info", h5],
        ["--max-pixels", "100", "info", h5],
        ["--max-views", "4", "info", h5],
        ["render"],
        ["nosuchcommand"],
    ]
