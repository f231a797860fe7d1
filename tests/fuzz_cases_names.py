"""Fuzz cases of the second hardening pass: names from inputs used as paths ("input names"),
symbolic links out of the folder the user named (also "input names"), declared totals over many
images ("totals"), and signals while a command writes ("signals")."""

from __future__ import annotations

import json
import os
import re
import shutil
import struct
import zlib
from pathlib import Path

import h5py
import numpy as np
from helpers_fuzz import Case, png_declaring, write


def cases(root: Path, base: dict) -> list[Case]:
    """The cases of these classes, their inputs written under ``root`` (``base``: the corpus's
    small valid inputs, :func:`helpers_fuzz.base_inputs`)."""
    root.mkdir(parents=True, exist_ok=True)
    return (
        _name_cases(root / "names", base)
        + _link_cases(root / "links", base)
        + _total_cases(root / "totals", base)
        + _signal_cases(root / "signals")
    )


def _hci_with_scene(folder: Path, base: dict, scene: str) -> Path:
    shutil.copytree(base["hci2016"], folder)
    cfg = folder / "parameters.cfg"
    cfg.write_text(re.sub(r"(?m)^scene = .*$", f"scene = {scene}", cfg.read_text()))
    return folder


def _escapes(report: Path, scene: str) -> list[str]:
    """Where figures named after ``scene`` would land if the name were used as a path (inside the
    report's partial folder, and inside the report folder)."""
    found = []
    for folder in (report, Path(str(report) + ".partial")):
        for suffix in (".png", "_badpix.png", "_regions.png"):
            found.append(os.path.normpath(os.path.join(folder, scene + suffix)))
    return found


def _name_cases(root: Path, base: dict) -> list[Case]:
    root.mkdir(parents=True)
    out = root / "out"
    out.mkdir()
    cases = []
    absolute = str(root / "absolute_x")
    for i, scene in enumerate(("../../escaped_x", absolute, "..", ".hidden", "a\\b", "x" * 300)):
        folder = _hci_with_scene(root / f"hci{i}", base, scene)
        report = out / f"r{i}"
        cases.append(
            Case(
                "input names",
                f"scene {scene[:30]!r} in parameters.cfg / evaluate",
                ["evaluate", str(folder), "--method", "st", "-o", str(report)],
                [str(folder)],
                [str(report), *_escapes(report, scene)],
                must_fail=True,
            )
        )
    # the same names in an .h5's scene attribute
    for i, scene in enumerate(("../x_h5", str(root / "abs_h5"))):
        path = root / f"scene{i}.h5"
        shutil.copy(base["h5"], path)
        with h5py.File(path, "a") as f:
            f.attrs["scene"] = scene
        report = out / f"h{i}"
        cases.append(
            Case(
                "input names",
                f"scene attribute {scene[:30]!r} / evaluate",
                ["evaluate", str(path), "--method", "st", "-o", str(report)],
                [str(path)],
                [str(report), *_escapes(report, scene)],
                must_fail=True,
            )
        )
    # --predictions: the scene name may not reach outside the submission
    folder = _hci_with_scene(root / "hci_pred", base, "../../outside_pred")
    submission = root / "submission"
    (submission / "disp_maps").mkdir(parents=True)
    outside = os.path.normpath(submission / "disp_maps" / "../../outside_pred.pfm")
    shutil.copy(base["hci2016"] / "gt_disp_lowres.pfm", outside)
    report = out / "pred"
    cases.append(
        Case(
            "input names",
            "scene '../../outside_pred' / evaluate --predictions",
            ["evaluate", str(folder), "--predictions", str(submission), "-o", str(report)],
            [str(folder), outside],
            [str(report)],
            must_fail=True,
        )
    )
    # dataset manifests: scene names and files
    for i, (name, record) in enumerate(
        (
            ("../../ds_escape", {"status": "done"}),
            ("s0", {"status": "done", "file": "/etc/passwd"}),
            ("s1", {"status": "done", "file": "../outside.h5"}),
            ("s2", "done"),
        )
    ):
        ds = root / f"dataset{i}"
        ds.mkdir()
        shutil.copy(base["h5"], ds / "s0.h5")
        (ds / "manifest.json").write_text(
            json.dumps({"version": 1, "settings": {"seed": 0}, "scenes": {name: record}})
        )
        target = out / f"dx{i}"
        cases.append(
            Case(
                "input names",
                f"manifest scene {name!r} {str(record)[:40]} / dataset export",
                ["dataset", "export", str(ds), "--format", "hci2016", str(target)],
                [str(ds)],
                [str(target), os.path.normpath(os.path.join(str(target) + ".partial", name))],
                must_fail=True,
            )
        )
    return cases


def _link_cases(root: Path, base: dict) -> list[Case]:
    """Views, files and predictions linked out of the folder given; ESLF without ``--views``."""
    root.mkdir(parents=True)
    out = root / "out"
    out.mkdir()
    return (
        _folder_link_cases(root, base, out)
        + _prediction_link_cases(root, base, out)
        + _eslf_cases(root, out)
    )


