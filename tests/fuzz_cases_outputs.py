"""Fuzz cases of the second hardening pass: outputs that are not regular files ("outputs").

Devices (``/dev/null``), FIFOs, sockets and symbolic links as the output, and the same planted
at ``OUT.partial`` and ``OUT.lock``: every command must refuse them in one line, with or without
``--overwrite``, without blocking on a FIFO or writing through a link (docs/format.md,
"Outputs", rule 6). FIFOs and devices are listed neither as inputs (the runner reads inputs to
digest them, which would block) nor as outputs (they stay where they are); the victims that a
link points to are inputs, so a write through the link shows. tests/test_write_failures.py
checks the types of the nodes afterwards.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from helpers_fuzz import Case

KIND = "outputs"


def cases(root: Path, base: dict) -> list[Case]:
    """The cases of this class, their inputs written under ``root`` (``base``: the corpus's
    small valid inputs, :func:`helpers_fuzz.base_inputs`)."""
    root.mkdir(parents=True, exist_ok=True)
    return (
        _dev_null_cases(base)
        + _node_cases(root / "nodes", base)
        + _planted_cases(root / "planted", base)
    )


def _commands(base: dict, out: str) -> dict[str, list[str]]:
    """One command of each kind of writer, writing ``out``: a PNG (preview), a PFM (estimate),
    an HDF5 file through atomic_output (export hci2013), a folder (export hci2016) and a light
    field through the resumable writer (import, render)."""
    h5 = str(base["h5"])
    return {
        "preview": ["preview", h5, "-o", out],
        "estimate": ["estimate", h5, "-o", out],
        "export hci2013": ["export", h5, "--format", "hci2013", out],
        "export hci2016": ["export", h5, "--format", "hci2016", out],
        "import": ["import", str(base["hci2016"]), "-o", out],
        "render": [
            "render",
            "lambertian_small",
            "--grid",
            "1x1",
            "--resolution",
            "8x8",
            "--spp",
            "1",
            "-o",
            out,
        ],
    }


def _dev_null_cases(base: dict) -> list[Case]:
    """``-o /dev/null --overwrite`` once turned the device into a regular file."""
    found = []
    for name, argv in _commands(base, "/dev/null").items():
        if name != "estimate":  # estimate wants .pfm/.png/.h5: its device case is in _node_cases
            found.append(
                Case(
                    KIND, f"/dev/null --overwrite / {name}", argv + ["--overwrite"], must_fail=True
                )
            )
    return found


def _node_cases(root: Path, base: dict) -> list[Case]:
    """A FIFO, a socket, a character device and a link as the output itself."""
    root.mkdir(parents=True)
    victim = root / "victim.pfm"
    victim.write_bytes(b"Pf\n1 1\n-1\n\0\0\0\0")
    nodes = {
        "fifo": _fifo(root / "fifo.pfm"),
        "socket": _socket(root / "socket.pfm"),
        "device": _device(root / "device.pfm"),
        "link": _link(root / "link.pfm", victim),
    }
    found = []
    for kind, node in nodes.items():
        if node is None:
            continue
        for name, overwrite in (
            ("estimate", []),
            ("estimate", ["--overwrite"]),
            ("preview", ["--overwrite"]),
            ("export hci2013", ["--overwrite"]),
        ):
            label = f"{kind} as the output{' --overwrite' if overwrite else ''} / {name}"
            found.append(
                Case(
                    KIND,
                    label,
                    _commands(base, str(node))[name] + overwrite,
                    [str(victim)],
                    must_fail=True,
                )
            )
    folder_fifo = _fifo(root / "fifo_folder")  # where a folder goes
    found.append(
        Case(
            KIND,
            "fifo as the output folder --overwrite / export hci2016",
            _commands(base, str(folder_fifo))["export hci2016"] + ["--overwrite"],
            must_fail=True,
        )
    )
    found.append(
        Case(
            KIND,
            "fifo as the light field --overwrite / import",
            _commands(base, str(nodes["fifo"]))["import"] + ["--overwrite"],
            must_fail=True,
        )
    )
    return found


def _planted_cases(root: Path, base: dict) -> list[Case]:
    """FIFOs, links, devices, sockets and hard links planted at ``OUT.partial`` and ``OUT.lock``
    of a fresh output (opening a FIFO to resume or lock it blocks; a link would be written
    through; a hard-linked lock file would be truncated)."""
    root.mkdir(parents=True)
    victim = root / "victim.txt"
    victim.write_text("precious\n")
    found = []
    every = {
        "fifo": _fifo,
        "socket": _socket,
        "device": _device,
        "link": lambda p: _link(p, victim),
        "hard link": lambda p: _hard_link(p, victim),
    }
    some = {kind: every[kind] for kind in ("fifo", "link")}
    for i, (name, ext, plants) in enumerate(
        (
            ("estimate", ".pfm", every),
            ("import", ".h5", every),
            ("preview", ".png", some),
            ("export hci2013", ".h5", some),
            ("export hci2016", "", some),
        )
    ):
        for suffix in (".partial", ".lock"):
            for kind, plant in plants.items():
                out = root / f"{i}_{kind.replace(' ', '_')}{suffix.replace('.', '_')}{ext}"
                if plant(Path(str(out) + suffix)) is None:
                    continue
                found.append(
                    Case(
                        KIND,
                        f"{kind} at OUT{suffix} / {name}",
                        _commands(base, str(out))[name],
                        [str(victim)],
                        must_fail=True,
                    )
                )
    return found


# ----- the nodes ---------------------------------------------------------------------------------
def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _socket(path: Path) -> Path:
    os.mknod(path, stat.S_IFSOCK | 0o600)
    return path


def _device(path: Path) -> Path | None:
    """A character device like /dev/null (needs CAP_MKNOD: None without it)."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError):
        return None
    return path


def _link(path: Path, target: Path) -> Path:
    path.symlink_to(target)
    return path


def _hard_link(path: Path, target: Path) -> Path:
    os.link(target, path)
    return path
