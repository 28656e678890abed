"""The paper's section 5, checked: every checkable statement of Tables 2-3 and Figs. 3-11 beside what the project
gives, and whether they agree. Writes ``docs/paper.md`` (the table, the sensitivity to the values the paper leaves
open, the figures) and ``docs/figures/paper_fig*.png``.

    python docs/experiments/paper_check.py                  # about 2 min
    python docs/experiments/paper_check.py --out /tmp/paper.md --figures /tmp/fig

Every episode is EPPC (``eppc``, the sub-optimal analytical strategy the paper's figures show, Fig. 2) on the
paper presets (``impact_gym.PRESETS``) at the default 0.1 ms control period, on ideal sensors and the ideal valve,
env ``-v1``; the optimal strategy of Eq. (53) is ``eppc-optimal-profile`` (identification every 0.1 ms, the valve
varied within the interval at 12.5 us). Ratios are peak forces over the privileged oracle's on the same scenario.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from paper_measures import (  # noqa: E402
    DT,
    PROFILE_DT,
    closed_stretches,
    early_oscillation,
    episode,
    held_windows,
    hold_force,
    jumps,
    m_eq_stats,
    oscillation,
    stage_spread,
    tracked,
)
from paper_sensitivity import lowered  # noqa: E402
from paper_sensitivity import markdown as sensitivity_markdown  # noqa: E402
from paper_sensitivity import measure as sensitivity_measure  # noqa: E402

import impact_gym  # noqa: E402
from impact_gym.scenario import HC_STIFFNESS_N_M15  # noqa: E402

#: The low-damping Hunt-Crossley presets of Figs. 7 and 10 by the element inside the absorber.
ELEMENT = {"double-10.4ms-contact-low": "no element", "double-elastic-contact-low": "spring",
           "double-viscous-contact-low": "damper"}


WINDOWS = 4  # the windows of the held second stage in row Fig. 7a,c,e
SIMILAR = 2.0  # "similar" and "large" in row Fig. 7a,c,e: within this factor of each other (or of the largest)


def _declining(w: list[tuple[float, float, float]]) -> bool:
    """Fig. 7a, "gradually declining oscillations last for the entire second stage": the largest window in the first
    half, each later one below the one before it, and the last one above zero."""
    c = [o for _, _, o in w]
    k = int(np.argmax(c))
    return k < len(c) / 2 and all(b < a for a, b in zip(c[k:], c[k + 1:], strict=False)) and c[-1] > 0.0


def _similar(w: list[tuple[float, float, float]]) -> bool:
    """Fig. 7c, "oscillations ... remain similar during the entire second stage": every window above zero and within
    ``SIMILAR`` of every other."""
    c = [o for _, _, o in w]
    return min(c) > 0.0 and max(c) <= SIMILAR * min(c)


def _growing(w: list[tuple[float, float, float]]) -> bool:
    """Fig. 7e, "the amplitude ... increases during the first part of the second stage and remains large until its
    end": the largest window after the first, and every window from it to the end at least 1 / ``SIMILAR`` of it."""
    c = [o for _, _, o in w]
    k = int(np.argmax(c))
    return k > 0 and c[k] > c[0] and min(c[k:]) >= c[k] / SIMILAR


#: The Fig. 7 presets' words and rules (row Fig. 7a,c,e).
FIG7_RULES = {"high": ("declining", _declining), "intermediate": ("similar", _similar),
              "low": ("growing, staying large", _growing)}


def _partly(checks: list[bool], failed: list[str] | None = None) -> bool | str:
    """``True`` when every check holds, ``"partly"`` when some do (with ``failed[i]`` of each check ``i`` that does
    not, when given), ``False`` when none does."""
    if all(checks) or not any(checks):
        return all(checks)
    why = [f for c, f in zip(checks, failed, strict=True) if not c] if failed else []
    return "partly" + (f": {', '.join(why)}" if why else "")


