"""The tables of an evaluation report as a paper uses them (docs/estimators.md, "Tables for
papers"): one method's scenes with their mean and median, its categories, its material classes,
the benchmark protocol's ids and layer 1; several methods side by side with the best of each
column in bold. Each table is written as HTML, Markdown, CSV and LaTeX (booktabs).
"""

from __future__ import annotations

import csv
import html
import io
import math
from dataclasses import dataclass, field

import numpy as np

from lfsynth.analysis import keys as k
from lfsynth.analysis.baseline import NOT_SCORED, rule_for

#: The summary metrics (lfsynth's metrics of layer 0, all pixels); the dataset table adds the
#: runtime.
SUMMARY = (
    k.MSE100,
    k.badpix_key(0.07),
    k.badpix_key(0.03),
    k.Q25,
    k.BUMPINESS,
    k.DISCONTINUITIES,
    k.REL_DEPTH_UNDER_1PCT,
)
DATASET = (*SUMMARY, "seconds")
MATERIAL = (k.MSE100, k.badpix_key(0.07), k.badpix_key(0.03), k.Q25, k.INVALID_PCT)
LAYER1 = (k.MSE100, k.badpix_key(0.07), k.Q25, k.FOUND_PCT)
LOCK = (k.LOCK_LAYER0_PCT, k.LOCK_LAYER1_PCT, k.LOCK_NEITHER_PCT, k.PIXELS)
#: Statistics over scenes, as row names.
STATS = ("mean", "median")


@dataclass
class Table:
    """A titled table: ``rows`` name -> {column: value}; ``stem`` names its files; ``bold``: mark
    the best value of each scored column (rows are methods)."""

    stem: str
    title: str
    columns: tuple[str, ...]
    rows: dict[str, dict] = field(default_factory=dict)
    bold: bool = False

    def best(self) -> dict[str, float]:
        """column -> its best value over the rows (scored columns of a ``bold`` table)."""
        if not self.bold:
            return {}
        out = {}
        for column in self.columns:
            if column in NOT_SCORED:
                continue
            values = [_number(r.get(column)) for r in self.rows.values()]
            values = [v for v in values if v is not None and math.isfinite(v)]
            if len(values) > 1:
                higher = rule_for(column).higher_is_better if column != "seconds" else False
                out[column] = max(values) if higher else min(values)
        return out


def _number(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def cell(value) -> str:
    """A value as a table shows it: 3 decimals, integers as they are, "–" for none, "nan"."""
    if value is None:
        return "–"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return str(value)
    return "nan" if math.isnan(value) else f"{value:.3f}"


def _is_best(table_best: dict, column: str, value) -> bool:
    v = _number(value)
    return column in table_best and v is not None and math.isfinite(v) and v == table_best[column]


def to_html(table: Table, links: str = "") -> str:
    best = table.best()
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ("", *table.columns))
    body = []
    for name, row in table.rows.items():
        cells = []
        for c in table.columns:
            text = html.escape(cell(row.get(c)))
            cells.append(
                f"<td><b>{text}</b></td>" if _is_best(best, c, row.get(c)) else f"<td>{text}</td>"
            )
        body.append(f"<tr><td>{html.escape(name)}</td>{''.join(cells)}</tr>")
    return (
        f"<h3>{html.escape(table.title)}</h3>{links}"
        f"<table class='sortable' id='{html.escape(table.stem)}'><tr>{head}</tr>"
        + "".join(body)
        + "</table>"
    )


def to_markdown(table: Table) -> list[str]:
    best = table.best()
    lines = [
        f"{table.title}:",
        "",
        "| | " + " | ".join(table.columns) + " |",
        "|" + "---|" * (len(table.columns) + 1),
    ]
    for name, row in table.rows.items():
        values = [
            f"**{cell(row.get(c))}**" if _is_best(best, c, row.get(c)) else cell(row.get(c))
            for c in table.columns
        ]
        lines.append(f"| {name} | " + " | ".join(values) + " |")
    return lines


