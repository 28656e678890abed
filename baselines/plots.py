"""Figures from episode traces in the style of the paper's Figs. 3-11, one PNG per scenario comparing controllers.

Each figure (``plot_scenario``) has four panels, every controller in its own colour:

(a) valve opening ``A_v`` [mm^2] vs time [ms] (paper Figs. 3c-f, 6, 9), drawn as steps: the opening is held
    over each control period;
(b) total absorber force ``F_abs`` [N] vs displacement [mm] (Figs. 4, 8, 11); the legend gives the absorbed
    energy, the area under the curve ``integral F_abs du`` [J] (``episode.absorbed_energy_j``), against the
    impact energy;
(c) total force vs time with the actually optimal force ``F_opt`` of Eq. (29) on the same trajectory (dotted,
    Figs. 3a-b, 5, 7, 10);
(d) equivalent mass ``M_eq`` [kg] vs time (Eq. 36, Figs. 6, 9): the controller's identified value where it keeps
    one, else the env's value on the true state (the oracle's is the true mass of its target, ``M_I`` and then
    ``M_I + M_II``). ``M_eq`` passes through infinity when the acceleration changes
    sign at a second impact, so the axis is symmetric-logarithmic (linear within +-1 kg) and clipped to
    +-``MASS_CLIP_KG``.

Every controller of a figure has its own colour and line style (``line_styles``); the privileged oracle (the
reference of the peak-force ratio) is drawn on top. Time axes end shortly
after the force has been released (``active_end_ms``). ``plot_run(run, out_dir)`` writes one figure per
scenario of a ``RunResult`` (see ``runfiles.load_run``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from impact_gym.fileio import atomic_write

from .episode import RELEASED_FRACTION, absorbed_energy_j

MASS_CLIP_KG = 1e3
COLOURS = {
    "oracle": "black",
    "eppc": "tab:blue",
    "eppc-optimal": "tab:cyan",
    "hpc": "tab:orange",
    "hpc-analog": "tab:brown",
    "passive": "tab:gray",
    "passive-tuned": "tab:green",
}
#: The colours a figure takes in turn (its controllers' own ``COLOURS`` first), then again with the next line style.
PALETTE: tuple[str, ...] = ("black", "tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                            "tab:pink", "tab:gray", "tab:olive", "tab:cyan", "gold", "navy", "lime", "teal",
                            "maroon", "magenta", "darkkhaki")
LINE_STYLES: tuple[Any, ...] = ("-", (0, (5, 2)), (0, (1, 1.5)), (0, (6, 2, 1, 2)), (0, (2, 3)))


def line_styles(names: Sequence[str]) -> dict[str, tuple[str, Any]]:
    """A distinct ``(colour, line style)`` for every controller of a figure, however many.

    A controller keeps its own colour (``COLOURS``) when no other of the figure has taken it; the others take
    the unused colours of ``PALETTE`` in turn, and once every colour is taken the next line style of
    ``LINE_STYLES`` (so 18 controllers are told apart by colour alone, 90 by colour and line style)."""
    out: dict[str, tuple[str, Any]] = {}
    used: set[tuple[str, Any]] = set()
    for name in dict.fromkeys(names):
        own = COLOURS.get(name)
        if own is not None and (own, LINE_STYLES[0]) not in used:
            pick = (own, LINE_STYLES[0])
        else:
            pick = next(((c, ls) for ls in LINE_STYLES for c in PALETTE if (c, ls) not in used), None)
            if pick is None:
                raise ValueError(f"a figure can tell at most {len(PALETTE) * len(LINE_STYLES)} controllers apart, "
                                 f"got {len(dict.fromkeys(names))}")
        out[name] = pick
        used.add(pick)
    return out


def safe_filename(name: str) -> str:
    """A scenario name as a file name (letters, digits, ``-_.`` kept; no leading dot)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._-")[:80] or "scenario"


def figure_names(names: Sequence[str]) -> dict[str, str]:
    """A distinct PNG file name per scenario name: the name itself where it is a safe file name, else its
    ``safe_filename`` with 8 hex digits of its SHA-1 (``"x y"``, ``"x_y"`` and ``"x/y"`` give three files);
    distinct also on case-insensitive file systems."""
    import hashlib

    out: dict[str, str] = {}
    used: set[str] = set()
    for name in dict.fromkeys(names):
        stem = safe_filename(name)
        if stem != name:
            stem = f"{stem}-{hashlib.sha1(name.encode('utf-8', 'surrogatepass')).hexdigest()[:8]}"
        candidate, k = stem, 1
        while candidate.casefold() in used:
            k += 1
            candidate = f"{stem}-{k}"
        used.add(candidate.casefold())
        out[name] = f"{candidate}.png"
    return out


def active_end_ms(trace: dict[str, np.ndarray], released_fraction: float = RELEASED_FRACTION) -> float:
    """Last time [ms] at which the total force is still at least ``released_fraction`` of its peak
    (default ``episode.RELEASED_FRACTION``, the end of the hold phase).

    The time axes end a little after it, not at the episode end: a fixed orifice leaves the object creeping
    with almost no force (pressures equalised) until the time limit.
    """
    f = trace["force_abs"]
    carrying = np.flatnonzero(f >= released_fraction * float(np.nanmax(f))) if f.size else np.array([], dtype=int)
    if carrying.size == 0:
        return float(trace["t"][-1]) * 1e3 if f.size else 0.0
    return float(trace["t"][min(int(carrying[-1]) + 1, f.size - 1)]) * 1e3


