"""2-D/3-D correspondences ("picks") between the centre view and a scan, in CSV or JSON.

CSV: a header ``name,x_px,y_px,X_m,Y_m,Z_m`` and one row per pick: the pixel in the reference
(centre) view — OpenCV/lfsynth convention, the centre of pixel (0, 0) at 0.0 — and the point in
the scan frame (first scan's frame, metres). Rows with any empty field are unfilled template
rows and are skipped. JSON: ``{"points": [{"name": "p1", "pixel": [x, y], "scan": [X, Y, Z]}, ...]}``.
"""
from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass

import numpy as np

from lfsynth.errors import InputError

COLUMNS = ("name", "x_px", "y_px", "X_m", "Y_m", "Z_m")
#: Fewest picks accepted: a pose has 6 degrees of freedom and its covariance needs redundancy.
MIN_PICKS = 6


@dataclass(frozen=True)
class Picks:
    """Correspondences. ``pixels`` float64 [N, 2] (x, y) centre-view pixels, ``points`` float64
    [N, 3] scan-frame metres, ``names`` N strings, ``path`` where they came from."""

    pixels: np.ndarray
    points: np.ndarray
    names: tuple
    path: str = ""

    def __len__(self) -> int:
        return len(self.pixels)


def read_picks(path: str | os.PathLike) -> Picks:
    """Read picks from ``.csv`` or ``.json``; unfilled template rows are skipped.

    Raises:
        InputError: missing file, unknown type, malformed rows or numbers.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "picks file not found")
    suffix = os.path.splitext(path)[1].lower()
    rows = []
    try:
        if suffix == ".csv":
            with open(path, newline="") as fh:
                reader = csv.DictReader(fh)
                missing = [c for c in COLUMNS[1:] if c not in (reader.fieldnames or [])]
                if missing:
                    raise InputError(path, f"CSV header lacks column(s) {', '.join(missing)} (expected {','.join(COLUMNS)})")
                for i, row in enumerate(reader, start=2):
                    values = [(row.get(c) or "").strip() for c in COLUMNS[1:]]
                    if any(v == "" for v in values):
                        continue
                    try:
                        numbers = [float(v) for v in values]
                    except ValueError:
                        raise InputError(path, f"line {i}: not a number in {values}") from None
                    rows.append(((row.get("name") or f"p{len(rows) + 1}").strip(), numbers[:2], numbers[2:]))
        elif suffix == ".json":
            with open(path) as fh:
                doc = json.load(fh)
            for i, item in enumerate(doc.get("points", [])):
                if item.get("pixel") is None or item.get("scan") is None:
                    continue
                pixel, point = [float(v) for v in item["pixel"]], [float(v) for v in item["scan"]]
                if len(pixel) != 2 or len(point) != 3:
                    raise InputError(path, f"point {i}: 'pixel' needs 2 numbers and 'scan' 3")
                rows.append((str(item.get("name", f"p{i + 1}")), pixel, point))
        else:
            raise InputError(path, "picks must be a .csv or .json file")
    except (json.JSONDecodeError, UnicodeDecodeError, csv.Error, AttributeError, TypeError, ValueError) as exc:
        raise InputError(path, f"cannot read picks: {exc}") from None
    pixels = np.array([r[1] for r in rows], np.float64).reshape(-1, 2)
    points = np.array([r[2] for r in rows], np.float64).reshape(-1, 3)
    if not (np.all(np.isfinite(pixels)) and np.all(np.isfinite(points))):
        raise InputError(path, "picks hold non-finite numbers")
    return Picks(pixels, points, tuple(r[0] for r in rows), path)


def write_picks(path: str | os.PathLike, pixels: np.ndarray, points: np.ndarray | None = None, names=None) -> str:
    """Write picks (or, with ``points`` None, a template with empty scan columns) as CSV/JSON."""
    path = os.fspath(path)
    pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
    names = list(names) if names is not None else [f"p{i + 1}" for i in range(len(pixels))]
    tmp = path + ".partial"
    if path.lower().endswith(".json"):
        doc = {"convention": "pixel (x, y) in the reference view, pixel centre at 0.0; scan point in metres", "points": [
            {"name": n, "pixel": p.tolist(), "scan": None if points is None else np.asarray(points)[i].tolist()} for i, (n, p) in enumerate(zip(names, pixels))
        ]}
        with open(tmp, "w") as fh:
            json.dump(doc, fh, indent=1)
    else:
        with open(tmp, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(COLUMNS)
            for i, (n, p) in enumerate(zip(names, pixels)):
                scan = ["", "", ""] if points is None else [f"{c:.6f}" for c in np.asarray(points)[i]]
                writer.writerow([n, f"{p[0]:.3f}", f"{p[1]:.3f}", *scan])
    os.replace(tmp, path)
    return path


def check_picks(picks: Picks, image_size_yx: tuple[int, int], minimum: int = MIN_PICKS) -> None:
    """Reject picks a pose cannot come from.

    Raises:
        InputError: fewer than ``minimum``; a pixel outside the image; duplicate pixels or scan
            points; scan points (nearly) on one line or pixels on one line (degenerate).
    """
    Y, X = image_size_yx
    n = len(picks)
    if n < minimum:
        raise InputError(picks.path, f"{n} filled correspondence(s); a pose needs at least {minimum}")
    outside = np.flatnonzero((picks.pixels[:, 0] < -0.5) | (picks.pixels[:, 0] > X - 0.5) | (picks.pixels[:, 1] < -0.5) | (picks.pixels[:, 1] > Y - 0.5))
    if len(outside):
        i = outside[0]
        raise InputError(picks.path, f"pick {picks.names[i]!r} at pixel ({picks.pixels[i, 0]:g}, {picks.pixels[i, 1]:g}) lies outside the {X}x{Y} image")
    for what, values in (("pixels", picks.pixels), ("scan points", picks.points)):
        if len(np.unique(np.round(values, 9), axis=0)) < n:
            raise InputError(picks.path, f"duplicate {what} among the picks")
        centred = values - values.mean(axis=0)
        s = np.linalg.svd(centred, compute_uv=False)
        if s[1] <= 1e-3 * s[0]:
            raise InputError(picks.path, f"the {what} lie on one line (degenerate correspondences)")
