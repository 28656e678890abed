"""``eppc-robust``: EPPC (paper section 4) on the state estimator, with the valve's lag, rate and faults.

Per decision:

1. *Estimation* (``baselines.estimation``): the raw observation goes through the estimator, which returns the
   state **at the moment the command will act**: displacement, velocity, deceleration, pressures and
   temperatures filtered through the nominal absorber model, bias-corrected and predicted past the sensor
   delay and the valve's identified dead time; the valve's actual opening, its identified lag, the leak area
   and a stuck or weakened valve.
2. *EPPC* (``eppc_model.eppc_step``, unchanged): identification (Eq. 36 on the estimated deceleration), target
   (Eq. 37), analytical prediction and the projected ``beta*`` (Eqs. 44-70) give the wanted mean effective
   orifice area over the coming step. With a weakened valve it plans with the valve's identified maximum
   opening (the stroke that is left with the valve that is left).
3. *Valve constraints* (Eqs. 69-72 with the valve's dynamics): the wanted area less the leak is the valve's
   wanted mean opening; from the current opening, through the identified first-order lag and the nominal rate
   limit, the mean openings reachable in one step are an interval, and the command is the target whose
   mean opening is the wanted one, or the interval's nearest end (``valve_observer.invert_valve``). The
   applied opening is monotone in ``beta``, so this is the projection of ``beta`` onto the valve-feasible
   interval. With an ideal valve (no lag, no rate) the command is EPPC's opening less the leak.

On ideal sensors the estimator's measurement noise is at its floor, so its estimate is the measurement and
``eppc-robust`` makes EPPC's decisions. ``memory`` holds EPPC's entries (on the estimated state) and
``"valve_fault"``; ``controller.estimate(index)`` gives sub-env ``index``'s last estimate by name (``EST_NAMES``).

Parameters: those of ``EPPC``, plus ``estimator`` (an ``EstimatorParams``; ``from_env`` reads the nominal values
documented by the env's realism profile, never its draws) and ``compensate_valve`` (False: EPPC's opening is
sent as it is, for the ablation).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from impact_gym.observation import OBS_FIELDS

from .eppc import EPPC
from .eppc_model import C_AMAX, eppc_step
from .estimated import EstimatedMixin
from .estimation.estimator import (  # noqa: I001 - the compiled decision reads these entries
    EST_A,
    EST_AMAX,
    EST_FAULT,
    EST_LEAK,
    EST_P1,
    EST_P2,
    EST_RATE,
    EST_T1,
    EST_T2,
    EST_TAU,
    EST_U,
    EST_V,
    EST_VALVE,
    estimate,
    record_command,
)
from .estimation.valve_observer import FAULT_NAMES, FAULT_REDUCED, invert_valve


@njit(cache=True)
def robust_decision(z: np.ndarray, a: tuple, c: np.ndarray, area_max: float, dt: float,
                    compensate: bool) -> tuple[float, float, float, float, float, int, int]:
    """One decision (module docstring, steps 1-3) in one compiled call; ``a`` is ``StateEstimator.arrays``.

    Returns ``(command [m^2], M_eq identified [kg], mu used [1/kg], F* [N], beta [N/s], EPPC phase, fault)``.
    """
    estimate(z, a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13], a[14],
             a[15], a[16], a[17], a[18], a[19], a[20], a[21], a[22], a[23])
    e = a[23]
    fault = int(e[EST_FAULT])
    c[C_AMAX] = e[EST_AMAX] if fault == FAULT_REDUCED else area_max
    area, m_raw, mu, f_star, beta, phase = eppc_step(e[EST_U], e[EST_V], e[EST_A], e[EST_P1], e[EST_P2], e[EST_T1],
                                                     e[EST_T2], e[EST_VALVE], c)
    wanted = max(area - e[EST_LEAK], 0.0)
    command = area
    if compensate:
        command, _ = invert_valve(wanted, e[EST_VALVE], e[EST_TAU], e[EST_RATE], area_max, dt)
    command = min(max(command, 0.0), area_max)
    record_command(a[0], a[5], command)
    return command, m_raw, mu, f_star, beta, phase, fault


class EPPCRobust(EstimatedMixin, EPPC):
    """EPPC on the state estimator with the valve's constraints (module docstring)."""

    name = "eppc-robust"

    def _warm_up(self) -> None:
        """Compile (or load from numba's cache) the whole decision now, on a throw-away estimator."""
        z = np.array([WARM_UP_FIRST_CONTACT[k] for k in OBS_FIELDS], dtype=np.float64)
        self._decide_si(z, {}, -1)
        z[8] = self.control_period_s
        self._decide_si(z, {}, -1)
        self._estimators.pop(-1, None)

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve command [m^2] for sub-env 0 from a decoded observation (``predict`` is the fast path)."""
        return self._decide_si(np.array([measurement[k] for k in OBS_FIELDS], dtype=np.float64), memory, 0)

    def _decide_si(self, z: np.ndarray, memory: dict[str, Any], index: int) -> float:
        """Valve command [m^2]: estimate, EPPC on the estimate, the valve's constraints (one compiled call)."""
        est = self._estimator_for(index)
        command, m_raw, mu, f_star, beta, phase, fault = robust_decision(
            z, est.arrays, self._c, self.valve_area_max_m2, self.control_period_s, self.compensate_valve)
        self._record(memory, m_raw, mu, f_star, phase)
        memory["beta"] = beta
        memory["valve_fault"] = FAULT_NAMES[fault]
        return command

    def areas(self, si: np.ndarray) -> np.ndarray:
        raise NotImplementedError("eppc-robust keeps a state per episode: call predict step by step")


#: The first contact's sample of the nominal impact (the warm-up compiles the estimator and the tracking branch).
WARM_UP_FIRST_CONTACT: dict[str, float] = {
    "displacement_m": 0.0,
    "velocity_m_s": 5.0,
    "acceleration_m_s2": 0.0,
    "pressure_top_pa": 300e3,
    "pressure_bottom_pa": 300e3,
    "temperature_top_k": 293.15,
    "temperature_bottom_k": 293.15,
    "valve_area_m2": 0.0,
    "time_s": 0.0,
}