def to_csv(table: Table) -> str:
    """The table as CSV: a header row (``name`` and the columns), numbers in full precision,
    empty cells for none."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["name", *table.columns])
    for name, row in table.rows.items():
        writer.writerow([name, *("" if row.get(c) is None else row.get(c) for c in table.columns)])
    return out.getvalue()


_LATEX_SPECIAL = {c: "\\" + c for c in "&%$#_{}"} | {
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "\\": r"\textbackslash{}",
    "×": r"$\times$",
    "–": "--",
}


def latex_text(text: str) -> str:
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in str(text))


def to_latex(table: Table) -> str:
    """The table as a LaTeX ``tabular`` with booktabs rules (``\\usepackage{booktabs}``), the best
    value of each column in ``\\textbf``."""
    best = table.best()
    lines = [
        f"% {latex_text(table.title)} (lfsynth evaluate)",
        "\\begin{tabular}{l" + "r" * len(table.columns) + "}",
        "\\toprule",
        " & ".join(["", *(latex_text(c) for c in table.columns)]) + " \\\\",
        "\\midrule",
    ]
    previous = None
    for name, row in table.rows.items():
        if name in STATS and previous not in STATS:
            lines.append("\\midrule")  # the statistics below the scenes
        previous = name
        values = []
        for c in table.columns:
            text = latex_text(cell(row.get(c)))
            values.append(f"\\textbf{{{text}}}" if _is_best(best, c, row.get(c)) else text)
        lines.append(" & ".join([latex_text(name), *values]) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}", ""]
    return "\n".join(lines)


def write_tables(folder: str, tables: list[Table]) -> tuple[str, list[str], dict[str, str]]:
    """Write ``tables/<stem>.csv`` and ``tables/<stem>.tex`` of every table into ``folder``;
    ``(html, markdown lines, {stem.csv|stem.tex: path})``, the HTML linking each table's files."""
    import os

    os.makedirs(os.path.join(folder, "tables"), exist_ok=True)
    parts, lines, paths = [], [], {}
    for table in tables:
        for ext, text in (("csv", to_csv(table)), ("tex", to_latex(table))):
            path = os.path.join(folder, "tables", f"{table.stem}.{ext}")
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
            paths[f"{table.stem}.{ext}"] = path
        links = (
            f"<p class='files'><a href='tables/{html.escape(table.stem)}.csv'>CSV</a> · "
            f"<a href='tables/{html.escape(table.stem)}.tex'>LaTeX</a></p>"
        )
        parts.append(to_html(table, links))
        lines += ["", *to_markdown(table)]
    return "".join(parts), lines, paths


def slug(text: str) -> str:
    """``text`` as a file stem: letters, digits, ``-`` and ``_``; anything else ``_``."""
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text) or "_"


# ----- what the tables hold -----------------------------------------------------------------
def _stats(rows: list[dict], columns) -> dict[str, dict]:
    """``{"mean": {...}, "median": {...}}`` of each column over ``rows`` (finite numbers only;
    None where a column has none)."""
    out = {s: {} for s in STATS}
    for c in columns:
        values = [_number(r.get(c)) for r in rows]
        values = [v for v in values if v is not None and math.isfinite(v)]
        out["mean"][c] = float(np.mean(values)) if values else None
        out["median"][c] = float(np.median(values)) if values else None
    return out


def _layer0(entry: dict) -> dict:
    return {**entry["metrics"]["layer0"]["all"], "seconds": entry.get("seconds")}


def _category(entry: dict) -> str:
    return entry.get("category") or "uncategorised"


def _material(entry: dict, name: str) -> dict | None:
    return entry["metrics"]["layer0"].get("by_material", {}).get(name)


def _protocol(entry: dict) -> dict | None:
    return entry["metrics"].get("benchmark") or None


def _protocol_ids(entries) -> tuple[str, ...]:
    ids = {}
    for entry in entries:
        ids.update(dict.fromkeys(k for k in (_protocol(entry) or {}) if k != "resolution"))
    return tuple(ids)


def _over(entries, select, columns, stat: str = "mean") -> dict:
    """``stat`` of each column over what ``select`` gives of each entry (None: left out)."""
    return _stats([v for v in map(select, entries) if v is not None], columns)[stat]


