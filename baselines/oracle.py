"""The privileged oracle: the realisable optimum of the force-tracking problem (paper Eqs. 27-31).

The oracle is the one controller that reads the simulator's hidden state (``env.unwrapped.simulator``: true
masses, disturbance and contact forces, object II) and predicts with the true model, so its peak force is the
lowest peak a controller can reach by *tracking* the actually optimal force online. It is the reference of the
harness's ``peak_force_ratio`` (1.0 = the realisable optimum, ``shared/reference/facts.md``).

Target force (Eq. 29 with the second object's momentum): the constant total absorber force that stops the
impacting objects exactly at the end stop's face ``d`` (``AbsorberParams.stop_position_m``, 92 mm),

    F_target = M v_c^2 / (2 (d - u_I)) + F_ext,

with ``M = M_I`` and ``v_c = v_I`` before object II arrives, and ``M = M_I + M_II``,
``v_c = (M_I v_I + M_II v_II) / (M_I + M_II)`` (the centre-of-mass velocity) once it has arrived. When the
objects move together (the perfectly inelastic contact of paper Fig. 5) ``v_c = v_I`` and the contact force is
``F_c = M_II v^2 / (2 (d - u))``, so ``F_target`` is exactly Eq. (29); during the collision transient and for
bouncing (non-perfectly inelastic, Fig. 7) contacts it follows the momentum of the pair, which only the
absorber and external forces change, instead of the spikes of ``F_c``: a bounced object II will hit again, and
the oracle, which knows its state, brakes for it. It is the reference of every ratio: a lower bound for single
impacts; it does not anticipate object II before that arrives, so on a double impact a controller can come in
just under it. ``d - u_I`` is floored as in the env's Eq. (29) (``forces.remaining_stroke``) and a
receding object has no energy to absorb (``v_c <= 0`` gives ``F_ext``).

``oracle-reactive`` (``Oracle(..., count_separated=False)``) counts object II only while it touches object I
(``count_separated=True``, the oracle: also while a bounce has separated them, since it will hit again): after a
bounce it tracks Eq. (29) for object I alone and, like every controller that sees only object I, reacts to the
next impact. Identical to the oracle where the objects move together (bonded objects always do, once object II
has arrived); on the bouncing presets its peak is 1.4-2.9x the oracle's, and EPPC's lies on either side of it
(0.89-1.33x).

Rule, at each control step ``[t_i, t_i + dt]`` (``oracle_area``):

1. *Stopped*: object I at rest or receding (``v_I <= 0``) with no object II still to come: full opening
   (static equilibrium, the end of paper Fig. 2); also once object I is on the end stop (``u_I >= d``) with
   no object II still to come: the stop takes the rest, the paper's final full opening.
2. *Prediction with the true model*: ``g(A) = F_abs(t_i + dt; A) - F_target(t_i + dt; A)`` from
   ``kernel.step_one`` on copies of the simulator's state and parameter rows for a constant opening ``A``
   (``F_abs = F_p + F_dist + F_stop``, Eq. 28 with the end stop). ``g`` decreases with ``A``: a wider valve
   lowers the pressure difference
   (``F_abs``) and leaves more velocity (a higher ``F_target``).
3. *Build* (closed valve, the paper's initial phase): ``g(0) <= 0``, the closed valve cannot even reach the
   target by the end of the step: the valve stays closed. This is also the re-closing at a second impact,
   which raises ``F_target`` above the force (paper section 5.2).
4. *Hold*: otherwise the opening with ``g(A) = 0`` (bisection on ``[0, A_max]`` to ``area_tolerance_m2``),
   so the total force meets the target at the end of the step and then stays on it; ``A_max`` if even the
   full opening leaves ``g(A_max) > 0`` (the scenario is beyond the valve: it would show as
   ``memory["saturated"]``).

For the nominal case (5 kg at 5 m/s) this gives 840.4 N over the 92 mm to the end stop (809-810 N of
``facts.md`` over the whole 94 mm; switch at about 41.9 mm, stop at the stop's face). The oracle does not
count_separated a second impact (it is not clairvoyant):
its peak on a double impact is the one of re-closing and holding the joint force, like EPPC's target path.

``memory`` holds ``target_force`` [N] (``F_target`` now), ``phase`` (``"build"``, ``"hold"``, ``"open"``),
``saturated`` (the hold needed more than ``A_max``) and ``equivalent_mass`` (the true mass ``M`` of the
target, for the harness's M_eq trace).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# The njit(cache=True) functions of this module are cached under its import name, impact_gym.baselines.
from numba import njit

from impact_gym.physics.forces import remaining_stroke, stop_face
from impact_gym.physics.kernel import N_OUT, O_FORCE_ABS, step_one
from impact_gym.physics.params import (
    N_STATE,
    P_BONDED,
    P_F_EXT,
    P_MASS1,
    P_MASS2,
    P_T_CONTACT,
    S_SECOND_ACTIVE,
    S_TIME,
    S_U1,
    S_U2,
    S_V1,
    S_V2,
)
from impact_gym.valve import FAULT_NONE, valve_advance

from .base import Controller

PH_BUILD, PH_HOLD, PH_OPEN = 0, 1, 2
PHASES = ("build", "hold", "open")
DEFAULT_AREA_TOLERANCE_M2 = 1e-12  # 1e-6 mm^2: far below the float32 action resolution (~2e-12 m^2)


@njit(cache=True)
def target_force(state: np.ndarray, prm: np.ndarray, count_separated: bool = True) -> tuple[float, float]:
    """``(F_target [N], M [kg])``: the constant total force that stops the objects at the stroke end (module doc).

    Object II counts once it has arrived, also while separated from object I; without ``count_separated`` only
    while it touches object I (``u2 >= u1``),
    or, bonded (``P_BONDED``), always once arrived: joined objects move together even with the spring stretched.
    """
    m1 = prm[P_MASS1]
    v1 = state[S_V1]
    arrived = state[S_SECOND_ACTIVE] > 0.5 and prm[P_MASS2] > 0.0
    if arrived and (count_separated or prm[P_BONDED] > 0.5 or state[S_U2] >= state[S_U1]):
        m = m1 + prm[P_MASS2]
        vc = (m1 * v1 + prm[P_MASS2] * state[S_V2]) / m
    else:
        m = m1
        vc = v1
    vc = max(vc, 0.0)
    remaining = remaining_stroke(state[S_U1], prm)
    return m * vc * vc / (2.0 * remaining) + prm[P_F_EXT], m


# The valve the planner predicts with (``planned_area``): ``V_*`` entries of a float64 vector, the parameters of
# ``impact_gym.valve.valve_advance``. ``IDEAL_VALVE`` is the paper's valve (the opening is the command).
V_TAU, V_RATE, V_AREA_MIN, V_FAULT_KIND, V_FAULT_TIME, V_FAULT_FRAC = range(6)
IDEAL_VALVE = np.array([0.0, 0.0, 0.0, float(FAULT_NONE), math.inf, 1.0])
NO_PENDING = np.zeros(0)


@njit(cache=True)
def _valve_mean(x: float, command: float, time_s: float, dt: float, area_max: float,
                valve: np.ndarray) -> tuple[float, float]:
    """``(opening at the end, mean opening)`` [m^2] of the predicted valve over one step (``valve_advance``)."""
    return valve_advance(x, command, time_s, dt, area_max, valve[V_TAU], valve[V_RATE], valve[V_AREA_MIN],
                         int(valve[V_FAULT_KIND]), valve[V_FAULT_TIME], valve[V_FAULT_FRAC])


@njit(cache=True)
def _gap(command_m2: float, base: np.ndarray, opening_m2: float, prm: np.ndarray, dt: float, area_max_m2: float,
         valve: np.ndarray, work: np.ndarray, out: np.ndarray, count_separated: bool, horizon: int) -> float:
    """Predicted ``F_abs - F_target`` after ``horizon`` steps of a command acting on the valve from now (on a copy
    of ``base``)."""
    work[:] = base
    x = opening_m2
    for _ in range(horizon):
        x, mean = _valve_mean(x, command_m2, work[S_TIME], dt, area_max_m2, valve)
        step_one(work, prm, mean, dt, out)
    f_target, _ = target_force(work, prm, count_separated)
    return out[O_FORCE_ABS] - f_target


@njit(cache=True)
def planned_area(
    state: np.ndarray, prm: np.ndarray, dt: float, area_max_m2: float, tol_m2: float, count_separated: bool,
    opening_m2: float, pending: np.ndarray, valve: np.ndarray, horizon: int = 1,
) -> tuple[float, int, bool]:
    """``(command [m^2], phase, saturated)``: the oracle's rule through a valve model.

    The valve starts at ``opening_m2``; ``pending`` are the commands already issued that act before this one
    (its dead time, oldest first); ``valve`` its ``V_*`` parameters. The prediction plays the pending commands
    on a copy of the state, then the rule of the module docstring picks the command of the step after them,
    held for ``horizon`` steps in the prediction (1: the oracle; more: a slow valve starts opening earlier).
    """
    second_pending = prm[P_MASS2] > 0.0 and state[S_SECOND_ACTIVE] < 0.5 and state[S_TIME] < prm[P_T_CONTACT]
    second_moving = state[S_SECOND_ACTIVE] > 0.5 and state[S_V2] > 0.0
    if state[S_V1] <= 0.0 and not second_pending and not second_moving:
        return area_max_m2, PH_OPEN, False
    if state[S_U1] >= stop_face(prm) and not second_pending:  # on the end stop: the final full opening
        return area_max_m2, PH_OPEN, False
    base = state.copy()
    work = np.empty(N_STATE)
    out = np.empty(N_OUT)
    x = opening_m2
    for j in range(pending.shape[0]):
        x, mean = _valve_mean(x, pending[j], base[S_TIME], dt, area_max_m2, valve)
        step_one(base, prm, mean, dt, out)
    if _gap(0.0, base, x, prm, dt, area_max_m2, valve, work, out, count_separated, horizon) <= 0.0:
        return 0.0, PH_BUILD, False
    if _gap(area_max_m2, base, x, prm, dt, area_max_m2, valve, work, out, count_separated, horizon) >= 0.0:
        if work[S_U1] >= stop_face(prm):  # the end stop takes the rest within the step: the final opening
            return area_max_m2, PH_OPEN, False
        return area_max_m2, PH_HOLD, True
    lo, hi = 0.0, area_max_m2  # g(lo) > 0 > g(hi)
    while hi - lo > tol_m2:
        mid = 0.5 * (lo + hi)
        if _gap(mid, base, x, prm, dt, area_max_m2, valve, work, out, count_separated, horizon) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi), PH_HOLD, False


@njit(cache=True)
def oracle_area(
    state: np.ndarray, prm: np.ndarray, dt: float, area_max_m2: float, tol_m2: float, count_separated: bool = True
) -> tuple[float, int, bool]:
    """``(opening [m^2], phase, saturated)`` for the coming step on the ideal valve (module docstring)."""
    return planned_area(state, prm, dt, area_max_m2, tol_m2, count_separated, 0.0, NO_PENDING, IDEAL_VALVE)


class Oracle(Controller):
    """Privileged closed-then-hold controller on the true model (rule in the module docstring).

    Build it with the env it controls (``Oracle.from_env(env)``): each ``decide`` reads that env's simulator
    state (row ``env_index``), never the observation.
    """

    name = "oracle"
    privileged = True

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: Any = None,
        *,
        env: Any = None,
        env_index: int = 0,
        area_tolerance_m2: float = DEFAULT_AREA_TOLERANCE_M2,
        count_separated: bool = True,
    ) -> None:
        super().__init__(valve_area_max_m2, control_period_s, absorber)
        if env is None:
            raise ValueError("Oracle needs the env it controls: build it with Oracle.from_env(env)")
        if not area_tolerance_m2 > 0.0:
            raise ValueError(f"area_tolerance_m2 must be > 0 m^2, got {area_tolerance_m2!r}")
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        if not hasattr(base, "simulator"):
            raise ValueError("Oracle needs an impact-gym env with a .simulator (PneumaticAbsorberEnv)")
        self._base_env = base
        self.env_index = int(env_index)
        self.area_tolerance_m2 = float(area_tolerance_m2)
        self.count_separated = bool(count_separated)
        if not self.count_separated:
            self.name = "oracle-reactive"

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> Oracle:
        """Build for ``env`` (the oracle keeps it to read the true state)."""
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        return cls(base.valve_area_max, base.control_period_s, base.absorber, env=base, **kwargs)

    def _plan(self, sim: Any, state: np.ndarray, prm: np.ndarray) -> tuple[float, int, bool]:
        """``(command [m^2], phase, saturated)`` for the coming step (the ideal valve)."""
        return oracle_area(state, prm, sim.dt, self.valve_area_max_m2, self.area_tolerance_m2, self.count_separated)

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Opening [m^2] from the true state (the measurement is not used)."""
        sim = self._base_env.simulator
        state = np.ascontiguousarray(sim.state[self.env_index])
        prm = np.ascontiguousarray(sim.prm[self.env_index])
        area, phase, saturated = self._plan(sim, state, prm)
        f_target, mass = target_force(state, prm, self.count_separated)
        memory["target_force"] = f_target
        memory["phase"] = PHASES[phase]
        memory["saturated"] = bool(saturated) or bool(memory.get("saturated", False))
        memory["equivalent_mass"] = mass
        memory["peak_area"] = max(float(area) if phase != PH_OPEN else 0.0, memory.get("peak_area", 0.0))
        return float(area) if math.isfinite(area) else self.valve_area_max_m2
