"""2-D/3-D correspondences ("picks") between the centre view and a scan, in CSV or JSON.

CSV: a header ``name,x_px,y_px,X_m,Y_m,Z_m`` and one row per pick: the pixel in the reference
(centre) view — OpenCV/lfsynth convention, the centre of pixel (0, 0) at 0.0 — and the point in
the scan frame (first scan's frame, metres). Rows with any empty field are unfilled template
rows and are skipped. JSON:
``{"points": [{"name": "p1", "pixel": [x, y], "scan": [X, Y, Z]}, ...]}``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from lfsynth.core import limits
from lfsynth.core.errors import InputError
from lfsynth.core.jsontext import parse_json
from lfsynth.core.outputs import atomic_output
from lfsynth.groundtruth.scans import check_coordinates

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


#: Largest picks file read (bytes) and most CSV rows: picks are typed or clicked by hand.
MAX_PICKS_BYTES = 64 * 2**20
MAX_PICK_ROWS = 1_000_000


def read_picks(path: str | os.PathLike) -> Picks:
    """Read picks from ``.csv`` or ``.json``; unfilled template rows are skipped.

    Returns:
        :class:`Picks` with finite float64 ``pixels`` [N, 2] (px) and ``points`` [N, 3] (m).

    Raises:
        InputError: missing file, unknown type, a file larger than :data:`MAX_PICKS_BYTES` or
            with more than :data:`MAX_PICK_ROWS` rows, text that is not UTF-8, malformed JSON
            or CSV, a malformed row or point, a number that is not finite or, like any scan
            coordinate, beyond :data:`.scans.MAX_COORDINATE` (pose arithmetic would overflow).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(path, "picks file not found")
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".csv", ".json"):
        raise InputError(path, "picks must be a .csv or .json file")
    text = _read_text(path)
    rows = _csv_rows(path, text) if suffix == ".csv" else _json_rows(path, text)
    pixels = np.array([r[1] for r in rows], np.float64).reshape(-1, 2)
    points = np.array([r[2] for r in rows], np.float64).reshape(-1, 3)
    check_coordinates(path, pixels, "picks file (pixels)")
    check_coordinates(path, points, "picks file (scan points)")
    return Picks(pixels, points, tuple(r[0] for r in rows), path)


def _read_text(path: str) -> str:
    """The file as text, after its size and row count are checked; a UTF-8 BOM is dropped."""
    raw = limits.read_bounded(path, MAX_PICKS_BYTES, "picks file")
    rows = max(raw.count(b"\n"), raw.count(b"\r"))
    if rows > MAX_PICK_ROWS:
        raise InputError(
            path, f"picks file has {rows} lines, more than the limit of {MAX_PICK_ROWS}"
        )
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            path, f"picks file is not UTF-8 text (byte {exc.start} is 0x{raw[exc.start]:02x})"
        ) from None


def _csv_rows(path: str, text: str) -> list[tuple[str, list[float], list[float]]]:
    """(name, [x, y] px, [X, Y, Z] m) per filled row of a picks CSV."""
    rows = []
    try:
        reader = csv.DictReader(io.StringIO(text, newline=""))
        missing = [c for c in COLUMNS[1:] if c not in (reader.fieldnames or [])]
        if missing:
            raise InputError(
                path,
                f"CSV header lacks column(s) {', '.join(missing)} (expected {','.join(COLUMNS)})",
            )
        for row in reader:
            values = [_text(row.get(c)) for c in COLUMNS[1:]]
            if any(v == "" for v in values):
                continue
            numbers = [_field_number(path, v, f"line {reader.line_num}") for v in values]
            rows.append((_text(row.get("name")) or f"p{len(rows) + 1}", numbers[:2], numbers[2:]))
    except csv.Error as exc:
        raise InputError(path, f"malformed CSV ({_short(str(exc))})") from None
    return rows


def _json_rows(path: str, text: str) -> list[tuple[str, list[float], list[float]]]:
    """(name, [x, y] px, [X, Y, Z] m) per filled point of a picks JSON document."""
    doc = parse_json(text, path)
    points = doc.get("points")
    if not isinstance(points, list):
        raise InputError(
            path,
            f"JSON 'points' is {type(points).__name__ if 'points' in doc else 'missing'} "
            '(a list of {"name", "pixel", "scan"} expected)',
        )
    rows = []
    for i, item in enumerate(points):
        if not isinstance(item, dict):
            raise InputError(
                path,
                f"point {i} is a JSON {type(item).__name__} (an object with 'pixel' and 'scan' "
                "expected)",
            )
        if item.get("pixel") is None or item.get("scan") is None:
            continue
        pixel, point = item["pixel"], item["scan"]
        if not (
            isinstance(pixel, list)
            and isinstance(point, list)
            and len(pixel) == 2
            and len(point) == 3
        ):
            raise InputError(path, f"point {i}: 'pixel' needs 2 numbers and 'scan' 3")
        numbers = [_field_number(path, v, f"point {i}") for v in pixel + point]
        rows.append((_text(item.get("name")) or f"p{i + 1}", numbers[:2], numbers[2:]))
    return rows