def measure() -> tuple[list[dict[str, str]], dict[str, Any], dict[str, dict[str, Any]]]:
    """Run the episodes; return the table rows, the sensitivity tables and the episodes for the figures."""
    ab, pr = impact_gym.AbsorberParams(), impact_gym.PRESETS
    rows: list[dict[str, str]] = []

    def row(ref: str, paper: str, ours: str, agree: bool | str) -> None:
        verdict = agree if isinstance(agree, str) else ("yes" if agree else "**no**")
        rows.append({"ref": ref, "paper": paper, "ours": ours, "agree": verdict})

    # Tables 2-3: the parameters.
    t2 = (ab.piston_diameter_m, ab.top_volume0_m3, ab.bottom_volume0_m3, ab.stroke_m, ab.pressure0_pa,
          ab.temperature0_k, pr["single-nominal"].mass, pr["single-nominal"].velocity)
    row("Table 2", "40 mm piston, 7.54 / 118.12 cm^3, 94 mm stroke, 300 kPa, 293.15 K, 5 kg at 5 m/s",
        f"{t2[0] * 1e3:g} mm, {t2[1] * 1e6:g} / {t2[2] * 1e6:g} cm^3, {t2[3] * 1e3:g} mm, {t2[4] / 1e3:g} kPa, "
        f"{t2[5]:g} K, {t2[6]:g} kg at {t2[7]:g} m/s (`AbsorberParams`, `single-nominal`)",
        t2 == (0.04, 7.54e-6, 118.12e-6, 0.094, 300e3, 293.15, 5.0, 5.0))
    d = pr["double-10.4ms"]
    row("Table 3", "M_I = 4 kg at 4.5 m/s, M_II = 2 kg at 5 m/s (facts.md's reading of the table)",
        f"{d.mass:g} kg at {d.velocity:g} m/s, {d.second_mass:g} kg at {d.second_velocity:g} m/s",
        (d.mass, d.velocity, d.second_mass, d.second_velocity) == (4.0, 4.5, 2.0, 5.0))

    # Section 5.1, Figs. 3-4.
    single = {s: episode(f"single-{s}") for s in ("nominal", "elastic", "viscous")}
    prof = {s: episode(f"single-{s}", "eppc-optimal-profile", PROFILE_DT) for s in ("nominal", "elastic", "viscous")}
    ratios = ", ".join(f"{s} {e['rec']['ratio']:.3f}" for s, e in single.items())
    row("5.1", "EPPC absorbs the entire energy of the unknown impact with the minimal force",
        f"peak / oracle: {ratios}; no bottom-out", all(e["rec"]["ratio"] < 1.02 and not e["rec"]["bottomed_out"]
                                                        for e in single.values()))
    agree = [abs(prof[s]["rec"]["peak_force"] / single[s]["rec"]["peak_force"] - 1.0) for s in ("elastic", "viscous")]
    row("Fig. 3a-b", "optimal (Eq. 53) and sub-optimal (Eq. 54) strategies give almost identical forces",
        f"peak of eppc-optimal-profile / EPPC: elastic {1 + agree[0]:.4f}, viscous "
        f"{prof['viscous']['rec']['peak_force'] / single['viscous']['rec']['peak_force']:.4f}", max(agree) < 0.02)
    jp = {s: jumps(prof[s]) for s in ("elastic", "viscous")}
    js = {s: jumps(single[s]) for s in ("elastic", "viscous")}
    row("Fig. 3c-d vs 3e-f", "optimal strategy: intensive opening and closing; sub-optimal: smooth after the closed "
        "start", "valve jumps > 5 % A_max (last one): optimal " + ", ".join(
            f"{s} {len(jp[s])} ({jp[s].max():.1f} ms)" for s in jp) + "; EPPC " + ", ".join(
            f"{s} {len(js[s])}" for s in js) + f" of {single['elastic']['rec']['duration_s'] * 1e3:.0f} ms",
        all(len(jp[s]) > 20 * max(len(js[s]), 1) and jp[s].max() > 15.0 for s in jp))
    jn = jumps(prof["nominal"])
    row("5.1 (why)", "the optimal strategy's jumps compensate the disturbance at each step start",
        f"undisturbed (nominal): {len(jn)} jumps (EPPC: {len(jumps(single['nominal']))})",
        len(jn) <= 2 * max(len(jumps(single["nominal"])), 1))
    spreads = {s: e["rec"]["hold_force_spread"] for s, e in single.items()}
    first = {s: closed_stretches(e)[0] for s, e in single.items()}
    row("Fig. 3, 5.1", "closed first to build the force, then an approximately constant force",
        "closed from " + ", ".join(f"{s} {a:.1f}-{b:.1f} ms" for s, (a, b) in first.items()) +
        "; hold-phase force spread (std / mean) " + ", ".join(f"{s} {v:.3f}" for s, v in spreads.items()),
        all(a == 0.0 for a, _ in first.values()) and max(spreads.values()) < 0.05)
    t_max = {}
    for s, e in single.items():
        sel = tracked(e)
        t, area = e["tr"]["t"][1:][sel], e["tr"]["valve_area"][1:][sel]
        t_max[s] = float((t[np.argmax(area)] - t[0]) / (t[-1] - t[0]))
    row("Fig. 3e-f", "the opening changes gradually and is largest in the middle of the process",
        "largest opening at " + ", ".join(f"{s} {v:.2f}" for s, v in t_max.items()) + " of the tracked time",
        all(0.3 <= v <= 0.7 for v in t_max.values()))
    el, vi = single["elastic"], single["viscous"]
    hs_el, end_el = el["rec"]["hold_start_s"] * 1e3, el["rec"]["duration_s"] * 1e3
    m_el = (m_eq_stats(el, 0.0, 1.0), m_eq_stats(el, hs_el, hs_el + 2.0), m_eq_stats(el, end_el - 6.0, end_el - 4.0))
    row("Fig. 4a", "elastic: M_eq starts at about the real 5 kg and decreases (Eq. 73)",
        "median M_eq: first ms {:.2f} kg, hold start {:.2f}, near the end {:.2f}".format(*m_el),
        abs(m_el[0] - 5.0) < 0.25 and m_el[0] > m_el[1] > m_el[2])
    hs_vi, end_vi = vi["rec"]["hold_start_s"] * 1e3, vi["rec"]["duration_s"] * 1e3
    first_vi = vi["tr"]["equivalent_mass"][1]  # the first identification (row 0: no force yet)
    m_vi = (first_vi, m_eq_stats(vi, hs_vi, hs_vi + 2.0), m_eq_stats(vi, end_vi - 3.0, end_vi - 1.0))
    row("Fig. 4b", "viscous: M_eq starts near zero, increases, ends at the real 5 kg",
        "M_eq: first identification (0.1 ms) {:.2f} kg, median at the hold start {:.2f}, near the end {:.2f}".format(
            *m_vi),
        m_vi[0] < 1.0 and m_vi[0] < m_vi[1] < m_vi[2] and abs(m_vi[2] - 5.0) < 0.5)

    # Section 5.2, Figs. 5-7.
    dbl = {tc: episode(f"double-{tc}ms") for tc in ("6.8", "10.4", "13.4")}
    seq = {}
    for tc, e in dbl.items():
        cs = closed_stretches(e)
        end_open = e["tr"]["valve_area"][-1] >= 0.99 * e["rec"]["amax"]
        seq[tc] = (len(cs) >= 2 and cs[0][0] == 0.0 and float(tc) <= cs[1][0] <= float(tc) + 1.0, end_open, cs)
    row("Fig. 5", "closed, held, closed again at the second impact, held, fully open at the stroke end",
        "; ".join(f"{tc} ms: closed {', '.join(f'{a:.1f}-{b:.1f}' for a, b in s[2][:3])} ms, "
                  f"{'open' if s[1] else 'not open'} at the end" for tc, s in seq.items()),
        all(s[0] and s[1] for s in seq.values()))
    levels = {tc: hold_force(e, float(tc) + 3.0) for tc, e in dbl.items()}
    row("Fig. 5b,d,f", "final force level lowest for the earliest second impact, highest for the latest",
        "median force of the last stage: " + ", ".join(f"{tc} ms {f:.0f} N" for tc, f in levels.items()),
        levels["6.8"] < levels["10.4"] < levels["13.4"])
    ke = 0.5 * (4.0 * 4.5**2 + 2.0 * 5.0**2)
    absorbed = {tc: e["rec"]["absorbed_energy"] / ke for tc, e in dbl.items()}
    row("Fig. 5", "absorbed energy (area under force-displacement) about the sum of both kinetic energies, the "
        "rest dissipated at the contact", "absorbed / (40.5 + 25 J): " + ", ".join(
            f"{tc} ms {a:.3f}" for tc, a in absorbed.items()) + "; ratios " + ", ".join(
            f"{tc} {e['rec']['ratio']:.3f}" for tc, e in dbl.items()),
        all(0.85 <= a <= 1.0 for a in absorbed.values()))
    # The valve's oscillations: with the project's two-period prediction (EPPC's default) and the paper's one.
    one = {name: episode(name, horizon_steps=1.0) for name in (
        "single-nominal", "single-elastic", "single-viscous", "double-10.4ms", "double-elastic", "double-viscous",
        "double-10.4ms-contact-high", "double-10.4ms-contact-intermediate", "double-10.4ms-contact-low",
        "double-elastic-contact-low", "double-viscous-contact-low")}

    early = early_oscillation  # the first 4 ms of the first hold phase
    two_ep = {"single-elastic": el, "single-viscous": vi, "double-10.4ms": dbl["10.4"]}
    row("Fig. 5 vs 3e-f", "larger valve oscillations at the start of the double impact (no disturbance) than in the "
        "disturbed single impacts, \"caused by the lack of additional elastic or viscous forces\"",
        "oscillation in the first 4 ms of holding [A_max/ms], one-period / two-period prediction: " + ", ".join(
            f"{n} {early(one[n]):.4f} / {early(two_ep[n]):.4f}" for n in two_ep) + "; the same single impact "
        f"without a disturbance (single-nominal) {early(one['single-nominal']):.4f} / "
        f"{early(single['nominal']):.4f}; by control period: the sensitivity section",
        early(one["double-10.4ms"]) > max(early(one["single-elastic"]), early(one["single-viscous"])))
    e68, e134 = dbl["6.8"], dbl["13.4"]
    m6 = (m_eq_stats(e68, 2.0, 6.8), m_eq_stats(e68, e68["rec"]["duration_s"] * 1e3 - 6.0,
                                                 e68["rec"]["duration_s"] * 1e3 - 2.0))
    m13 = (m_eq_stats(e134, 2.0, 13.4), m_eq_stats(e134, e134["rec"]["duration_s"] * 1e3 - 6.0,
                                                   e134["rec"]["duration_s"] * 1e3 - 2.0))
    signs = [bool(np.any(np.isinf(e["tr"]["equivalent_mass"])) or np.any(e["tr"]["equivalent_mass"] < 0))
             for e in (e68, e134)]
    row("Fig. 6", "M_eq = M_I during the first impact, through -/+ infinity at the second, then M_I + M_II",
        f"median M_eq first / last stage: 6.8 ms {m6[0]:.2f} / {m6[1]:.2f} kg, 13.4 ms {m13[0]:.2f} / {m13[1]:.2f};"
        f" infinite or negative values at the second impact: {signs}",
        all(abs(a - 4.0) < 0.2 and abs(b - 6.0) < 0.3 for a, b in (m6, m13)) and all(signs))
    hc = {lv: episode(f"double-10.4ms-contact-{lv}") for lv in ("high", "intermediate", "low")}
    r7 = {lv: e["rec"]["ratio"] for lv, e in hc.items()}
    row("Fig. 7", "high contact damping: about constant force; intermediate: slightly larger oscillations; low: a "
        "larger maximum", "EPPC / oracle: " + ", ".join(f"{lv} {r:.3f}" for lv, r in r7.items()) +
        " (issue 13's goals: <= 1.05, <= 1.15, larger)",
        r7["high"] <= 1.05 and r7["intermediate"] <= 1.15 and r7["low"] > r7["intermediate"])
    stages = ((10.4, 15.0), (15.0, 20.0), (20.0, 25.0), (25.0, 35.0))

    def course(e: dict[str, Any]) -> list[float]:
        return [oscillation(e, a, b) for a, b in stages]

    def fmt(c: list[float]) -> str:
        return " / ".join(f"{x:.2f}" for x in c)

    # Fig. 7a,c,e over the held part of the second stage in WINDOWS equal windows (rules: FIG7_RULES, the note).
    second_ms = pr["double-10.4ms-contact-high"].second_time * 1e3
    w7 = {lv: held_windows(one[f"double-10.4ms-contact-{lv}"], second_ms) for lv in FIG7_RULES}
    c7 = {lv: [o for _, _, o in w] for lv, w in w7.items()}
    by_parts = {n: {lv: rule(held_windows(one[f"double-10.4ms-contact-{lv}"], second_ms, n))
                    for lv, (_, rule) in FIG7_RULES.items()} for n in (3, 4, 5, 6)}
    row("Fig. 7a,c,e", "valve oscillations after the second impact: declining (high damping), similar throughout "
        "(intermediate), growing and staying large (low)", f"oscillation [A_max/ms] in {WINDOWS} equal windows from "
        "the end of the second closed build-up to the final approach, one-period prediction: " + "; ".join(
            f"{lv} ({w[0][0]:.1f}-{w[-1][1]:.1f} ms) {fmt(c7[lv])}: {FIG7_RULES[lv][0]} "
            f"{'yes' if FIG7_RULES[lv][1](w) else 'no'}" for lv, w in w7.items()) +
        " (two-period: " + ", ".join(f"{lv} {fmt([o for _, _, o in held_windows(e, second_ms)])}"
                                     for lv, e in hc.items()) + "); rules: the note",
        _partly([by_parts[WINDOWS][lv] for lv in FIG7_RULES], [f"{lv} not {FIG7_RULES[lv][0]}" for lv in FIG7_RULES]))
    row("Fig. 7", "the entire energy is dissipated and both objects stop at the stroke end",
        "bottomed out: " + ", ".join(f"{lv} {e['rec']['bottomed_out']}" for lv, e in hc.items()) +
        "; stroke used " + ", ".join(f"{e['rec']['max_displacement'] * 1e3:.1f}" for e in hc.values()) + " mm",
        not any(e["rec"]["bottomed_out"] for e in hc.values()))

    # Section 5.3, Figs. 8-11.
    dist = {s: episode(f"double-{s}") for s in ("elastic", "viscous")}
    spread8 = {s: (stage_spread(e, 0), stage_spread(e, 1)) for s, e in dist.items()}
    row("Fig. 8", "with the disturbances: constant force after each impact, the whole energy absorbed, the whole "
        "stroke used", "EPPC / oracle: " + ", ".join(
            f"{s} {e['rec']['ratio']:.3f} (force spread after the first / second build-up {spread8[s][0]:.3f} / "
            f"{spread8[s][1]:.3f}; stroke {e['rec']['max_displacement'] * 1e3:.1f} mm)" for s, e in dist.items()),
        all(e["rec"]["ratio"] < 1.03 and not e["rec"]["bottomed_out"] and max(spread8[s]) < 0.05
            for s, e in dist.items()))
    second = {n: oscillation(one[n], 10.4, 20.0) for n in ("double-10.4ms", "double-elastic", "double-viscous")}
    first8 = {n: early(one[n]) for n in second}
    row("Fig. 8a,c vs 5c", "smaller valve oscillations at the start of both impacts with the disturbances than "
        "without", "oscillation [A_max/ms], one-period prediction, first 4 ms of holding / 10.4-20 ms: " + ", ".join(
            f"{n} {first8[n]:.4f} / {second[n]:.3f}" for n in second) + "; two-period: none at either",
        max(first8["double-elastic"], first8["double-viscous"]) < first8["double-10.4ms"]
        and max(second["double-elastic"], second["double-viscous"]) < second["double-10.4ms"])
    md = {s: (m_eq_stats(e, 0.5, 1.5), m_eq_stats(e, 6.0, 9.0)) for s, e in dist.items()}
    row("Figs. 9, 11", "first impact: M_eq decreases with the elastic and increases with the viscous disturbance, "
        "as in Fig. 4", "median M_eq at 0.5-1.5 ms / 6-9 ms: " + ", ".join(
            f"{s} {a:.2f} / {b:.2f} kg" for s, (a, b) in md.items()),
        md["elastic"][0] > md["elastic"][1] and md["viscous"][0] < md["viscous"][1])
    low = {s: episode(f"double-{s}-contact-low") for s in ("elastic", "viscous")}
    low["none"] = hc["low"]
    c10 = {n: course(one[n]) for n in ("double-10.4ms-contact-low", "double-elastic-contact-low",
                                        "double-viscous-contact-low")}
    el10, vi10, no10 = c10["double-elastic-contact-low"], c10["double-viscous-contact-low"], c10[
        "double-10.4ms-contact-low"]
    row("Fig. 10a,c", "low contact damping with an elastic element: the valve's rapid changes after the second "
        "impact gradually decrease (stabilisation); with a viscous one they decrease, then rise at the end",
        "oscillation [A_max/ms] at 10.4-15 / 15-20 / 20-25 / 25 ms-end, one-period prediction: " + ", ".join(
            f"{ELEMENT[n]} {fmt(c)}" for n, c in c10.items()),
        sum(el10[2:]) < 0.5 * sum(no10[2:]) and vi10[3] > vi10[2] and sum(vi10[2:]) < sum(no10[2:]))
    r10 = {s: e["rec"]["ratio"] for s, e in low.items()}
    by_element = (("none", "double-10.4ms-contact-low"), ("elastic", "double-elastic-contact-low"),
                  ("viscous", "double-viscous-contact-low"))
    spread10 = {s: stage_spread(e, -1) for s, e in low.items()}
    row("Fig. 10b,d", "the elements stabilise the control: the force is kept about constant after both impacts (issue "
        "13: a peak ratio below the low-damping Fig. 7 preset's)", "EPPC / oracle: " + ", ".join(
            f"{ELEMENT[n]} {r10[s]:.3f} (peak {low[s]['rec']['peak_force']:.0f} N, oracle "
            f"{low[s]['rec']['oracle_peak']:.0f} N)" for s, n in by_element) + "; one-period prediction: " + ", ".join(
            f"{ELEMENT[n]} {one[n]['rec']['ratio']:.3f}" for n in c10) + "; force spread of the last held stage "
        "(as Fig. 8): " + ", ".join(f"{ELEMENT[n]} {spread10[s]:.3f}" for s, n in by_element),
        r10["elastic"] < r10["none"] and r10["viscous"] < r10["none"])

    # Sensitivity to the values the paper leaves open (paper_sensitivity.py).
    sens = sensitivity_measure()
    sens["one_period_double"] = one["double-10.4ms"]["rec"]["ratio"]
    sens["fig7"] = {"windows": w7, "by_parts": by_parts}
    eps = {"single": single, "profile": prof, "double": dbl, "hc": hc, "low": low, "one": one}
    return rows, sens, eps


