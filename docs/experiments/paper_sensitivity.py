"""The sensitivity of ``docs/paper.md``'s rows to the values the paper leaves open: the contact of Figs. 7 and 10
(Hunt-Crossley ``k_c``, ``alpha``, exponent), the elements' values of Fig. 10 (the paper gives them: section 5.1's
k = 2000 N/m and c = 40 N s/m, "the same values" in 5.3) and the control period. Run by ``paper_check.py``;
``markdown`` gives its section of ``docs/paper.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from paper_measures import (
    closed_stretches,
    contact_events,
    early_oscillation,
    episode,
    hc_double,
    stage_spread,
    tracked,
)

import impact_gym
from impact_gym.scenario import Scenario

#: The elements of Fig. 10 (section 5.1's values, on object I along the stroke: ``F_dist`` of Eq. 7).
ELEMENTS: tuple[tuple[str, dict[str, float]], ...] = (("none", {}), ("spring", {"stiffness": 2000.0}),
                                                      ("damper", {"damping": 40.0}))
#: The contact grid: Hunt-Crossley ``(exponent n, k_c [N/m^n])`` by ``alpha = c_c / k_c`` [s/m]; the presets are
#: n = 1.5, k_c = 1e8 and alpha 10 / 4 / 1.5; n = 1 at 1e6 N/m is the literal "stiffness term and mixed
#: stiffness-damping term" ``k delta + c delta d(delta)/dt`` at the linear default's stiffness.
CONTACTS = ((1.5, 1e7), (1.5, 3e7), (1.5, 1e8), (1.5, 3e8), (1.5, 1e9), (1.0, 1e6))
ALPHAS = (1.0, 1.5, 2.0, 3.0, 5.0)
#: The element values of the mechanism table: the paper's, then five times them (beyond the paper).
ELEMENT_VALUES = (("none", {}), ("spring 2000 N/m", {"stiffness": 2000.0}), ("spring 10000 N/m", {"stiffness": 1e4}),
                  ("damper 40 N s/m", {"damping": 40.0}), ("damper 200 N s/m", {"damping": 200.0}))
#: The joined objects (the linear contact with ``contact_bonded``, which pulls too): ``k_c`` [N/m] by damping ratio
#: ``c_c / (2 sqrt(k_c mu))`` with mu the pair's reduced mass; 0.43 / 0.17 / 0.065 are the bouncing suite's.
BONDED_KC = (1e6, 1e7)
BONDED_ZETA = (0.065, 0.1, 0.17, 0.3, 0.43)
PERIODS_S = (2.5e-5, 5e-5, 1e-4, 2e-4, 5e-4)
EARLY_CASES = ("single-nominal", "single-elastic", "single-viscous", "double-10.4ms", "double-elastic",
               "double-viscous")


def bounces(ep: dict[str, Any]) -> bool:
    """Object II separates from object I after the second impact and hits it again."""
    return len(contact_events(ep)) >= 3


def contact_grid(horizon_steps: float) -> dict[tuple[float, float, float], dict[str, Any]]:
    """EPPC / oracle for every contact of ``CONTACTS`` x ``ALPHAS`` and element, and whether object II bounces."""
    out = {}
    for n, kc in CONTACTS:
        for alpha in ALPHAS:
            eps = {el: episode(hc_double(alpha, kc, n, **kw), horizon_steps=horizon_steps) for el, kw in ELEMENTS}
            out[(n, kc, alpha)] = {**{el: e["rec"]["ratio"] for el, e in eps.items()}, "bounce": bounces(eps["none"])}
    return out


def bonded_grid() -> dict[tuple[float, float], dict[str, float]]:
    """EPPC / oracle with the objects joined once they touch, for every ``BONDED_KC`` x ``BONDED_ZETA`` and element."""
    base = impact_gym.PRESETS["double-10.4ms"]
    mu = base.mass * base.second_mass / (base.mass + base.second_mass)
    out = {}
    for kc in BONDED_KC:
        for zeta in BONDED_ZETA:
            sc = {**base.to_dict(), "contact_stiffness": kc, "contact_damping": 2.0 * zeta * math.sqrt(kc * mu),
                  "contact_bonded": True}
            out[(kc, zeta)] = {el: episode(Scenario.from_dict({**sc, **kw}))["rec"]["ratio"] for el, kw in ELEMENTS}
    return out


def mechanism() -> list[dict[str, Any]]:
    """At the presets' contact (alpha 1.5 s/m): object II's separation and re-contact, the contact force's spread
    after the re-contact, the force spread of the last held stage, EPPC's and the oracle's peaks, per element."""
    rows = []
    for label, kw in ELEMENT_VALUES:
        e = episode(hc_double(1.5, **kw))
        ev = contact_events(e)
        t, fc = e["tr"]["t"][1:] * 1e3, e["tr"]["force_contact"][1:]
        after = tracked(e) & (t >= (ev[2] if len(ev) >= 3 else np.inf) + 1.0)
        rows.append({"element": label, "separation": ev[1] if len(ev) >= 2 else np.nan,
                     "recontact": ev[2] if len(ev) >= 3 else np.nan,
                     "fc_mean": float(np.mean(fc[after])) if after.sum() > 1 else np.nan,
                     "fc_std": float(np.std(fc[after])) if after.sum() > 1 else np.nan,
                     "spread": stage_spread(e, -1), "builds": len(closed_stretches(e)),
                     "peak": e["rec"]["peak_force"], "oracle": e["rec"]["oracle_peak"], "ratio": e["rec"]["ratio"]})
    return rows


def measure() -> dict[str, Any]:
    """Every sensitivity study of ``docs/paper.md``."""
    return {
        "contact": {h: contact_grid(h) for h in (2.0, 1.0)},
        "bonded": bonded_grid(),
        "mechanism": mechanism(),
        "period": {dt: {s: episode(s, "eppc", dt)["rec"]["ratio"]
                        for s in ("single-elastic", "double-10.4ms", "double-10.4ms-contact-low")}
                   for dt in PERIODS_S[1:4]},
        "early": {dt: {s: early_oscillation(episode(s, "eppc", dt, horizon_steps=1.0)) for s in EARLY_CASES}
                  for dt in PERIODS_S},
    }


def lowered(grid: dict[tuple[float, float, float], dict[str, Any]]) -> tuple[int, int, int, int]:
    """``(both lower, cells, both lower among bouncing cells, bouncing cells)`` of a contact grid."""
    both = [v["spring"] < v["none"] and v["damper"] < v["none"] for v in grid.values()]
    bounce = [v["bounce"] for v in grid.values()]
    return sum(both), len(both), sum(b and c for b, c in zip(both, bounce, strict=True)), sum(bounce)


def _grid_table(grid: dict[tuple[float, float, float], dict[str, Any]]) -> list[str]:
    lines = ["| contact | " + " | ".join(f"alpha {a:g} s/m" for a in ALPHAS) + " |",
             "|---|" + "---:|" * len(ALPHAS)]
    for n, kc in CONTACTS:
        cells = []
        for a in ALPHAS:
            v = grid[(n, kc, a)]
            cells.append(f"{v['none']:.3f} ({v['spring'] - v['none']:+.3f} / {v['damper'] - v['none']:+.3f})"
                         + (" b" if v["bounce"] else ""))
        unit = "N/m^1.5" if n == 1.5 else "N/m"
        lines.append(f"| n = {n:g}, k_c = {kc:.0e} {unit} | ".replace("e+0", "e") + " | ".join(cells) + " |")
    return lines


def _num(x: float, digits: int) -> str:
    return "-" if np.isnan(x) else f"{x:.{digits}f}"


def _contact_section(sens: dict[str, Any]) -> list[str]:
    both2, n2, bb2, nb2 = lowered(sens["contact"][2.0])
    both1, n1, bb1, nb1 = lowered(sens["contact"][1.0])
    lines = ["**The contact of Figs. 7 and 10** (the paper gives neither its law's values nor says whether Fig. "
             "10's \"relatively small\" contact damping is Fig. 7e's): EPPC / oracle on Table 3's pair at 10.4 ms "
             "without an element, and in brackets the change made by the spring (2000 N/m) / the damper (40 N s/m) "
             "of Fig. 10 at the same contact; `b`: object II separates after the second impact and hits object I "
             "again. The presets are n = 1.5, k_c = 1e8 N/m^1.5, alpha 10 / 4 / 1.5 s/m (high / intermediate / "
             "low).", ""]
    lines += _grid_table(sens["contact"][2.0])
    lines += ["", f"Both elements lower the ratio in {both2} of {n2} cells ({bb2} of the {nb2} with a bounce); with "
              f"the paper's one-period prediction in {both1} of {n1} ({bb1} of {nb1}). Without a bounce the spring "
              "changes the ratio by a few 0.001 and the damper mostly raises it (its force must be identified "
              "through `M_eq`, Eq. 73, as on `single-viscous`: 1.014 against the nominal 1.000); with a bounce both "
              "change it by up to tens of percent, of either sign, with the re-contact's timing.", ""]
    return lines


def _bonded_section(sens: dict[str, Any]) -> list[str]:
    lines = ["**Objects joined** (the paper does not say whether its objects could separate; `contact_bonded`: the "
             "linear spring-damper, pulling too), EPPC / oracle on Table 3's pair at 10.4 ms, in brackets the "
             "change by the spring / the damper:", "",
             "| k_c | " + " | ".join(f"damping ratio {z:g}" for z in BONDED_ZETA) + " |",
             "|---|" + "---:|" * len(BONDED_ZETA)]
    for kc in BONDED_KC:
        cells = [sens["bonded"][(kc, z)] for z in BONDED_ZETA]
        lines.append(f"| {kc:.0e} N/m | ".replace("e+0", "e") + " | ".join(
            f"{v['none']:.3f} ({v['spring'] - v['none']:+.3f} / {v['damper'] - v['none']:+.3f})" for v in cells)
            + " |")
    bonded = sens["bonded"].values()
    lines += ["", f"Joined, the spring lowers the ratio in {sum(v['spring'] < v['none'] for v in bonded)} of "
              f"{len(bonded)} cells and the damper in {sum(v['damper'] < v['none'] for v in bonded)}.", ""]
    return lines


def _mechanism_section(sens: dict[str, Any]) -> list[str]:
    lines = ["**What the elements do at the presets' contact** (alpha 1.5 s/m): object II's separation and "
             "re-contact, the contact force's standard deviation from 1 ms after the re-contact to the final "
             "approach, the force spread of the last held stage (std / mean; `-`: no stage held after the last "
             "build-up), the closed build-ups, the peaks. The first three rows' element values are the paper's "
             "(section 5.1, \"the same values\" in 5.3); the five-fold ones are beyond the paper.", "",
             "| element | separation [ms] | re-contact [ms] | F_c std after [N] | last-stage spread | build-ups | "
             "EPPC peak [N] | oracle peak [N] | EPPC / oracle |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['element']} | {r['separation']:.1f} | {r['recontact']:.1f} | {r['fc_std']:.0f} | "
              f"{_num(r['spread'], 3)} | {r['builds']} | {r['peak']:.0f} | {r['oracle']:.0f} | {r['ratio']:.3f} |"
              for r in sens["mechanism"]]
    return lines + [""]


def _period_sections(sens: dict[str, Any]) -> list[str]:
    lines = ["**The control period** (the paper gives none; ours is 0.1 ms), EPPC / oracle:", "",
             "| control period [ms] | single-elastic | double-10.4ms | double-10.4ms-contact-low |",
             "|---:|---:|---:|---:|"]
    lines += [f"| {dt * 1e3:g} | " + " | ".join(f"{r:.3f}" for r in v.values()) + " |"
              for dt, v in sens["period"].items()]
    lines += ["", "**The valve's oscillation at the start of the first hold phase** (Figs. 5 vs 3e-f and 8a,c vs 5c) "
              "by control period, the paper's one-period prediction, first 4 ms of holding [A_max/ms]; "
              "`single-nominal` against `single-elastic` and `single-viscous`, and `double-10.4ms` against "
              "`double-elastic` and `double-viscous`, isolate the paper's cause, the disturbance:", "",
              "| control period [ms] | " + " | ".join(EARLY_CASES) + " |", "|---:|" + "---:|" * len(EARLY_CASES)]
    lines += [f"| {dt * 1e3:g} | " + " | ".join(f"{v[s]:.4f}" for s in EARLY_CASES) + " |"
              for dt, v in sens["early"].items()]
    return lines


def markdown(sens: dict[str, Any]) -> list[str]:
    """The sensitivity section of ``docs/paper.md``."""
    return (["## Sensitivity to the values the paper leaves open", ""] + _contact_section(sens)
            + _bonded_section(sens) + _mechanism_section(sens) + _period_sections(sens))
