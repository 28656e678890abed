"""The measures of ``paper_check.py`` and ``paper_sensitivity.py``: one episode with its peak ratio, and what is read
off its trace (valve jumps and oscillations, closed stretches, held-stage force spread, ``M_eq``, contact events).

Every episode is EPPC (``eppc``) unless told otherwise, on ideal sensors and the ideal valve, env ``-v1``, at the
project's 0.1 ms control period; its ratio is the peak force over the privileged oracle's on the same scenario.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import impact_gym
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.episode import make_env, run_episode
from impact_gym.baselines.oracle_reference import oracle_peak_force
from impact_gym.scenario import HC_STIFFNESS_N_M15, Scenario

DT = 1e-4  # the project's control period [s] (the paper gives none: facts.md)
PROFILE_DT = DT / 8  # the valve period of eppc-optimal-profile [s]
JUMP = 0.05  # a valve "jump": a change of more than 5 % of A_max between consecutive valve periods


def episode(scenario: str | Scenario, controller: str = "eppc", dt: float = DT, **kwargs: Any) -> dict[str, Any]:
    """One episode: the harness's record and trace, plus the peak ratio against the oracle."""
    env = make_env(dt)
    try:
        res = run_episode(env, make_controller(controller, env, **kwargs), scenario, controller_name=controller)
    finally:
        env.close()
    rec, tr = res.record, res.trace
    rec["oracle_peak"] = oracle_peak_force(scenario, dt)
    rec["ratio"] = rec["peak_force"] / rec["oracle_peak"]
    rec["amax"] = impact_gym.AbsorberParams().valve_area_max_m2
    return {"rec": rec, "tr": tr}


def tracked(ep: dict[str, Any]) -> np.ndarray:
    """Rows before the final approach (1 mm before the stop face): where the force is tracked."""
    stop = impact_gym.AbsorberParams().stop_position_m
    return ep["tr"]["displacement"][1:] < stop - 1e-3


def jumps(ep: dict[str, Any], rows: np.ndarray | None = None) -> np.ndarray:
    """Times [ms] of the valve jumps (``JUMP``) within ``rows`` (default: the tracked rows)."""
    area, t = ep["tr"]["valve_area"], ep["tr"]["t"]
    d = np.abs(np.diff(area[1:]))  # row 0 is the closed start, not an applied opening
    sel = (tracked(ep)[1:] if rows is None else rows[1:]) & (d > JUMP * ep["rec"]["amax"])
    return t[2:][sel] * 1e3


def oscillation(ep: dict[str, Any], t0_ms: float, t1_ms: float) -> float:
    """The oscillating part of the opening between ``t0_ms`` and ``t1_ms`` (tracked rows): its total variation less
    its net change, per ms of the rows it has, in units of A_max (0: monotone).

    Per ms of the rows it has, not of the window: a window running past the final approach (the last stage of
    Figs. 7 and 10 ends there, at about 30 ms) would otherwise count its missing rows as a still valve.
    """
    t, area = ep["tr"]["t"][1:] * 1e3, ep["tr"]["valve_area"][1:]
    a = area[(t >= t0_ms) & (t < t1_ms) & tracked(ep)]
    if a.size < 2:
        return 0.0
    span_ms = a.size * ep["rec"]["control_period_s"] * 1e3
    return float((np.abs(np.diff(a)).sum() - abs(a[-1] - a[0])) / ep["rec"]["amax"] / span_ms)