def figures(eps: dict[str, dict[str, Any]], out: Path) -> list[str]:
    """Figs. 3c-f, 5, 7 and 10 as the project gives them (valve opening vs time, force vs displacement)."""
    out.mkdir(parents=True, exist_ok=True)
    names = []
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex="col")
    for j, s in enumerate(("elastic", "viscous")):
        for i, (key, what, fig_id) in enumerate((("profile", "optimal strategy, Eq. 53", "cd"),
                                                 ("single", "sub-optimal EPPC, Eq. 54", "ef"))):
            tr = eps[key][s]["tr"]
            axes[i, j].plot(tr["t"][1:] * 1e3, tr["valve_area"][1:] * 1e6, lw=0.6 if i == 0 else 0.9)
            axes[i, j].set(title=f"single-{s}: {what} (Fig. 3{fig_id[j]})", ylabel="A_v [mm^2]")
        axes[1, j].set(xlabel="time [ms]")
    names.append(_save(fig, out / "paper_fig3.png"))
    one_names = {"hc": "double-10.4ms-contact-{}", "low": "double-{}-contact-low"}
    for key, title, fname in (("double", "Fig. 5: collision at {} ms (perfectly inelastic)", "paper_fig5.png"),
                              ("hc", "Fig. 7: {} contact damping (Hunt-Crossley)", "paper_fig7.png"),
                              ("low", "Fig. 10: low contact damping, disturbance: {}", "paper_fig10.png")):
        group = eps[key]
        fig, axes = plt.subplots(len(group), 2, figsize=(10, 2.6 * len(group)), squeeze=False)
        for i, (name, e) in enumerate(group.items()):
            tr = e["tr"]
            if key in one_names:  # the paper's one-period prediction beside the default
                one_name = "double-10.4ms-contact-low" if name == "none" else one_names[key].format(name)
                t1 = eps["one"][one_name]["tr"]
                axes[i, 0].plot(t1["t"][1:] * 1e3, t1["valve_area"][1:] * 1e6, lw=0.5, color="tab:orange",
                                label="one-period prediction (paper)")
            axes[i, 0].plot(tr["t"][1:] * 1e3, tr["valve_area"][1:] * 1e6, lw=0.9, color="k",
                            label="EPPC (two-period, default)")
            axes[i, 1].plot(tr["displacement"] * 1e3, tr["force_abs"], lw=0.8, color="k")
            axes[i, 0].set(title=title.format(name), xlabel="time [ms]", ylabel="A_v [mm^2]")
            axes[i, 1].set(title=f"force vs displacement (peak / oracle {e['rec']['ratio']:.3f})",
                           xlabel="u_I [mm]", ylabel="F [N]")
        axes[0, 0].legend(fontsize=7, loc="upper right")
        names.append(_save(fig, out / fname))
    return names


