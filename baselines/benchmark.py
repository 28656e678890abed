"""``impact-gym benchmark --track NAME|all``: every controller on the held-out suite of a track, one table each.

For each track (``baselines.tracks``) every controller plays the track's 100 scenarios under its realism
profile (``evaluate``: one episode per controller and scenario, the reference computed once per scenario and
realism draw). The table has one row per controller, over the whole suite:

| column                  | meaning                                                                         |
|-------------------------|---------------------------------------------------------------------------------|
| track ratio mean / max  | peak force / the realism-aware reference's (``oracle-realism``) on the same draw |
| ideal ratio mean        | peak force / the ideal oracle's (the absorber without realism)                  |
| bottom-outs             | episodes that reached the stroke end with more than 2 % of the impact energy    |
| residual energy         | mean kinetic energy left at the episode end [J]                                 |
| decision time           | mean wall time of one ``predict`` call [us] (this machine, this run)            |

``lower_bound_violations``: the reference must be a near lower bound, so a non-privileged controller whose
mean track ratio is below ``1 - LOWER_BOUND_TOLERANCE`` (0.99) is reported (printed and marked in the table).
``leaderboard_markdown`` writes every track's table into one file (``docs/leaderboard.md``), with the command
that regenerates it.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Sequence
from typing import Any

import numpy as np

from .tracks import TRACKS

LOWER_BOUND_TOLERANCE = 0.01

COLUMNS: tuple[tuple[str, str], ...] = (
    ("controller", "controller"),
    ("n", "n"),
    ("track_ratio_mean", "track ratio (mean)"),
    ("track_ratio_max", "track ratio (max)"),
    ("ideal_ratio_mean", "ideal-oracle ratio (mean)"),
    ("bottom_outs", "bottom-outs"),
    ("residual_energy_mean", "residual energy [J] (mean)"),
    ("decision_time_us", "decision time [us]"),
)


def _finite(xs: Sequence[float]) -> np.ndarray:
    a = np.asarray(xs, dtype=float)
    return a[np.isfinite(a)]


def track_rows(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per controller over all its records (columns of ``COLUMNS``), in the order of the records."""
    rows = []
    for name in dict.fromkeys(r["controller"] for r in records):
        mine = [r for r in records if r["controller"] == name]
        track = _finite([r["track_peak_force_ratio"] for r in mine])
        ideal = _finite([r["peak_force_ratio"] for r in mine])
        rows.append({
            "controller": name,
            "privileged": bool(mine[0]["privileged"]),
            "n": len(mine),
            "track_ratio_mean": float(track.mean()) if track.size else math.nan,
            "track_ratio_max": float(track.max()) if track.size else math.nan,
            "ideal_ratio_mean": float(ideal.mean()) if ideal.size else math.nan,
            "bottom_outs": int(sum(bool(r["bottomed_out"]) for r in mine)),
            "residual_energy_mean": float(np.mean([r["residual_energy"] for r in mine])),
            "decision_time_us": float(np.mean([r["decision_time_s"] for r in mine])) * 1e6,
        })
    return rows


def lower_bound_violations(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Non-privileged controllers that beat the reference by more than ``LOWER_BOUND_TOLERANCE`` on average."""
    return [r["controller"] for r in rows
            if not r["privileged"] and r["track_ratio_mean"] < 1.0 - LOWER_BOUND_TOLERANCE]


def _cell(key: str, v: Any) -> str:
    if isinstance(v, str):
        return v
    if key in ("n", "bottom_outs"):
        return str(int(v))
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    if key == "decision_time_us":
        return f"{v:.1f}"
    if key == "residual_energy_mean":
        return f"{v:.3f}"
    return f"{v:.3f}"


def track_markdown(track: str, rows: Sequence[dict[str, Any]]) -> str:
    """The markdown table of one track (privileged controllers marked, lower-bound violations flagged)."""
    t = TRACKS[track]
    bad = set(lower_bound_violations(rows))
    lines = [f"### Track `{track}` (realism `{t.realism}`, {rows[0]['n'] if rows else 0} scenarios, seeds "
             f"{t.seed}-{t.seed + (rows[0]['n'] if rows else 1) - 1})", "",
             "| " + " | ".join(h for _, h in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in sorted(rows, key=lambda r: (r["track_ratio_mean"], r["controller"])):
        name = r["controller"] + (" (privileged)" if r["privileged"] else "") + (" **beats the reference**"
                                                                                   if r["controller"] in bad else "")
        lines.append("| " + " | ".join(_cell(k, name if k == "controller" else r[k]) for k, _ in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def leaderboard_markdown(tables: dict[str, list[dict[str, Any]]], command: str, wall_times_s: dict[str, float]) -> str:
    """``docs/leaderboard.md``: every track's table, how it was made, and the lower-bound check."""
    out = ["# Leaderboard: every controller on every track", "",
           "Generated by `" + command + "` (do not edit by hand: re-run it). Each track is a fixed held-out suite of "
           "random scenarios (single and double impacts as the default randomization draws them) played under "
           "its realism profile (`impact_gym.baselines.tracks`). The *track ratio* is a controller's peak force "
           "over the realism-aware privileged reference `oracle-realism` on the same scenario and realism draw "
           "(it reads the true state and plans through the episode's own valve, fault and leak); the "
           "*ideal-oracle ratio* is over the oracle on the ideal absorber. Rows sorted by mean track ratio; "
           "decision time is this machine's, measured in the run.", ""]
    for track, rows in tables.items():
        out.append(track_markdown(track, rows))
        bad = lower_bound_violations(rows)
        out.append(f"Wall time {wall_times_s.get(track, math.nan):.0f} s. Lower-bound check (no non-privileged "
                   f"controller below {1 - LOWER_BOUND_TOLERANCE:.2f} mean track ratio): "
                   + ("**violated by " + ", ".join(bad) + "**" if bad else "met") + ".\n")
    out.append(f"Machine: {platform.machine()}, Python {platform.python_version()}, {platform.system()}.\n")
    return "\n".join(out)