def _grouped(entries: list, groups, select_in, columns) -> dict[str, dict]:
    """``{"<group> (<n>) mean": ..., "<group> (<n>) median": ...}`` of each group, ``select_in
    (entry, group)`` giving an entry's row of the group (None: not in it)."""
    out = {}
    for group in groups:
        rows = [r for r in (select_in(e, group) for e in entries) if r is not None]
        for stat in STATS:
            out[f"{group} ({len(rows)}) {stat}"] = _stats(rows, columns)[stat]
    return out


def _classes(entries) -> list[str]:
    return sorted({c for e in entries for c in e["metrics"]["layer0"].get("by_material", {})})


def method_tables(report: dict) -> list[Table]:
    """One method's tables: every scene with the mean and median over scenes; mean and median
    per category; per material class (over the scenes that have it); the protocol's ids; layer 1
    and the layer lock where scenes have them."""
    scenes = report["scenes"]
    entries = list(scenes.values())

    def with_stats(rows: dict, columns) -> dict:
        return {**rows, **_stats(list(rows.values()), columns)}

    tables = [
        Table(
            "dataset",
            "scenes, with mean and median over them",
            DATASET,
            with_stats({n: _layer0(e) for n, e in scenes.items()}, DATASET),
        ),
        Table(
            "categories",
            "by category",
            DATASET,
            _grouped(
                entries,
                sorted({_category(e) for e in entries}),
                lambda e, c: _layer0(e) if _category(e) == c else None,
                DATASET,
            ),
        ),
    ]
    classes = _classes(entries)
    if classes:
        rows = _grouped(entries, classes, _material, MATERIAL)
        tables.append(Table("materials", "by material class (layer 0)", MATERIAL, rows))
    ids = _protocol_ids(entries)
    if ids:
        rows = {n: _protocol(e) for n, e in scenes.items() if _protocol(e)}
        title = "HCI benchmark protocol (the toolkit's ids)"
        tables.append(Table("protocol", title, ids, with_stats(rows, ids)))
    layer1 = {
        n: e["metrics"]["layer1"]["all"] for n, e in scenes.items() if "layer1" in e["metrics"]
    }
    if layer1:
        title = "layer 1 (what mirrors and glass show), with the share found"
        tables.append(Table("layer1", title, LAYER1, layer1))
    locks = {
        n: e["metrics"][k.LAYER_LOCK]["all"]
        for n, e in scenes.items()
        if e["metrics"].get(k.LAYER_LOCK, {}).get("all", {}).get(k.PIXELS)
    }
    if locks:
        title = "layer lock of the estimate on mirrors and glass"
        tables.append(Table("layer_lock", title, LOCK, locks))
    return tables


def comparison_tables(reports: dict[str, dict]) -> list[Table]:
    """Several methods (``reports``: name -> report) side by side, one row each, the best value
    of each column in bold, over the scenes every method scored: the mean and the median, the
    mean per category (with more than one), per material class and over the protocol's ids."""
    common = set.intersection(*(set(r["scenes"]) for r in reports.values())) if reports else set()
    entries = {m: [e for s, e in r["scenes"].items() if s in common] for m, r in reports.items()}
    everything = [e for es in entries.values() for e in es]
    n = len(common)

    def table(stem, title, select, columns, stat="mean") -> Table:
        rows = {m: _over(es, select, columns, stat) for m, es in entries.items()}
        return Table(stem, title, columns, rows, bold=True)

    tables = [
        table("dataset", f"mean over the {n} scenes every method scored", _layer0, DATASET),
        table("dataset_median", f"median over the {n} scenes", _layer0, DATASET, "median"),
    ]
    categories = sorted({_category(e) for e in everything})
    for c in categories if len(categories) > 1 else []:
        select = lambda e, c=c: _layer0(e) if _category(e) == c else None  # noqa: E731
        tables.append(table(f"category_{slug(c)}", f"category {c}: mean", select, DATASET))
    for c in _classes(everything):
        select = lambda e, c=c: _material(e, c)  # noqa: E731
        tables.append(table(f"material_{slug(c)}", f"material {c}: mean", select, MATERIAL))
    ids = _protocol_ids(everything)
    if ids:
        tables.append(table("protocol", "HCI benchmark protocol: mean", _protocol, ids))
    return tables