def _save(fig: Any, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def write(rows: list[dict[str, str]], sens: dict[str, Any], figs: list[str], path: Path, fig_rel: str) -> None:
    n_yes = sum(r["agree"] == "yes" for r in rows)
    n_partly = sum(r["agree"].startswith("partly") for r in rows)
    lines = [
        "# The paper's section 5, checked (Tables 2-3, Figs. 3-11)",
        "",
        "Generated by `python docs/experiments/paper_check.py` (env `-v1`, EPPC at the 0.1 ms control period, ideal",
        "sensors and valve; the optimal strategy is `eppc-optimal-profile` on a 12.5 us valve period). Ratios are",
        "peak forces over the privileged oracle's on the same scenario. The contact values of the Fig. 7 and 10",
        "presets and how they were chosen: `docs/end_stop_and_contact.md`.",
        "",
        f"**{n_yes} of {len(rows)} statements agree, {n_partly} partly.** The others are explained below the table.",
        "",
        "| where | what the paper says | what the project gives | agreement |",
        "|---|---|---|---|",
    ]
    lines += [f"| {r['ref']} | {r['paper']} | {r['ours']} | {r['agree']} |" for r in rows]
    lines += [""] + sensitivity_markdown(sens)
    lines += ["", "## Where the project departs, and why", "",
              explanations(rows, sens),
              "", "## Figures", ""]
    lines += [f"![{f}]({fig_rel}/{f})" for f in figs]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def explanations(rows: list[dict[str, str]], sens: dict[str, Any]) -> str:
    """The notes below the table: what the rows that do not fully agree show, and why (numbers from this run)."""
    mech = {r["element"]: r for r in sens["mechanism"]}
    none, spring, damper = mech["none"], mech["spring 2000 N/m"], mech["damper 40 N s/m"]
    big_s, big_d = mech["spring 10000 N/m"], mech["damper 200 N s/m"]
    kc, alpha = HC_STIFFNESS_N_M15, 1.5  # the low preset's contact (``impact_gym.scenario``)
    low = impact_gym.PRESETS["double-10.4ms-contact-low"]
    mu = low.mass * low.second_mass / (low.mass + low.second_mass)
    both2, n2, _, _ = lowered(sens["contact"][2.0])
    bonded = list(sens["bonded"].values())
    early = sens["early"]
    at_dt = early[DT]
    double_more = [f"{dt * 1e3:g}" for dt, v in early.items()
                   if v["double-10.4ms"] > max(v["single-elastic"], v["single-viscous"])]
    verdict = {r["ref"]: r["agree"] for r in rows}
    return NOTES.format(
        h1=f"{sens['one_period_double']:.3f}", v7=verdict["Fig. 7a,c,e"], v5=verdict["Fig. 5 vs 3e-f"],
        v10=verdict["Fig. 10b,d"], n_early=len(early), early_max=max(at_dt.values()),
        elastic_more=sum(v["single-elastic"] > v["single-nominal"] for v in early.values()),
        viscous_less=sum(v["single-viscous"] < v["single-nominal"] for v in early.values()),
        double_v_less=sum(v["double-viscous"] < v["double-10.4ms"] for v in early.values()),
        double_e_less=sum(v["double-elastic"] < v["double-10.4ms"] for v in early.values()),
        double_ties=_ties(early), windows=WINDOWS, sim=SIMILAR, fig7=_fig7_measured(sens["fig7"]["windows"]),
        fig7_parts="; ".join(f"{n}: " + ", ".join(f"{lv} {'yes' if ok else 'no'}" for lv, ok in v.items())
                             for n, v in sens["fig7"]["by_parts"].items()),
        double_more=", ".join(double_more) + " ms" if double_more else "none of them",
        sep=none["separation"], rec=none["recontact"], rec_s=spring["recontact"], rec_d=damper["recontact"],
        fc_mean=none["fc_mean"], c_loc=alpha * none["fc_mean"],
        k_loc=f"{1.5 * kc ** (2 / 3) * none['fc_mean'] ** (1 / 3):.1e}".replace("e+0", "e"),
        fc=none["fc_std"], fc_s=spring["fc_std"], fc_d=damper["fc_std"], peak=none["peak"], peak_s=spring["peak"],
        peak_d=damper["peak"], orc=none["oracle"], orc_s=spring["oracle"], orc_d=damper["oracle"], both=both2,
        cells=n2, big_s_spread=big_s["spread"], spread=none["spread"], big_s_ratio=big_s["ratio"],
        big_d_ratio=big_d["ratio"], mu=mu, t_k=2e3 * math.pi * math.sqrt(mu / 2000.0), t_c=1e3 * mu / 40.0,
        gap=none["recontact"] - none["separation"], builds=none["builds"], bonded_n=len(bonded),
        bonded_s=sum(v["spring"] < v["none"] for v in bonded), bonded_d=sum(v["damper"] < v["none"] for v in bonded))


def _ties(early: dict[float, dict[str, float]]) -> str:
    """The control periods at which a disturbed double impact's start oscillates exactly as the undisturbed one's."""
    tie = {s: [f"{dt * 1e3:g}" for dt, v in early.items() if v[f"double-{s}"] == v["double-10.4ms"]]
           for s in ("viscous", "elastic")}
    said = [f"{s} at {', '.join(t)} ms" for s, t in tie.items() if t]
    return ("equal, a tie counted as neither: " + "; ".join(said)) if said else "no ties"


def _fig7_measured(windows: dict[str, list[tuple[float, float, float]]]) -> str:
    """Each Fig. 7 preset's rule, its verdict, where its largest window is and its largest / smallest window."""
    out = []
    for lv, w in windows.items():
        c = [o for _, _, o in w]
        k = int(np.argmax(c))
        spread = f"{max(c) / min(c):.2f}" if min(c) > 0.0 else "inf"
        out.append(f"{lv} {FIG7_RULES[lv][0]} {'yes' if FIG7_RULES[lv][1](w) else 'no'} (largest in window {k + 1} "
                   f"of {len(c)}, largest / smallest {spread})")
    said = ", ".join(out)
    hi, mid = ([o for _, _, o in windows[lv]] for lv in ("high", "intermediate"))
    if not _similar(windows["intermediate"]) and _declining(windows["high"]):
        said += (f"; the intermediate windows spread about as much as the high ones ({max(mid) / min(mid):.2f} against "
                 f"{max(hi) / min(hi):.2f}), so the contrast the paper draws between Fig. 7a and 7c is not seen")
    return said


NOTES = """\
- **The valve's oscillations (Figs. 5, 7, 8, 10) depend on the prediction horizon.** EPPC here predicts over two
  control periods by default (`baselines/eppc.py`: with the paper's one period the valve chatters at half the
  control frequency once object II rides on object I: {h1} of the oracle on `double-10.4ms`). That valve is
  nearly monotone wherever the force is held, so the paper's statements about oscillations are checked with the
  paper's one-period prediction (`horizon_steps=1`), with the default beside it. The oscillation of a window is per
  ms of the rows it has: the last stage of Figs. 7 and 10 ends at the final approach (about 30 ms), not at 35 ms.
- **Fig. 7a,c,e** ({v7}): checked with the one-period prediction over the held part of the second stage, from the
  end of the closed build-up that starts at the second impact (its valve is shut by design, Fig. 5, so it is left
  out) to the final approach, in {windows} equal windows. The rules read the paper's words: *declining* ("the
  gradually declining oscillations of valve opening last for the entire second stage"): the largest window in the
  first half, each later window below the one before it, the last above zero; *similar* ("oscillations of valve
  opening remain similar during the entire second stage"): every window above zero and within a factor {sim:g} of
  every other; *growing and staying large* ("increases during the first part of the second stage ... and remains
  large until its end"): the largest window after the first, every window from it to the end at least 1/{sim:g}
  of it. Measured: {fig7}. With 3 / 4 / 5 / 6 windows the rules give {fig7_parts}. The contact values are ours
  (the paper gives none), so the amplitudes between presets are the least comparable part.
- **Fig. 5 vs Fig. 3e-f** ({v5}): at the start of the first hold phase EPPC's valve rings for a few control periods
  at the switch from the closed build-up and is then monotone, on every case (at most {early_max:.4f} A_max per ms
  at 0.1 ms; none with the default prediction). The paper gives the cause, "the lack of additional elastic or
  viscous forces". Isolated on one impact (`single-nominal` against `single-elastic` and `single-viscous`, the last
  sensitivity table) the viscous force lowers the oscillation at {viscous_less} of the {n_early} control periods,
  as the paper says, but the elastic one raises it at {elastic_more} of {n_early}; the double impact's start
  oscillates more than both disturbed single impacts at {double_more}. The measure is the paper's: its one-period
  prediction and "the beginning of the process for maintaining constant pneumatic force" (the first 4 ms of
  holding); no control period tried gives the paper's order throughout. The first-hold half of row Fig. 8a,c vs
  5c rests on the same small numbers: on the double impact the viscous disturbance lowers the start's
  oscillation at {double_v_less} of the {n_early} control periods, the elastic one at {double_e_less} of {n_early}
  ({double_ties}).
- **Fig. 10 in the peak force** ({v10}): the paper's elements are section 5.1's disturbances, "the same values"
  (k = 2000 N/m, c = 40 N s/m), acting on object I along the stroke (`F_dist` of Eq. 7); the presets have exactly
  these. On the low-damping contact EPPC's peak is set by object II: it separates at {sep:.1f} ms and hits object
  I again at {rec:.1f} ms, while EPPC holds the force for object I alone (`M_eq` = M_I once object II has gone),
  so the pair's energy is absorbed in less stroke, and it then vibrates on the contact (F_c {fc_mean:.0f} N on
  average, std {fc:.0f} N). The elements act on object I with a stiffness three orders and a damping more than
  ten times below the contact's (about {k_loc} N/m and {c_loc:.0f} N s/m at that force), so separation,
  re-contact ({rec:.1f} / {rec_s:.1f} / {rec_d:.1f} ms for none / spring / damper), vibration (std {fc:.0f} /
  {fc_s:.0f} / {fc_d:.0f} N) and EPPC's peak ({peak:.0f} / {peak_s:.0f} / {peak_d:.0f} N) stay, while the oracle's
  peak falls ({orc:.0f} / {orc_s:.0f} / {orc_d:.0f} N; the damper gives 180 N at the touch that the gas need not
  build): the ratio rises. Attached between the objects instead (the paper puts them inside the absorber), the
  same elements would be too slow to matter: the spring's period 2 pi sqrt(mu / k) = {t_k:.0f} ms and the
  damper's time constant mu / c = {t_c:.0f} ms (mu = {mu:.2f} kg, the pair's reduced mass) are long against the
  {gap:.1f} ms that object II is away. Over the contact grid both elements lower the ratio in {both} of {cells}
  cells, by amounts of either sign that follow the re-contact's timing: no unilateral contact the paper leaves
  open gives its outcome robustly. Another value it leaves open mostly does: whether object II can separate. With the
  objects joined the spring lowers the ratio in {bonded_s} of {bonded_n} contacts and the damper in {bonded_d}
  (sensitivity section); the paper describes one held stage after the second impact (Figs. 7, 10), where our
  low-damping presets have a second closed build-up at the re-contact ({builds} in all). The presets stay: the
  paper's objects collide ("partially inelastic collision"), and a colliding pair separates when the contact
  unloads (the law here, Hunt-Crossley, cannot pull); joined objects are a coupling, a law beside the paper's,
  and since the issue compares with the Fig. 7 low preset, joining would re-choose Fig. 7's law too
  (`docs/end_stop_and_contact.md`). The paper's own word for Fig. 10a,c, a stabilised valve, is reproduced (row
  Fig. 10a,c). Beyond the paper's values, five times the spring lowers the last stage's force spread
  ({big_s_spread:.3f} against {spread:.3f}) but not the ratio ({big_s_ratio:.3f}); five times the damper gives
  900 N at the touch, more than the first stage needs, so every controller's peak is the damper's
  ({big_d_ratio:.3f})."""


def _jsonable(x: Any) -> Any:
    """``x`` with every dict key a string and every tuple a list (for ``docs/paper.json``)."""
    if isinstance(x, dict):
        return {(",".join(f"{k:g}" for k in key) if isinstance(key, tuple) else str(key)): _jsonable(v)
                for key, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/paper.md", help="the markdown file to write (default docs/paper.md)")
    ap.add_argument("--figures", default="docs/figures", help="directory of the figures (default docs/figures)")
    args = ap.parse_args()
    rows, sens, eps = measure()
    out, figdir = Path(args.out), Path(args.figures)
    figs = figures(eps, figdir)
    rel = Path("figures") if figdir.resolve() == (out.parent / "figures").resolve() else figdir.resolve()
    write(rows, sens, figs, out, str(rel))
    data = {"rows": rows, "sensitivity": _jsonable(sens)}
    out.with_suffix(".json").write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    for r in rows:
        print(f"{r['agree']:>8}  {r['ref']}: {r['ours']}")
    print(f"wrote {out}, {out.with_suffix('.json')} and {len(figs)} figures in {figdir}")


if __name__ == "__main__":
    main()
