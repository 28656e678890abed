"""Passive absorbers: a fixed valve opening for the whole impact.

``Passive`` (``"passive"``) holds one opening ``area_m2`` from the first contact to the end (7.3 mm^2 by
default, the best fixed orifice of the nominal case in ``shared/reference/facts.md``). It is the
non-adaptive reference of the paper's introduction: with a fixed orifice the force is set by the flow law
(Saint-Venant-Wantzel, ``impact_gym.physics.flow``) and the piston velocity, so it cannot be flat, and an
orifice tuned for one mass is too small or too large for another.

``tuned_passive_area()`` is the fixed opening that minimises the peak total force of the nominal paper case
(5 kg at 5 m/s, ``PRESETS["single-nominal"]``) *without bottoming out*: a bounded scalar search
(``scipy.optimize.minimize_scalar``, method ``"bounded"``, Brent's method on ``TUNING_BOUNDS_M2``) of

    J(A) = peak_force(A)                         if the object stops within the stroke (below),
    J(A) = BOTTOM_OUT_COST_N + 1e3 * A[mm^2]     otherwise (growing with A, so the search turns back),

each evaluation one closed-loop episode of ``Passive`` at that opening (``impact_gym.baselines.episode.run_episode``,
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

import functools
import json
import math
from typing import Any

from impact_gym.physics.params import AbsorberParams
from impact_gym.scenario import Scenario, resolve_scenario

from .base import Controller

DEFAULT_PASSIVE_AREA_M2 = 7.3e-6
BOTTOM_OUT_COST_N = 1e5
TUNING_BOUNDS_M2 = (1e-6, 15e-6)
#: The object counts as stopped when its kinetic energy is at most this fraction of the impact energy.
STOPPED_ENERGY_FRACTION = 1e-4


class Passive(Controller):
    """Fixed opening ``area_m2`` [m^2] throughout; it must be in ``[0, A_max]`` (a ``ValueError`` otherwise)."""

    name = "passive"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        area_m2: float = DEFAULT_PASSIVE_AREA_M2,
    ) -> None:
        super().__init__(valve_area_max_m2, control_period_s, absorber)
        if not (isinstance(area_m2, (int, float)) and math.isfinite(area_m2) and area_m2 >= 0.0):
            raise ValueError(f"area_m2 must be a finite number >= 0 m^2, got {area_m2!r}")
        if area_m2 > valve_area_max_m2:
            raise ValueError(
                f"area_m2 = {area_m2:g} m^2 is above the valve's largest opening {valve_area_max_m2:g} m^2"
            )
        self.area_m2 = float(area_m2)

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """The fixed opening [m^2], whatever the measurement."""
        return self.area_m2


@functools.lru_cache(maxsize=32)
def _tuned(absorber_json: str, control_period_s: float | None, scenario_json: str, xatol_m2: float) -> tuple:
    from scipy.optimize import minimize_scalar

    from .episode import make_env, run_episode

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
    import dataclasses

    absorber = absorber if absorber is not None else AbsorberParams()
    sc = resolve_scenario(scenario)
    return _tuned(
        json.dumps(dataclasses.asdict(absorber), sort_keys=True),
        None if control_period_s is None else float(control_period_s),
        json.dumps(sc.to_dict(), sort_keys=True),
        float(xatol_m2),
    )


class PassiveTuned(Passive):
    """``Passive`` at ``tuned_passive_area()`` for the env's absorber and control period."""

    name = "passive-tuned"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
    ) -> None:
        area = tuned_passive_area(absorber, control_period_s)
        super().__init__(valve_area_max_m2, control_period_s, absorber, area_m2=min(area, valve_area_max_m2))