def _folder_link_cases(root: Path, base: dict, out: Path) -> list[Case]:
    """A view of a folder, HCI 2016 and Stanford folder (or the cfg, a PFM) linked out of it."""
    outside = root / "outside.png"
    shutil.copy(base["hci2016"] / "input_Cam004.png", outside)
    cases = []
    # a folder of R_C.png views, one of them a link out of the folder
    views = root / "views"
    views.mkdir()
    for i in range(9):
        shutil.copy(base["hci2016"] / f"input_Cam{i:03d}.png", views / f"{i // 3}_{i % 3}.png")
    os.remove(views / "1_1.png")
    os.symlink("../outside.png", views / "1_1.png")
    cases.append(
        Case(
            "input names",
            "view linked out of the folder / import folder",
            ["import", str(views), "--format", "folder", "-o", str(out / "f.h5")],
            [str(views)],
            [str(out / "f.h5")],
            must_fail=True,
        )
    )
    # HCI 2016: a view and the cfg linked out
    for i, name in enumerate(("input_Cam004.png", "parameters.cfg", "gt_disp_lowres.pfm")):
        folder = root / f"hci{i}"
        shutil.copytree(base["hci2016"], folder)
        target = root / f"outside{i}{Path(name).suffix}"
        shutil.move(folder / name, target)
        os.symlink(target, folder / name)
        cases.append(
            Case(
                "input names",
                f"{name} linked out of the folder / import hci2016",
                ["import", str(folder), "--format", "hci2016", "-o", str(out / f"h{i}.h5")],
                [str(folder)],
                [str(out / f"h{i}.h5")],
                must_fail=True,
            )
        )
    # Stanford: a view linked out
    st = root / "stanford"
    shutil.copytree(base["stanford"], st)
    victim = sorted(st.glob("out_*.png"))[4]
    shutil.move(victim, root / "outside_st.png")
    os.symlink(root / "outside_st.png", victim)
    cases.append(
        Case(
            "input names",
            "view linked out of the folder / import stanford",
            ["import", str(st), "--format", "stanford", "-o", str(out / "s.h5")],
            [str(st)],
            [str(out / "s.h5")],
            must_fail=True,
        )
    )
    return cases


def _prediction_link_cases(root: Path, base: dict, out: Path) -> list[Case]:
    cases = []
    # a submission whose prediction (and whose disp_maps folder) is a link from outside
    for i, how in enumerate(("file", "folder")):
        submission = root / f"submission{i}"
        elsewhere = root / f"elsewhere{i}"
        elsewhere.mkdir()
        shutil.copy(base["hci2016"] / "gt_disp_lowres.pfm", elsewhere / "plates.pfm")
        submission.mkdir()
        if how == "file":
            (submission / "disp_maps").mkdir()
            os.symlink(elsewhere / "plates.pfm", submission / "disp_maps" / "plates.pfm")
        else:
            os.symlink(elsewhere, submission / "disp_maps")
        cases.append(
            Case(
                "input names",
                f"prediction {how} linked from outside / evaluate --predictions",
                [
                    "evaluate",
                    str(base["hci2016"]),
                    "--predictions",
                    str(submission),
                    "-o",
                    str(out / f"p{i}"),
                ],
                [str(base["hci2016"]), str(elsewhere)],
                [str(out / f"p{i}")],
                must_fail=True,
            )
        )
    return cases


def _eslf_cases(root: Path, out: Path) -> list[Case]:
    cases = []
    # ESLF without --views: the documented 14 views apply, and a broken file says what is wrong
    eslf = root / "eslf.png"
    image = (np.indices((14 * 6, 14 * 8)).sum(axis=0) % 251).astype(np.uint8)
    _write_png_grey(eslf, image)
    cases.append(
        Case(
            "input names",
            "ESLF of 14x14 views without --views / import",
            ["import", str(eslf), "--format", "eslf", "-o", str(out / "e.h5")],
            [str(eslf)],
            [str(out / "e.h5")],
            allowed=(0,),
        )
    )
    for i, (name, data) in enumerate(
        (("empty", b""), ("not an image", b"hello"), ("13 px", None), ("a folder", "folder"))
    ):
        path = root / f"eslf_{i}.png"
        if data is None:
            _write_png_grey(path, np.zeros((13, 13), np.uint8))
        elif data == "folder":
            path.mkdir()
        else:
            write(path, data)
        cases.append(
            Case(
                "input names",
                f"ESLF {name} without --views / import",
                ["import", str(path), "--format", "eslf", "-o", str(out / f"e{i}.h5")],
                [str(path)],
                [str(out / f"e{i}.h5")],
                must_fail=True,
            )
        )
    return cases


