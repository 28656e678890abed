"""Tuning the fixed orifice of ``"passive-tuned"``: harness episodes of ``Passive`` searched for the best opening.

``tuned_passive_area()`` is the fixed opening that minimises the peak total force of the nominal paper case
(5 kg at 5 m/s, ``PRESETS["single-nominal"]``) *without bottoming out*: a bounded scalar search
(``scipy.optimize.minimize_scalar``, method ``"bounded"``, Brent's method on ``TUNING_BOUNDS_M2``) of

    J(A) = peak_force(A)                         if the object stops within the stroke (below),
    J(A) = BOTTOM_OUT_COST_N + 1e3 * A[mm^2]     otherwise (growing with A, so the search turns back),

each evaluation one closed-loop episode of ``Passive`` at that opening (``episode.run_episode``,
one
env for the whole search); the result is the best *feasible*
opening evaluated. "Stops within the stroke" means the object comes to rest (``v <= 0``) before the end stop's
face ``d - end_margin``, or the kinetic energy left when the episode ends (at the stroke end or at the time limit)
is at most ``STOPPED_ENERGY_FRACTION`` (1e-4) of the impact energy, i.e. its velocity has fallen below 1 % of
the impact velocity. The second case is the usual one: with a fixed orifice the object seldom comes exactly
to rest, because once the chamber pressures have equalised through the orifice the rodless piston feels no
force (the total gas volume is constant) and creeps on with what is left; whether the creep reaches the
stroke end before the time limit must not decide the tuning. Since env -v1 the end stop is physics (its force is
in ``peak_force``), so an orifice that reaches the stop with energy to spare also pays for it in the peak.

Over the feasible range ``peak_force(A)`` decreases with ``A`` (a small orifice acts like a closed valve: an
early pressure peak, 2642 N when closed), so the optimum is the largest opening that still stops the object
in the stroke: about 7.2-7.3 mm^2 and 1740-1750 N, as facts.md (about 7.3 mm^2, 1740-1770 N, 2.15 times the
realisable optimum). The result is cached per (absorber, control period, scenario). ``"passive-tuned"`` is
``Passive`` at that opening.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from typing import Any

from impact_gym.physics.params import AbsorberParams
from impact_gym.scenario import Scenario, resolve_scenario

from .episode import STOPPED_ENERGY_FRACTION, make_env, run_episode
from .passive import Passive, PassiveTuned

BOTTOM_OUT_COST_N = 1e5
TUNING_BOUNDS_M2 = (1e-6, 15e-6)


@functools.lru_cache(maxsize=32)
def _tuned(absorber_json: str, control_period_s: float | None, scenario_json: str, xatol_m2: float) -> tuple:
    from scipy.optimize import minimize_scalar


    absorber = AbsorberParams(**json.loads(absorber_json))
    scenario = Scenario.from_dict(json.loads(scenario_json))

    feasible: dict[float, float] = {}
    end_m = absorber.stroke_m - absorber.end_margin_m
    env = make_env(control_period_s, absorber=absorber)

    def cost(area_m2: float) -> float:
        rec = run_episode(env, Passive.from_env(env, area_m2=float(area_m2)), scenario).record
        at_end = rec["max_displacement"] >= end_m
        # At rest before the stroke end (the env ends the episode when v <= 0; with a long control period the
        # object may already rebound by the end of that step), or creeping on with almost nothing left.
        stopped = (rec["terminated"] and not at_end) or (
            rec["residual_energy"] <= STOPPED_ENERGY_FRACTION * rec["impact_energy"]
        )
        if not stopped:
            return BOTTOM_OUT_COST_N + 1e3 * area_m2 * 1e6
        feasible[area_m2] = float(rec["peak_force"])
        return feasible[area_m2]

    lo, hi = TUNING_BOUNDS_M2
    hi = min(hi, absorber.valve_area_max_m2)
    try:
        res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": xatol_m2})
    finally:
        env.close()
    if not feasible:
        raise RuntimeError(f"passive tuning: no fixed opening in [{lo:g}, {hi:g}] m^2 stops the object in the stroke")
    area = float(min(feasible, key=feasible.__getitem__))
    return area, feasible[area], int(res.nfev)


def tuned_passive_area(
    absorber: AbsorberParams | None = None,
    control_period_s: float | None = None,
    scenario: Scenario | dict[str, Any] | str = "single-nominal",
    xatol_m2: float = 1e-9,
) -> float:
    """The fixed opening [m^2] with the lowest peak force on ``scenario`` without bottoming out (cached)."""
    return tuned_passive_result(absorber, control_period_s, scenario, xatol_m2)[0]


def tuned_passive_result(
    absorber: AbsorberParams | None = None,
    control_period_s: float | None = None,
    scenario: Scenario | dict[str, Any] | str = "single-nominal",
    xatol_m2: float = 1e-9,
) -> tuple[float, float, int]:
    """``(area [m^2], peak force [N], episodes run)`` of the passive tuning (module docstring; cached)."""
    absorber = absorber if absorber is not None else AbsorberParams()
    sc = resolve_scenario(scenario)
    return _tuned(
        json.dumps(dataclasses.asdict(absorber), sort_keys=True),
        None if control_period_s is None else float(control_period_s),
        json.dumps(sc.to_dict(), sort_keys=True),
        float(xatol_m2),
    )


def tuned_passive(env: Any, **kwargs: Any) -> PassiveTuned:
    """The ``"passive-tuned"`` controller for ``env``: ``Passive`` at ``tuned_passive_area()`` for the env's
    absorber and control period (at most the env's largest opening)."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    area = tuned_passive_area(base.absorber, base.control_period_s)
    return PassiveTuned.from_env(env, area_m2=min(area, base.valve_area_max), **kwargs)