def held_windows(ep: dict[str, Any], second_ms: float, parts: int = 4) -> list[tuple[float, float, float]]:
    """``(start, end, oscillation)`` [ms, ms, A_max/ms] of ``parts`` equal windows over the held part of the second
    stage: from the end of the closed build-up that starts within 1 ms of the second impact at ``second_ms`` (as row
    Fig. 5 finds it; the second impact's time when there is none) to the final approach. The closed build-up is
    left out: its valve is shut by design (Fig. 5), not still."""
    start = next((b for a, b in closed_stretches(ep) if second_ms <= a <= second_ms + 1.0), second_ms)
    t = ep["tr"]["t"][1:] * 1e3
    end = float(t[tracked(ep)][-1]) + ep["rec"]["control_period_s"] * 1e3  # past the last tracked row
    edges = np.linspace(start, end, parts + 1)
    return [(float(a), float(b), oscillation(ep, a, b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def early_oscillation(ep: dict[str, Any], window_ms: float = 4.0) -> float:
    """``oscillation`` over the first ``window_ms`` of the first hold phase (Figs. 5 vs 3e-f, 8 vs 5c)."""
    hs = ep["rec"]["hold_start_s"] * 1e3
    return oscillation(ep, hs, hs + window_ms)


def closed_stretches(ep: dict[str, Any]) -> list[tuple[float, float]]:
    """``(start, end)`` [ms] of every run of closed-valve steps (opening below 1 % of A_max) while moving in."""
    t, area, v = ep["tr"]["t"] * 1e3, ep["tr"]["valve_area"], ep["tr"]["velocity"]
    closed = (area[1:] < 0.01 * ep["rec"]["amax"]) & (v[:-1] > 0.0)
    out, start = [], None
    for k, c in enumerate(closed):
        if c and start is None:
            start = t[k]
        if not c and start is not None:
            out.append((start, t[k]))
            start = None
    if start is not None:
        out.append((start, t[len(closed)]))
    return out


def m_eq_stats(ep: dict[str, Any], t0_ms: float, t1_ms: float) -> float:
    """Median identified ``M_eq`` [kg] between ``t0_ms`` and ``t1_ms`` (finite values)."""
    t, m = ep["tr"]["t"] * 1e3, ep["tr"]["equivalent_mass"]
    sel = (t >= t0_ms) & (t < t1_ms) & np.isfinite(m)
    return float(np.median(m[sel])) if sel.any() else math.nan


def hold_force(ep: dict[str, Any], t0_ms: float) -> float:
    """Median total force [N] from ``t0_ms`` to the final approach: the force level of the last stage."""
    t, f = ep["tr"]["t"][1:] * 1e3, ep["tr"]["force_abs"][1:]
    sel = (t >= t0_ms) & tracked(ep)
    return float(np.median(f[sel]))


def stage_spread(ep: dict[str, Any], k: int) -> float:
    """std / mean of the total force over the ``k``-th held stage: from the end of the ``k``-th closed build-up to
    the next one (or to the final approach), skipping the first 0.5 ms after the build-up (``k = -1``: the last)."""
    t, f = ep["tr"]["t"][1:] * 1e3, ep["tr"]["force_abs"][1:]
    cs = closed_stretches(ep)
    if k < 0:
        k += len(cs)
    start = cs[k][1] + 0.5
    end = cs[k + 1][0] if k + 1 < len(cs) else math.inf
    seg = f[(t >= start) & (t < end) & tracked(ep)]
    return float(np.std(seg) / np.mean(seg)) if seg.size > 1 else math.nan


def contact_events(ep: dict[str, Any]) -> list[float]:
    """Times [ms] at which object II's contact force switches on or off (arrival, separation, re-contact, ...)."""
    t, fc = ep["tr"]["t"] * 1e3, ep["tr"]["force_contact"]
    on = (fc > 0.0).astype(int)
    return [float(x) for x in t[np.flatnonzero(np.diff(on)) + 1]]


def hc_double(alpha_s_m: float, stiffness_n_mn: float = HC_STIFFNESS_N_M15, exponent: float = 1.5,
              **kw: float) -> Scenario:
    """Table 3's pair at 10.4 ms with the Hunt-Crossley contact ``k_c`` (``stiffness_n_mn`` [N/m^n]), exponent ``n``
    and ``alpha = c_c / k_c`` [s/m]; ``kw`` adds the element (``stiffness`` [N/m] or ``damping`` [N s/m])."""
    base = impact_gym.PRESETS["double-10.4ms-contact-low"].to_dict()
    base.update(contact_stiffness=stiffness_n_mn, contact_damping=alpha_s_m * stiffness_n_mn,
                contact_exponent=exponent, **kw)
    return Scenario.from_dict(base)
