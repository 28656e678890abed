"""Equivalent Parameter Predictive Control (EPPC), Graczykowski and Faraj, Sensors 2023, 23, 9471.

Two controllers share the identification, the target and the termination logic of the paper's section 3 and
differ in how they solve the path-tracking problem over the prediction interval ``[t_i, t_i + H]`` (Eq. 37;
the paper's Eq. 31 takes ``H`` = one control step ``dt``, see "Prediction horizon" below).

``EPPC`` (``"eppc"``), the sub-optimal analytical strategy of section 4 and Fig. 2, at each control step:

1. *Identification* (Eq. 36): ``M_eq = -F_p / a`` from the measured pressures (``F_p = A (p2 - p1)``) and the
   measured acceleration. The controller works with the inverse mass ``mu = 1 / M_eq = -a / F_p``, which passes
   smoothly through zero where ``M_eq`` passes through infinity (the acceleration changes sign at a second
   impact, paper Figs. 6, 9). A pushed object that does not decelerate (``a >= 0``, or ``M_eq`` above the cap)
   is treated as a heavy one: ``mu >= 1 / equivalent_mass_cap_kg`` (100 kg by default, 16 times the paper's
   largest total mass), so its target force is large and the valve closes.
2. *Target* (Eq. 37): ``F* = M_eq v^2 / (2 (d - u))`` with ``d`` the stop's face (less ``stroke_margin_m``, 0 by
   default). While ``F_p <= force_threshold_n`` (1 N; no pressure difference to identify from yet, or the top
   chamber pushing the object in) Eq. (37) is used in its kinematic form ``F* = F_p a_opt / (-a)``,
   ``a_opt = v^2 / (2 (d - u))``: the valve is closed if the object decelerates less than ``a_opt`` (the start of
   every impact: compression is the only way to build the force) and fully open otherwise (the disturbance
   alone stops the object in time, e.g. a stiff spring at the end of the stroke).
3. *Analytical dynamics prediction* (Eqs. 44-52, 55-63) for the linear force law
   ``F_p(beta, tau) = F_p(t_i) + beta tau``, ``tau = t - t_i``: with ``a = -mu F_p`` the velocity and displacement
   are polynomials in ``tau``; the work done on the gas ``W = integral F_p v dtau`` (a quartic; it equals the
   kinetic-energy form of Eq. 50 but stays finite as ``mu -> 0``) gives the gas energy
   ``S = p1 V1 + p2 V2 = S(t_i) + (kappa - 1) W``; with ``p2 - p1 = F_p / A`` and the constant total volume
   (rodless piston) ``p2 = (S + F_p V1 / A) / (V1 + V2)`` and ``p1 = p2 - F_p / A``. The upstream (bottom)
   chamber is isentropic (Eq. 49): ``m2 = m2(t_i) (V2 / V2(t_i)) (p2 / p2(t_i))^(1/kappa)``, so the required
   mass flow is, in closed form, ``Q = -dm2/dt = m2 (A v / V2 - (dp2/dt) / (kappa p2))`` with
   ``dp2/dt = (kappa F_p v + beta V1 / A) / (V1 + V2)``. The valve area is ``A_v(beta, tau) = Q / Q_1`` (Eq. 63)
   with ``Q_1`` the flow through a unit area (``flow.mass_flow`` with area 1) at the predicted state. Only
   the nominal ``AbsorberParams`` and the measurement enter (a prior model, never the simulator's state).
   Rebound direction: if ``p1 > p2`` in the prediction, the top chamber is the isentropic upstream one
   (``Q = dm1/dt = m1 (A v / V1 + (dp1/dt) / (kappa p1))``, ``Q`` and ``Q_1`` both negative). The predicted
   force cannot cross zero (``Q_1 -> 0`` there, so ``A_v -> infinity``): ``beta`` is kept above ``-F_p(t_i) / H``.
4. *Control determination* (Eqs. 68-70): for the linear law the tracking integral
   ``integral_0^H (F_p(t_i) + beta tau - F*)^2 dtau`` is a convex quadratic in ``beta`` with the unconstrained
   minimum ``beta* = -3 (F_p(t_i) - F*) / (2 H)``. ``A_v(beta, tau)`` decreases with ``beta`` (a faster force rise
   needs less outflow), so the valve-range constraints ``0 <= A_v(beta, tau) <= A_max`` at ``tau = 0`` (linear in
   ``beta``, solved exactly) and ``tau = H`` (bisection) make an interval ``[beta_open, beta_closed]``, and the
   constrained minimum of the convex objective is ``beta*`` projected onto it. The interior extremum of Eqs.
   71-72 is not checked: over a fraction of a millisecond ``A_v(beta, tau)`` is monotone in ``tau`` (the
   paper's remark after Eq. 72).
5. *Prediction with extreme openings, control execution, termination* (Fig. 2): if ``beta*`` asks for a faster
   force rise than the closed valve gives (``beta* >= beta_closed``) the valve is closed for the step: the
   paper's initial closed-valve phase, and its re-closing at a second impact, emerge here. If it asks for a
   faster drop than the full opening gives (``beta* <= beta_open``) the valve is fully open. Otherwise the
   applied opening is the time average over the control step ``[0, dt]`` of the continuous ``A_v(beta*, tau)``
   (Simpson's rule on ``tau = 0, dt/2, dt``): the env holds one opening per control period, and the average is
   the constant opening that passes the same gas mass as the paper's continuous law to first order.
   Termination: once the object has stopped (``v <= stop_velocity_m_s``, 1 mm/s) or has reached the target
   stroke end ``d - stroke_margin_m``, the valve is fully opened (static equilibrium, end of Fig. 2). ``d`` is the
   end stop's face (``AbsorberParams.stop_position_m``, 92 mm), and the env ends the episode when the object
   has stopped or rebounds, so this final opening is played (env -v1).

Prediction horizon (``horizon_steps``, ``H = horizon_steps * dt``; 2 by default, the paper's is 1). With
``H = dt`` the linear law corrects a force error ``e`` to ``-e / 2`` at the step end: stable as long as the
identified mass does not react to the force itself. After a second impact it does: object II is coupled to
object I through the contact's spring-damper and does not follow a force oscillation at the control
frequency, so a force deviation ``delta`` shows up in object I's deceleration with the gain ``1 / M_I`` instead
of ``1 / (M_I + M_II)``, lowers the identified ``M_eq`` and with it ``F*``, and the one-step update maps ``delta`` to
``(1 - 1.5 M / M_I) delta``: unstable for ``M / M_I > 4/3`` (6 / 4 for the paper's Table 3). That is a valve
chattering at half the control frequency that grows towards the stroke end (``-1.25 delta`` per step, 15 %
above the realisable optimum on "double-6.8ms"). A two-step horizon halves the gain (``1 - 0.75 M / M_I``,
stable up to ``M / M_I = 8/3``), the receding-horizon MPC the paper builds on (section 3.1), and removes it:
the double-impact presets then match a privileged oracle within 0.1 %, the single impacts are unchanged or
better (nominal 809.2 N against 811.5 N with ``H = dt``).

An optional valve rate limit (``valve_rate_limit_m2_s``, the speed constraint of Eq. 68) bounds the change of
the applied opening between consecutive control steps; the applied opening is monotone in ``beta``, so
clipping it is the projection of ``beta`` onto the rate-feasible interval.

``EPPCOptimal`` (``"eppc-optimal"``), the optimal strategy of Eq. (53): numerical dynamics prediction through
the same compiled physics kernel (``kernel.step_one``) with the nominal absorber, the object mass ``M_eq`` and
neither disturbances nor a second object (the equivalent equation of motion, Eq. 45), from the measured state
(gas masses from ``p V = m R T``), for a constant opening over the prediction interval. ``objective`` chooses
the criterion:

- ``"mean-force"`` (default, with ``horizon_steps = 1`` as in the paper): the opening whose predicted mean force
  over the step equals ``F*`` (bracketed bisection). The paper's optimal strategy varies the opening
  continuously within the step, fully closed or open until ``F_p`` reaches ``F*`` and then holding it, so each
  step delivers the target's impulse ``F* dt``; a valve held constant over the step delivers that impulse
  exactly when its mean force is ``F*``. On the paper's single impacts its force tracks within 1 % of EPPC's
  while the opening jumps between consecutive steps (the chattering of the paper's Fig. 3c-d against EPPC's
  smooth Fig. 3e-f): the end-of-step error is ``-e``, not ``-e / 2``. That is marginal stability, and any
  feedback of the force on the identified mass tips it: an external force (``M_eq = M F_p / (F_p - F_ext)``)
  or a second impact make the oscillation grow: at 0.1 ms 10-20 % above the realisable optimum, and more at
  longer control periods (about 1.3 at 0.2 ms and 3 at 1 ms on "double-10.4ms", where EPPC stays within 6 %).
  ``objective="integral", horizon_steps=2`` is the robust numerical counterpart of ``EPPC``.
- ``"integral"``: the opening minimising the predicted ``integral (F_p - F*)^2 dt`` (golden section). With one
  opening per step this is the linear law's problem again, and it reproduces EPPC's valve signal and forces
  within about 0.1 % for the same horizon: with a zero-order-hold valve the two strategies coincide to
  first order, and the analytical and the numerical predictions agree.

Both write ``memory["equivalent_mass"]`` (identified ``-F_p / a`` [kg] as measured, ``+-inf`` at ``a = 0``, ``nan``
for ``0 / 0``), ``memory["equivalent_mass_used"]`` (after the cap, ``nan`` when not used),
``memory["target_force"]`` [N] and ``memory["phase"]`` (``"build"`` closed, ``"track"``, ``"open"`` fully open,
``"end"`` termination); ``EPPC`` also ``memory["beta"]`` [N/s].

The compiled model and decisions are in ``impact_gym.baselines.eppc_model``; this module holds the controllers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from impact_gym.observation import OBS_FIELDS
from impact_gym.physics.params import P_ERR_CAP, P_FREF, P_MASS1, P_MASS2, P_T_CONTACT, AbsorberParams, absorber_row

from .base import Controller
from .eppc_model import PHASES, eppc_areas, eppc_step, model_constants, optimal_profile, optimal_step


class EPPC(Controller):
    """EPPC, sub-optimal analytical strategy (paper section 4, Fig. 2; the algorithm is in the module docstring).

    Parameters beyond the base class (SI units):

    - ``equivalent_mass_cap_kg``: the mass assumed for a pushed object that does not decelerate (``M_eq``
      through infinity, or negative) and the largest one used (100 kg).
    - ``force_threshold_n``: below this pneumatic force the kinematic rule of step 2 decides (1 N).
    - ``stop_velocity_m_s``: at or below this velocity the object counts as stopped: full opening (1 mm/s).
    - ``stroke_margin_m``: subtracted from the stroke ``d`` in the target force (0: the full stroke, Eq. 37).
    - ``valve_rate_limit_m2_s``: largest change of the opening per second between steps (``None``: unlimited).
    - ``horizon_steps``: the prediction interval in control periods (2; the paper's is 1, see the module
      docstring for why 2).
    """

    name = "eppc"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        equivalent_mass_cap_kg: float = 100.0,
        force_threshold_n: float = 1.0,
        stop_velocity_m_s: float = 1e-3,
        stroke_margin_m: float = 0.0,
        valve_rate_limit_m2_s: float | None = None,
        horizon_steps: float = 2.0,
    ) -> None:
        super().__init__(valve_area_max_m2, control_period_s, absorber)
        checks = (
            ("equivalent_mass_cap_kg", equivalent_mass_cap_kg, equivalent_mass_cap_kg > 0.0, "> 0 kg"),
            ("force_threshold_n", force_threshold_n, force_threshold_n >= 0.0, ">= 0 N"),
            ("stop_velocity_m_s", stop_velocity_m_s, stop_velocity_m_s >= 0.0, ">= 0 m/s"),
            ("stroke_margin_m", stroke_margin_m, 0.0 <= stroke_margin_m < 0.5 * self.absorber.stroke_m,
             "in [0, stroke / 2) m"),
            ("horizon_steps", horizon_steps, 1.0 <= horizon_steps <= 100.0, "in [1, 100]"),
        )
        for label, value, ok, rule in checks:
            if not (math.isfinite(value) and ok):
                raise ValueError(f"{label} must be {rule}, got {value!r}")
        if valve_rate_limit_m2_s is not None and not valve_rate_limit_m2_s > 0.0:
            raise ValueError(f"valve_rate_limit_m2_s must be > 0 m^2/s or None, got {valve_rate_limit_m2_s!r}")
        self.equivalent_mass_cap_kg = float(equivalent_mass_cap_kg)
        self.horizon_steps = float(horizon_steps)
        self._c = model_constants(
            self.absorber,
            self.valve_area_max_m2,
            self.control_period_s,
            equivalent_mass_cap_kg,
            force_threshold_n,
            stop_velocity_m_s,
            stroke_margin_m,
            valve_rate_limit_m2_s,
            horizon_steps,
        )
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile (or load from numba's cache) the decision now, so no control step pays for it."""
        self.decide(_WARM_UP_MEASUREMENT, {})

    def _record(self, memory: dict[str, Any], m_raw: float, mu: float, f_star: float, phase: int) -> None:
        memory["equivalent_mass"] = m_raw
        memory["equivalent_mass_used"] = 1.0 / mu if mu > 0.0 else math.nan
        memory["target_force"] = f_star
        memory["phase"] = PHASES[phase]

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve area [m^2] for the coming step: identification, analytical prediction, projected ``beta*``."""
        m = measurement
        area, m_raw, mu, f_star, beta, phase = eppc_step(
            m["displacement_m"],
            m["velocity_m_s"],
            m["acceleration_m_s2"],
            m["pressure_top_pa"],
            m["pressure_bottom_pa"],
            m["temperature_top_k"],
            m["temperature_bottom_k"],
            m["valve_area_m2"],
            self._c,
        )
        self._record(memory, m_raw, mu, f_star, phase)
        memory["beta"] = beta
        return area

    def areas(self, si: np.ndarray) -> np.ndarray:
        """Openings [m^2] for SI observations ``(n, 9)`` at once, as ``decide`` gives them row by row (EPPC keeps no
        state between steps; the previous opening is in the observation). For agents that build on EPPC."""
        return eppc_areas(np.ascontiguousarray(si, dtype=np.float64).reshape(-1, len(OBS_FIELDS)), self._c)


class EPPCOptimal(EPPC):
    """EPPC, optimal strategy (Eq. 53): numerical prediction through the physics kernel, best constant opening.

    Same identification, target, termination and parameters as ``EPPC``; per step the constant opening is
    chosen on the kernel's prediction over ``horizon_steps`` control periods (1 by default, as in the paper)
    by ``objective`` (module docstring): ``"mean-force"`` (default; bisection, ``n_evaluations`` predictions)
    or ``"integral"`` (golden section, ``n_evaluations`` predictions). Each prediction is ``n_substeps`` kernel
    steps per control period, integrated with composite Simpson (``n_substeps`` even).

    ``profile_period_s`` (``"eppc-optimal-profile"``: 1e-4 s): the opening varies *within* the prediction
    interval, as the paper implements Eq. (53) (section 5.1, Fig. 3c-d). The interval is ``profile_period_s``, a
    whole number of the env's control periods (the valve's update period then), identified once at its start;
    period by period along the predicted trajectory the valve is closed (or fully open) until the force reaches
    the interval's ``F*``, then moved to hold it (``optimal_profile``); the planned openings are applied open loop
    until the next identification. ``objective`` and ``horizon_steps`` do not apply then. Run it on a finer
    env, e.g. ``--control-period 1.25e-5``: eight valve periods per 0.1 ms identification.
    """

    name = "eppc-optimal"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        objective: str = "mean-force",
        n_evaluations: int = 20,
        n_substeps: int = 4,
        horizon_steps: float = 1.0,
        profile_period_s: float | None = None,
        **kwargs: Any,
    ) -> None:
        # 0: one constant opening per prediction interval; else the valve periods of the within-interval profile.
        self.profile_steps = 0 if profile_period_s is None else _valve_periods(profile_period_s, control_period_s)
        if self.profile_steps:
            self.name = "eppc-optimal-profile"
        if objective not in ("integral", "mean-force"):
            raise ValueError(f"objective must be 'integral' or 'mean-force', got {objective!r}")
        if not isinstance(n_evaluations, int) or n_evaluations < 3:
            raise ValueError(f"n_evaluations must be an int >= 3, got {n_evaluations!r}")
        if not isinstance(n_substeps, int) or n_substeps < 2 or n_substeps % 2:
            raise ValueError(f"n_substeps must be an even int >= 2, got {n_substeps!r}")
        self.objective = objective
        self.n_evaluations = n_evaluations
        self.n_substeps = n_substeps
        prm = absorber_row(absorber if absorber is not None else AbsorberParams())
        prm[P_MASS1] = 1.0  # overwritten with M_eq at each decision
        prm[P_MASS2] = 0.0
        prm[P_T_CONTACT] = math.inf
        prm[P_FREF] = 1.0
        prm[P_ERR_CAP] = 10.0
        self._prm = prm
        # Simpson nodes over the prediction interval: n_substeps per control period, an even total.
        self._n_nodes = 2 * math.ceil(0.5 * n_substeps * horizon_steps)
        super().__init__(valve_area_max_m2, control_period_s, absorber, horizon_steps=horizon_steps, **kwargs)

    def areas(self, si: np.ndarray) -> np.ndarray:
        """Openings [m^2] for SI observations ``(n, 9)``, one numerical-prediction decision per row."""
        rows = np.asarray(si, dtype=np.float64).reshape(-1, len(OBS_FIELDS))
        return np.array([self.decide(dict(zip(OBS_FIELDS, map(float, row), strict=True)), {}) for row in rows])

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve area [m^2] for the coming step from the numerical dynamics prediction (Eq. 53)."""
        m = measurement
        if self.profile_steps:
            return self._profile_decision(m, memory)
        area, m_raw, mu, f_star, phase = optimal_step(_measured(m), self._c, self._prm, self._n_nodes,
                                                      self.n_evaluations, self.objective == "mean-force")
        self._record(memory, m_raw, mu, f_star, phase)
        return area

    def _profile_decision(self, m: dict[str, float], memory: dict[str, Any]) -> float:
        """The next opening of the within-interval profile; a new identification and plan at each interval start
        (``memory["profile"]`` holds the planned openings [m^2], ``memory["profile_index"]`` the next one)."""
        k = memory.get("profile_index", 0)
        if k == 0:
            plan = np.empty(self.profile_steps)
            m_raw, mu, f_star, phase = optimal_profile(_measured(m), self._c, self._prm, self.n_substeps,
                                                       self.n_evaluations, plan)
            memory["profile"] = plan
            self._record(memory, m_raw, mu, f_star, phase)
        memory["profile_index"] = (k + 1) % self.profile_steps
        return float(memory["profile"][k])