def plot_scenario(
    scenario_name: str,
    episodes: Sequence[tuple[dict[str, Any], dict[str, np.ndarray]]],
    out_path: str | Path,
    dpi: int = 110,
) -> Path:
    """One 2x2 figure for ``scenario_name`` from ``(record, trace)`` pairs (one per controller); returns the path."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8), constrained_layout=True)
    ax_a, ax_b, ax_c, ax_d = axes.ravel()
    e_imp = None
    t_end_ms = 0.0
    styles = line_styles([str(rec["controller"]) for rec, _ in episodes])
    for rec, tr in episodes:
        name = str(rec["controller"])
        col, ls = styles[name]
        # The privileged controllers (the reference) on top and dashed (a pattern of their own), so the controllers
        # that reach them stay visible under them.
        ref = bool(rec.get("privileged", False))
        style = {"color": col, "zorder": 5 if ref else 2, "ls": (0, (4, 2)) if ref and ls == "-" else ls}
        t_ms = tr["t"] * 1e3
        t_end_ms = max(t_end_ms, active_end_ms(tr))
        e_imp = rec.get("impact_energy", e_imp)
        area = tr["valve_area"] * 1e6
        ax_a.step(t_ms, area, where="pre", lw=1.0, label=name, **style)
        ax_b.plot(tr["displacement"] * 1e3, tr["force_abs"], lw=1.2,
                  label=f"{name}: {absorbed_energy_j(tr):.1f} J, peak {rec['peak_force']:.0f} N", **style)
        ax_c.plot(t_ms, tr["force_abs"], lw=1.2, label=f"{name} F_abs", **style)
        ax_c.plot(t_ms, tr["force_opt"], color=col, lw=0.7, ls=":", alpha=0.8, zorder=1)
        m_eq = np.clip(np.nan_to_num(tr["equivalent_mass"], nan=np.nan, posinf=MASS_CLIP_KG, neginf=-MASS_CLIP_KG),
                       -MASS_CLIP_KG, MASS_CLIP_KG)
        src = rec.get("equivalent_mass_source", "")
        kind = "identified" if src == "controller" and not ref else "true"
        ax_d.plot(t_ms, m_eq, lw=1.0, label=f"{name} ({kind})", **style)
    ax_a.set(xlabel="time [ms]", ylabel="valve opening A_v [mm^2]", title="(a) valve opening")
    title_b = "(b) force vs displacement (legend: absorbed energy"
    title_b += f" of {e_imp:.1f} J)" if e_imp is not None else ")"
    ax_b.set(xlabel="displacement u [mm]", ylabel="total force F_abs [N]", title=title_b)
    ax_c.set(xlabel="time [ms]", ylabel="force [N]", title="(c) total force and optimal force Eq. 29 (dotted)")
    ax_d.set(xlabel="time [ms]", ylabel="M_eq [kg]", title="(d) equivalent mass, Eq. 36 (symlog, clipped)")
    ax_d.set_yscale("symlog", linthresh=1.0)
    ax_d.set_ylim(-MASS_CLIP_KG * 1.2, MASS_CLIP_KG * 1.2)
    peak = max((float(np.nanmax(tr["force_abs"])) for _, tr in episodes), default=1.0)
    ax_c.set_ylim(bottom=min(0.0, ax_c.get_ylim()[0]), top=1.15 * peak)
    for ax in (ax_a, ax_c, ax_d):
        ax.set_xlim(0.0, 1.08 * t_end_ms if t_end_ms > 0.0 else None)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    ax_a.legend(fontsize=8, loc="best")
    ax_b.legend(fontsize=7, loc="best")
    ax_d.legend(fontsize=7, loc="best")
    fig.suptitle(f"impact-gym: {scenario_name}")
    out_path = Path(out_path)
    try:
        with atomic_write(out_path, "wb") as fh:  # a run killed mid-figure leaves no torn PNG
            fig.savefig(fh, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return out_path


def plot_run(run: Any, out_dir: str | Path, scenarios: Sequence[str] | None = None) -> list[Path]:
    """One figure per scenario of ``run`` (a ``RunResult`` with traces) into ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    by_scenario: dict[str, list[tuple[dict[str, Any], dict[str, np.ndarray]]]] = {}
    for rec, tr in zip(run.records, run.traces, strict=False):
        if tr is None:
            continue
        by_scenario.setdefault(rec["scenario_name"], []).append((rec, tr))
    if not by_scenario:
        raise ValueError("no traces to plot: the run was saved without traces (its .npz is missing or empty)")
    names = list(by_scenario) if scenarios is None else [s for s in scenarios if s in by_scenario]
    files = figure_names(list(by_scenario))  # over the whole run: a name's file does not depend on the selection
    return [plot_scenario(n, by_scenario[n], out_dir / files[n]) for n in names]