def _write_png_grey(path: Path, image: np.ndarray) -> None:
    """A valid 8-bit grey PNG of ``image`` (uint8 [Y, X])."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    rows = b"".join(b"\0" + row.tobytes() for row in image)
    head = struct.pack(">IIBBBBB", image.shape[1], image.shape[0], 8, 0, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", head)
        + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )


def _total_cases(root: Path, base: dict) -> list[Case]:
    """Headers declaring images that are small one by one but huge together."""
    root.mkdir(parents=True)
    out = root / "out"
    out.mkdir()
    return (
        _folder_total_cases(root, out)
        + _stanford_total_cases(root, out)
        + _hci_total_cases(root, base, out)
    )


def _folder_total_cases(root: Path, out: Path) -> list[Case]:
    cases = []
    for side, label in (
        (16000, "nine 16000² headers"),
        (30000, "nine 30000² headers"),
        (8192, "nine 8192² headers (0.6 GP)"),
    ):
        folder = root / f"views{side}"
        folder.mkdir()
        for i in range(9):
            write(folder / f"{i // 3}_{i % 3}.png", png_declaring(side, side))
        allowed = (0, 2)
        cases.append(
            Case(
                "totals",
                f"{label} / import folder",
                ["import", str(folder), "--format", "folder", "-o", str(out / f"v{side}.h5")],
                [str(folder)],
                [str(out / f"v{side}.h5")],
                must_fail=True,
                allowed=allowed,
            )
        )
    one = root / "one30000"
    one.mkdir()
    write(one / "0_0.png", png_declaring(30000, 30000))
    cases.append(
        Case(
            "totals",
            "one 30000² header / import folder",
            ["import", str(one), "--format", "folder", "-o", str(out / "one.h5")],
            [str(one)],
            [str(out / "one.h5")],
            must_fail=True,
        )
    )
    return cases


def _stanford_total_cases(root: Path, out: Path) -> list[Case]:
    cases = []
    st = root / "stanford"
    st.mkdir()
    for r in range(3):
        for c in range(3):
            write(st / f"out_{r:02d}_{c:02d}_{-r:.6f}_{c:.6f}_.png", png_declaring(16000, 16000))
    cases.append(
        Case(
            "totals",
            "nine 16000² Stanford views / import stanford",
            ["import", str(st), "--format", "stanford", "-o", str(out / "st.h5")],
            [str(st)],
            [str(out / "st.h5")],
            must_fail=True,
        )
    )
    return cases


def _hci_total_cases(root: Path, base: dict, out: Path) -> list[Case]:
    cases = []
    hci = root / "hci"
    shutil.copytree(base["hci2016"], hci)
    cfg = hci / "parameters.cfg"
    text = re.sub(
        r"(?m)^image_resolution_x_px = .*$", "image_resolution_x_px = 16000", cfg.read_text()
    )
    cfg.write_text(
        re.sub(r"(?m)^image_resolution_y_px = .*$", "image_resolution_y_px = 16000", text)
    )
    for i in range(9):
        write(hci / f"input_Cam{i:03d}.png", png_declaring(16000, 16000))
    cases.append(
        Case(
            "totals",
            "nine 16000² HCI views / import hci2016",
            ["import", str(hci), "--format", "hci2016", "-o", str(out / "hci.h5")],
            [str(hci)],
            [str(out / "hci.h5")],
            must_fail=True,
        )
    )
    cases.append(
        Case(
            "totals",
            "nine 16000² HCI views / evaluate",
            ["evaluate", str(hci), "--method", "st", "-o", str(out / "hci_report")],
            [str(hci)],
            [str(out / "hci_report")],
            must_fail=True,
        )
    )
    return cases


def _signal_cases(root: Path) -> list[Case]:
    """A render stopped by SIGTERM, SIGHUP and SIGINT: the exit code says which, one line says
    what was left (the ``.partial`` a rerun resumes), the lock is gone."""
    root.mkdir(parents=True)
    cases = []
    for name, code in (("SIGTERM", 143), ("SIGHUP", 129), ("SIGINT", 130)):
        out = root / f"{name}.h5"
        argv = [
            "render",
            "lambertian_small",
            "--grid",
            "9x9",
            "--resolution",
            "64x64",
            "--spp",
            "64",
            "-o",
            str(out),
        ]
        cases.append(
            Case(
                "signals",
                f"{name} during render",
                argv,
                [],
                [str(out)],
                allowed=(code,),
                keeps_partial=True,
                signal=(name, 6.0),
            )
        )
    out = root / "scans"
    argv = [
        "groundtruth",
        "simulate",
        "scanned_objects",
        "-o",
        str(out),
        "--grid",
        "9x9",
        "--resolution",
        "64x64",
        "--spp",
        "64",
    ]
    cases.append(
        Case(
            "signals",
            "SIGTERM during groundtruth simulate",
            argv,
            [],
            [str(out)],
            allowed=(143,),
            signal=("SIGTERM", 6.0),
        )
    )
    return cases
