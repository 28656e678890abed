"""Summaries of evaluation records: per controller x scenario group means, maxima and counts, as tables.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

SUMMARY_COLUMNS: tuple[tuple[str, str], ...] = (
    ("controller", "controller"),
    ("group", "scenarios"),
    ("n", "n"),
    ("peak_ratio_mean", "peak / oracle (mean)"),
    ("peak_ratio_max", "peak / oracle (max)"),
    ("track_ratio_mean", "track ratio"),
    ("peak_force_mean", "peak force [N] (mean)"),
    ("bottom_outs", "bottom-outs"),
    ("return_mean", "return (mean)"),
    ("hold_spread_mean", "hold force spread (mean)"),
    ("residual_energy_mean", "residual energy [J] (mean)"),
    ("decision_time_us", "decision time [us]"),
)


def summarize(records: Sequence[dict[str, Any]], groups: str = "group") -> list[dict[str, Any]]:
    """Per controller x scenario group (and per controller over all): means, maxima and counts."""
    def nanmean(xs: list[float]) -> float:
        a = np.array([x for x in xs if x is not None], dtype=float)
        a = a[np.isfinite(a)]
        return float(a.mean()) if a.size else math.nan

    def nanmax(xs: list[float]) -> float:
        a = np.array([x for x in xs if x is not None], dtype=float)
        a = a[np.isfinite(a)]
        return float(a.max()) if a.size else math.nan

    controllers = list(dict.fromkeys(r["controller"] for r in records))
    group_names = list(dict.fromkeys(r[groups] for r in records))
    out = []
    for c in controllers:
        mine = [r for r in records if r["controller"] == c]
        for g in [*group_names, "all"]:
            rs = mine if g == "all" else [r for r in mine if r[groups] == g]
            if not rs or (g == "all" and len({r[groups] for r in mine}) < 2):
                continue
            out.append({
                "controller": c,
                "group": g,
                "n": len(rs),
                "peak_ratio_mean": nanmean([r["peak_force_ratio"] for r in rs]),
                "peak_ratio_max": nanmax([r["peak_force_ratio"] for r in rs]),
                "track_ratio_mean": nanmean([r.get("track_peak_force_ratio") for r in rs]),
                "track_ratio_max": nanmax([r.get("track_peak_force_ratio") for r in rs]),
                "peak_force_mean": nanmean([r["peak_force"] for r in rs]),
                "bottom_outs": int(sum(bool(r["bottomed_out"]) for r in rs)),
                "return_mean": nanmean([r["return"] for r in rs]),
                "hold_spread_mean": nanmean([r["hold_force_spread"] for r in rs]),
                "residual_energy_mean": nanmean([r["residual_energy"] for r in rs]),
                "decision_time_us": nanmean([r["decision_time_s"] for r in rs]) * 1e6,
            })
    return out


def _fmt(key: str, v: Any) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if key.startswith(("peak_ratio", "track_ratio")) or key == "hold_spread_mean":
        return f"{v:.3f}"
    if key in ("peak_force_mean", "decision_time_us"):
        return f"{v:.0f}" if v >= 100 else f"{v:.1f}"
    return f"{v:.3f}" if abs(v) < 100 else f"{v:.0f}"


#: Marks the peak-force ratios of a row with bottom-outs: an episode that reaches the end stop with energy to spare
#: is a failed absorption, whatever its peak ratio, so such a row must not look good in any table.
BOTTOMED_OUT_MARK = " *"
BOTTOMED_OUT_NOTE = ("* bottomed out (the end stop reached with more than 2 % of the impact energy) in some of "
                     "the row's episodes: the absorption failed there, whatever the ratio")


#: Shorter headers for the console table (the markdown keeps ``SUMMARY_COLUMNS``'), so it fits 100 columns.
CONSOLE_HEADERS: dict[str, str] = {
    "peak_ratio_mean": "peak /\noracle\nmean", "peak_ratio_max": "peak /\noracle\nmax",
    "track_ratio_mean": "track\nratio",
    "peak_force_mean": "peak\nforce\n[N]", "bottom_outs": "bottom\nouts", "return_mean": "return\nmean",
    "hold_spread_mean": "hold\nspread", "residual_energy_mean": "residual\nenergy\n[J]",
    "decision_time_us": "decision\ntime\n[us]",
}


def _cells(r: dict[str, Any]) -> list[str]:
    """A row's cells; its peak-force ratios marked when any of its episodes bottomed out."""
    marked = bool(r.get("bottom_outs"))
    return [_fmt(k, r[k]) + (BOTTOMED_OUT_MARK if marked and k.startswith(("peak_ratio", "track_ratio")) else "")
            for k, _ in SUMMARY_COLUMNS]


def summary_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The summary as a GitHub markdown table (with the bottom-out note under it when a row is marked)."""
    head = "| " + " | ".join(t for _, t in SUMMARY_COLUMNS) + " |"
    sep = "|" + "|".join("---" if k in ("controller", "group") else "---:" for k, _ in SUMMARY_COLUMNS) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append("| " + " | ".join(_cells(r)) + " |")
    if any(r.get("bottom_outs") for r in rows):
        lines += ["", BOTTOMED_OUT_NOTE.replace("* ", "\\* ", 1)]
    return "\n".join(lines) + "\n"


#: Columns the console table leaves out, in this order, when it would be wider than the terminal (the run files
#: and the markdown table keep them all).
DROPPABLE: tuple[str, ...] = ("residual_energy_mean", "hold_spread_mean", "peak_force_mean", "return_mean")


def summary_table(rows: Sequence[dict[str, Any]], title: str = "impact-gym evaluation", width: int | None = None):
    """The summary as a ``rich.table.Table`` (text, not markup: the units' brackets stay visible).

    Names and numbers are never cut: every column is as wide as its widest cell, and with ``width`` (the
    console's) the columns of ``DROPPABLE`` are left out, in turn, until the table fits (the caption says which)."""
    from rich.markup import escape
    from rich.table import Table

    marked = any(r.get("bottom_outs") for r in rows)
    cells = [_cells(r) for r in rows]
    heads = [CONSOLE_HEADERS.get(k, t) for k, t in SUMMARY_COLUMNS]
    widths = [max([*(len(w) for w in h.splitlines()), *(len(c[j]) for c in cells)]) for j, h in enumerate(heads)]
    keep = list(range(len(SUMMARY_COLUMNS)))
    left_out = []
    for key in DROPPABLE:
        if width is None or sum(widths[j] + 3 for j in keep) + 1 <= width:
            break
        j = [k for k, _ in SUMMARY_COLUMNS].index(key)
        keep.remove(j)
        left_out.append(SUMMARY_COLUMNS[j][1])
    notes = [BOTTOMED_OUT_NOTE] if marked else []
    if left_out:
        notes.append(f"left out to fit {width} columns: {', '.join(left_out)} (in the run files and --markdown)")
    table = Table(title=escape(title), caption=escape("\n".join(notes)) if notes else None)
    for j in keep:
        k = SUMMARY_COLUMNS[j][0]
        table.add_column(escape(heads[j]), justify="left" if k in ("controller", "group") else "right",
                         min_width=widths[j])
    last = None
    for r, c in zip(rows, cells, strict=True):
        if last is not None and r["controller"] != last:
            table.add_section()
        last = r["controller"]
        table.add_row(*[escape(c[j]) for j in keep])
    return table
