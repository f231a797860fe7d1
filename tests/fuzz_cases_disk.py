"""Fuzz cases of the second hardening pass: writes that find no room ("disk full").

Every kind of writer (a light field, an HCI 2016 folder, an HCI 2013 file, an estimate in HDF5,
a PNG) runs under a file size limit (``RLIMIT_FSIZE``: each write past it fails with EFBIG,
set by the runner for the case alone) and, where the test may mount one, on a full tmpfs
(ENOSPC). Each must end in one line naming the output, leave no lock and no partial output —
except a light field's ``OUT.partial`` that the same command resumes, which the line names.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from helpers_fuzz import Case

KIND = "disk full"
#: Bytes a file may grow to in the file-size cases: less than any file of these outputs needs.
FILE_SIZE_LIMIT = 2 << 10
#: Size of the tmpfs of the ENOSPC cases.
SMALL_DISK = "48k"


def cases(root: Path, base: dict) -> list[Case]:
    """The cases of this class, their outputs under ``root`` (and on a small tmpfs there when
    it can be mounted; :func:`unmount` removes it)."""
    root.mkdir(parents=True, exist_ok=True)
    found = []
    for name, argv, resumable in _commands(base, root / "limit"):
        found.append(
            Case(
                KIND,
                f"file size limit / {name}",
                argv,
                [str(base["h5"]), str(base["hci2016"])],
                [argv_output(argv)],
                must_fail=True,
                keeps_partial=resumable,
                file_size_limit=FILE_SIZE_LIMIT,
            )
        )
    disk = root / "small_disk"
    if _mount(disk):
        (disk / "filler").write_bytes(b"\0" * (36 << 10))  # what is left holds no output
        for name, argv, resumable in _commands(base, disk):
            found.append(
                Case(
                    KIND,
                    f"full tmpfs / {name}",
                    argv,
                    [str(base["h5"]), str(base["hci2016"])],
                    [argv_output(argv)],
                    must_fail=True,
                    keeps_partial=resumable,
                )
            )
    return found


def argv_output(argv: list[str]) -> str:
    """The output a command line names (after ``-o``, else its last word)."""
    return argv[argv.index("-o") + 1] if "-o" in argv else argv[-1]


def _commands(base: dict, out: Path) -> list[tuple[str, list[str], bool]]:
    """(name, argv, writes a resumable light field) of one command per kind of writer."""
    out.mkdir(parents=True, exist_ok=True)
    h5 = str(base["h5"])
    return [
        (
            "import hci2016 (light field)",
            ["import", str(base["hci2016"]), "--format", "hci2016", "-o", str(out / "imported.h5")],
            True,
        ),
        ("export hci2016 (folder)", ["export", h5, "--format", "hci2016", str(out / "hci")], False),
        (
            "export hci2013 (HDF5 file)",
            ["export", h5, "--format", "hci2013", str(out / "lf2013.h5")],
            False,
        ),
        (
            "estimate -o .h5",
            ["estimate", h5, "--method", "st", "-o", str(out / "estimate.h5")],
            False,
        ),
        ("preview (PNG)", ["preview", h5, "-o", str(out / "sheet.png")], False),
    ]


def _mount(where: Path) -> bool:
    """Mount a tmpfs of :data:`SMALL_DISK` at ``where``; False where that is not permitted."""
    where.mkdir(parents=True, exist_ok=True)
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={SMALL_DISK}", "tmpfs", str(where)],
            capture_output=True,
            timeout=30,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def unmount(root: Path) -> None:
    """Unmount the tmpfs :func:`cases` mounted under ``root``, if it did."""
    disk = root / "small_disk"
    if os.path.ismount(disk):
        if subprocess.run(["umount", str(disk)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(disk)], capture_output=True)