def _measured(m: dict[str, float]) -> np.ndarray:
    """The decoded measurement as the compiled decisions take it: the first eight ``OBS_FIELDS`` [SI]."""
    return np.array([m[name] for name in OBS_FIELDS[:8]], dtype=np.float64)


def _valve_periods(profile_period_s: float, control_period_s: float) -> int:
    """``profile_period_s`` as a whole number of control periods, or a ``ValueError`` naming the accepted range."""
    n = round(profile_period_s / control_period_s) if math.isfinite(profile_period_s) and control_period_s > 0 else 0
    if not (1 <= n <= 1000 and abs(n * control_period_s - profile_period_s) <= 1e-9 * profile_period_s):
        raise ValueError(f"profile_period_s must be a whole multiple (1 to 1000) of the control period "
                         f"{control_period_s!r} s, got {profile_period_s!r}")
    return int(n)


#: A mid-stroke state of the nominal impact: the warm-up decision compiles the tracking branch.
_WARM_UP_MEASUREMENT: dict[str, float] = {
    "displacement_m": 0.05,
    "velocity_m_s": 3.0,
    "acceleration_m_s2": -160.0,
    "pressure_top_pa": 150e3,
    "pressure_bottom_pa": 790e3,
    "temperature_top_k": 300.0,
    "temperature_bottom_k": 400.0,
    "valve_area_m2": 10e-6,
    "time_s": 0.02,
}
