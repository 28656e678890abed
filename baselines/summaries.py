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


def summary_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The summary as a GitHub markdown table."""
    head = "| " + " | ".join(t for _, t in SUMMARY_COLUMNS) + " |"
    sep = "|" + "|".join("---" if k in ("controller", "group") else "---:" for k, _ in SUMMARY_COLUMNS) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(k, r[k]) for k, _ in SUMMARY_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def summary_table(rows: Sequence[dict[str, Any]], title: str = "impact-gym evaluation"):
    """The summary as a ``rich.table.Table``."""
    from rich.table import Table

    table = Table(title=title)
    for k, t in SUMMARY_COLUMNS:
        table.add_column(t, justify="left" if k in ("controller", "group") else "right")
    last = None
    for r in rows:
        if last is not None and r["controller"] != last:
            table.add_section()
        last = r["controller"]
        table.add_row(*[_fmt(k, r[k]) for k, _ in SUMMARY_COLUMNS])
    return table
