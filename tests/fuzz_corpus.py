"""The fuzzing corpus: generators of bad input for every kind lfsynth reads, and the commands
that read each kind (run by tests/test_fuzz.py through tests/fuzz_runner.py).

A :class:`Case` is one command line on one generated input. Every case must end with exit 0
(the input happened to be usable) or exit 2 with one line naming a file or an option; never a
traceback, an internal error, a hang, a blow-up of memory, a changed input or a left-behind
output. ``must_fail`` cases (inputs that are wrong by construction) may not exit 0.

The cases live in one module per class of input (tests/fuzz_cases_*.py); what they share (the
:class:`Case` record, the small valid inputs, byte-level mutations) is in tests/helpers_fuzz.py.
"""

from __future__ import annotations

from pathlib import Path

import fuzz_cases_cli
import fuzz_cases_disk
import fuzz_cases_folders
import fuzz_cases_hci2013
import fuzz_cases_hdf5
import fuzz_cases_lfsynth_h5
import fuzz_cases_names
import fuzz_cases_outputs
import fuzz_cases_plenoptic
import fuzz_cases_scans
import fuzz_cases_scans_and_picks
from helpers_fuzz import Case, base_inputs, edited_copy, png_declaring, write

__all__ = ["Case", "base_inputs", "build", "edited_copy", "png_declaring", "write"]

#: Modules of the first hardening pass: ``cases(root, base)`` writes under ``root`` itself.
FIRST_PASS = (
    fuzz_cases_lfsynth_h5,
    fuzz_cases_hci2013,
    fuzz_cases_folders,
    fuzz_cases_plenoptic,
    fuzz_cases_scans_and_picks,
    fuzz_cases_cli,
)
#: Modules of the second hardening pass: each writes under ``root / <module name>``.
SECOND_PASS = (
    fuzz_cases_names,
    fuzz_cases_outputs,
    fuzz_cases_disk,
    fuzz_cases_scans,
    fuzz_cases_hdf5,
)


def build(root: Path) -> list[Case]:
    """Write every generated input under ``root`` and return the cases that read them."""
    base = base_inputs(root / "base")
    cases: list[Case] = []
    for module in FIRST_PASS:
        cases += module.cases(root, base)
    for module in SECOND_PASS:
        cases += module.cases(root / module.__name__, base)
    return cases