def _field_number(path: str, value, where: str) -> float:
    """A finite float from a CSV field or a JSON number, or InputError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise InputError(path, f"{where}: {_short(repr(value))} is not a number")
    try:
        number = float(value)
    except (ValueError, OverflowError):
        raise InputError(path, f"{where}: {_short(repr(value))} is not a number") from None
    if not math.isfinite(number):
        raise InputError(path, f"{where}: {_short(repr(value))} is not a finite number")
    return number


def _text(value) -> str:
    """A CSV field or JSON name as stripped text ('' for None; numbers as written)."""
    if value is None:
        return ""
    if isinstance(value, list):  # surplus CSV fields
        value = ",".join(map(str, value))
    return str(value).strip() if isinstance(value, (str, int, float)) else _short(repr(value))


def _short(text: str, size: int = 60) -> str:
    """``text`` on one line, at most ``size`` characters (for messages)."""
    text = text.replace("\r", "\\r").replace("\n", "\\n")
    return text if len(text) <= size else text[: size - 3] + "..."


def write_picks(
    path: str | os.PathLike,
    pixels: np.ndarray,
    points: np.ndarray | None = None,
    names=None,
    *,
    overwrite: bool = True,
    inputs=(),
) -> str:
    """Write picks (or, with ``points`` None, a template with empty scan columns) as CSV/JSON,
    under the output policy of :mod:`lfsynth.core.outputs` (an existing file replaced only with
    ``overwrite``, never one of ``inputs``, never anything but a regular file)."""
    path = os.fspath(path)
    pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
    names = list(names) if names is not None else [f"p{i + 1}" for i in range(len(pixels))]
    with atomic_output(path, overwrite=overwrite, inputs=inputs) as tmp:
        if path.lower().endswith(".json"):
            doc = {
                "convention": "pixel (x, y) in the reference view, pixel centre at 0.0; "
                "scan point in metres",
                "points": [
                    {
                        "name": n,
                        "pixel": p.tolist(),
                        "scan": None if points is None else np.asarray(points)[i].tolist(),
                    }
                    for i, (n, p) in enumerate(zip(names, pixels))
                ],
            }
            with open(tmp, "w") as fh:
                json.dump(doc, fh, indent=1)
        else:
            with open(tmp, "w", newline="") as fh:
                writer = csv.writer(fh)
                writer.writerow(COLUMNS)
                for i, (n, p) in enumerate(zip(names, pixels)):
                    scan = (
                        ["", "", ""]
                        if points is None
                        else [f"{c:.6f}" for c in np.asarray(points)[i]]
                    )
                    writer.writerow([n, f"{p[0]:.3f}", f"{p[1]:.3f}", *scan])
    return path


def check_picks(picks: Picks, image_size_yx: tuple[int, int], minimum: int = MIN_PICKS) -> None:
    """Reject picks a pose cannot come from.

    Raises:
        InputError: pixels and points of other shapes than [N, 2] and [N, 3] or not finite;
            fewer than ``minimum``; a pixel outside the image; duplicate pixels or scan points;
            scan points (nearly) on one line or pixels on one line (degenerate).
    """
    Y, X = image_size_yx
    n = len(picks)
    if picks.pixels.shape != (n, 2) or picks.points.shape != (n, 3) or len(picks.names) != n:
        raise InputError(
            picks.path,
            f"picks of shapes {picks.pixels.shape} and {picks.points.shape} with "
            f"{len(picks.names)} names (pixels [N, 2], points [N, 3], N names expected)",
        )
    if not (np.all(np.isfinite(picks.pixels)) and np.all(np.isfinite(picks.points))):
        raise InputError(
            picks.path, "picks hold non-finite numbers (finite pixels and scan points expected)"
        )
    if n < minimum:
        raise InputError(
            picks.path, f"{n} filled correspondence(s); a pose needs at least {minimum}"
        )
    outside = np.flatnonzero(
        (picks.pixels[:, 0] < -0.5)
        | (picks.pixels[:, 0] > X - 0.5)
        | (picks.pixels[:, 1] < -0.5)
        | (picks.pixels[:, 1] > Y - 0.5)
    )
    if len(outside):
        i = outside[0]
        raise InputError(
            picks.path,
            f"pick {_short(repr(picks.names[i]))} at pixel ({picks.pixels[i, 0]:g}, "
            f"{picks.pixels[i, 1]:g}) lies outside the {X}x{Y} image",
        )
    for what, values in (("pixels", picks.pixels), ("scan points", picks.points)):
        if len(np.unique(np.round(values, 9), axis=0)) < n:
            raise InputError(picks.path, f"duplicate {what} among the picks")
        centred = values - values.mean(axis=0)
        s = np.linalg.svd(centred, compute_uv=False)
        if s[1] <= 1e-3 * s[0]:
            raise InputError(picks.path, f"the {what} lie on one line (degenerate correspondences)")
