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
4. *Terminal margin* (env -v1's end stop): Eq. (37)'s stroke end ``d`` is the stop's face, and EPPC plans to stop
   the object exactly there. On an estimated state the object arrives late or early by the estimate's error,
   and near the end of the stroke the valve (lag, dead time, minimum opening, leak) cannot make up a deficit:
   the object touches the stop with a residual velocity and the stop's force becomes the peak (the cause of
   55 % of the excess on the ``harsh`` track, ``docs/robust_control.md``). So EPPC plans for the stroke end
   ``u + max(r - m, share r)``, ``r = d - u`` the estimated stroke left, with the margin
   ``m = terminal_margin_m + terminal_margin_sigmas * sigma_u`` and ``sigma_u`` the estimator's current standard
   deviation of the displacement (its covariance): on ``lab`` sensors about 0.15 mm, on ``harsh`` about 1.5 mm,
   on ideal sensors a fraction of a micrometre (EPPC's plan). Once the object is within ``m / (1 - share)`` of
   the face it aims at ``share`` of the stroke left, so the target stays finite and grows smoothly; EPPC's
   termination (fully open) still happens only at the object's stop or at the face itself. A margin on EPPC's
   own ``stroke_margin_m`` instead opens the valve at ``d - m``, with the object still moving: that is why a
   fixed stroke margin did not help.

5. *Fail-safe opening bound* (``baselines.failsafe``). A valve can stick at whatever opening it holds, and a
   controller cannot know when. While the realism profile says a valve can still stick (``failsafe_until_s``:
   ``from_env`` sets the profile's latest fault time where it draws stuck valves, 20 ms on ``harsh``; 0, off, on
   ``ideal`` and ``lab``) and no fault is detected, the command is at most the largest opening at which, stuck
   from now on, the nominal model from the estimate stops the object before the stop's face less
   ``failsafe_margin_sigmas`` displacement standard deviations (30), or arrives there with at most
   ``failsafe_arrival_energy`` (0) of the first object's impact energy. Rollouts (0.5 ms RK4 steps) find it to
   ``A_max / 64``, refreshed every ``failsafe_every`` (10) decisions while the command comes within 10 % of
   ``A_max`` of it, else 4 times as rarely, and not while the valve is commanded closed (10 decisions are 1 ms
   at the default 0.1 ms control period: the bound moves by about its resolution in that time). After a
   detected stuck valve nothing is left to plan (the valve ignores every command); a weakened valve needs no
   bound (less opening only raises the force).
   ``memory["failsafe_bound"]`` is the bound [m^2] (-1: no opening is safe, then none is imposed; -2: none yet;
   absent while the bound is off), ``memory["failsafe_rollouts"]`` the rollouts played for it this episode.
   The bound caps the *command* after ``invert_valve``; with a lagging valve the actual opening can stay above a
   falling bound for a few steps (a known limitation, ``docs/robust_control.md``).
   Two planned forms, for the ablation (measured worse than the clip on ``harsh``, ``docs/robust_control.md``):
   ``failsafe_plan`` (once the bound binds, EPPC plans for the stroke end at which Eq. 37's target is the force
   reached, ratcheted while it binds) and ``failsafe_shrink_m`` (while the valve may stick, EPPC plans for a
   stroke that much shorter: a flat, higher force, a looser bound later). The bound still clips either.

On ideal sensors the estimator's measurement noise is at its floor, so its estimate is the measurement and
``eppc-robust`` makes EPPC's decisions. ``memory`` holds EPPC's entries (on the estimated state) and
``"valve_fault"``; ``controller.estimate(index)`` gives sub-env ``index``'s last estimate by name (``EST_NAMES``).

Parameters: those of ``EPPC``, plus ``estimator`` (an ``EstimatorParams``; ``from_env`` reads the nominal values
documented by the env's realism profile, never its draws), ``compensate_valve`` (False: EPPC's opening is
sent as it is, for the ablation), ``terminal_margin_m`` (fixed part of the margin, >= 0 m and below half the
stroke; 0 by default), ``terminal_margin_sigmas`` (the margin in displacement standard deviations, in [0, 1000];
30 by default, chosen on the seed-9000 and seed-9100 development suites, not on the tracks) and
``terminal_share`` (in (0, 1]; 0.5). ``memory["planned_stroke_end"]`` is the stroke end planned for [m]. The
fail-safe bound's (step 5): ``failsafe_until_s`` (in [0, 10] s; 0 when built directly, the profile's stuck
window from ``from_env``), ``failsafe_every`` (an integer, Python or numpy, in [1, 1000] decisions: counted in
control periods, so the default 10 is 1 ms only at the default 0.1 ms period), ``failsafe_margin_sigmas`` (in
[0, 1000]), ``failsafe_arrival_energy`` (in [0, 1)), ``failsafe_plan`` (True or False; False) and
``failsafe_shrink_m`` (in [0, stroke / 2) m; 0).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from impact_gym.observation import OBS_FIELDS
from impact_gym.physics.forces import stop_face
from impact_gym.physics.params import AbsorberParams
from impact_gym.realism import RealismParams

from .eppc import EPPC
from .eppc_model import C_AMAX, C_AREA, C_F_MIN, C_MU_MIN, C_STROKE, eppc_step
from .estimated import EstimatedMixin
from .estimation.estimator import (  # noqa: I001 - the compiled decision reads these entries
    E_N,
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
from .estimation.mechanics import X_U
from .estimation.valve_observer import FAULT_NAMES, FAULT_NONE, FAULT_REDUCED, invert_valve
from .failsafe import UNKNOWN, refresh_bound

# The fail-safe bound's state per sub-env: bound [m^2], decisions to its refresh, rollouts played for it, the
# velocity at first contact [m/s], the force held under the bound [N] (0: none; ``failsafe_plan``).
FS_BOUND, FS_AGE, FS_ROLLOUTS, FS_V0, FS_HOLD = 0, 1, 2, 3, 4
FAILSAFE_TOL = 1.0 / 64.0  # the bound's resolution [A_max]
FAILSAFE_GUARD = 0.1  # a command this far below the last bound [A_max] refreshes it only ``FAILSAFE_SLACK`` times
FAILSAFE_SLACK = 4.0  # as rarely


@njit(cache=True)
def robust_decision(z: np.ndarray, a: tuple, c: np.ndarray, area_max: float, dt: float,
                    compensate: bool, stroke_end: float, margin: float, sigmas: float,
                    share: float, fs: np.ndarray, fs_every: int, fs_until: float, fs_sigmas: float,
                    fs_energy: float, fs_plan: bool,
                    fs_shrink: float) -> tuple[float, float, float, float, float, int, int, float]:
    """One decision (module docstring, steps 1-5) in one compiled call; ``a`` is ``StateEstimator.arrays``.

    ``stroke_end``: EPPC's stroke end ``d`` [m]; ``margin`` [m], ``sigmas`` and ``share``: the terminal margin's
    parameters; ``fs``: the fail-safe bound's state of this sub-env (``FS_*``), ``fs_every`` its refresh period
    [decisions] (>= 1; ``fs_until`` 0 turns the bound off), ``fs_sigmas`` its margin in displacement standard
    deviations. Returns ``(command [m^2], M_eq identified [kg], mu used [1/kg], F* [N], beta [N/s], EPPC phase,
    fault, planned stroke end [m])``.
    """
    estimate(z, a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13], a[14],
             a[15], a[16], a[17], a[18], a[19], a[20], a[21], a[22], a[23])
    e = a[23]
    fault = int(e[EST_FAULT])
    sigma_u = math.sqrt(max(a[2][X_U, X_U], 0.0))
    c[C_AMAX] = e[EST_AMAX] if fault == FAULT_REDUCED else area_max
    c[C_STROKE] = planned_stroke_end(e[EST_U], stroke_end, margin + sigmas * sigma_u, share)
    n = a[0][E_N]
    if n == 0.0:  # the episode's first decision
        fs[FS_BOUND], fs[FS_AGE], fs[FS_ROLLOUTS], fs[FS_V0], fs[FS_HOLD] = UNKNOWN, 0.0, 0.0, e[EST_V], 0.0
    hedging = n * dt < fs_until and fault == FAULT_NONE
    f_now = c[C_AREA] * (e[EST_P2] - e[EST_P1])
    if hedging and fs_shrink > 0.0:  # a flatter, higher force while the valve may stick: a looser bound later
        c[C_STROKE] = min(c[C_STROKE], planned_stroke_end(e[EST_U], stroke_end - fs_shrink,
                                                          margin + sigmas * sigma_u, share))
    if fs_plan and hedging and fs[FS_HOLD] > 0.0:
        c[C_STROKE] = min(c[C_STROKE], hold_stroke_end(e[EST_U], e[EST_V], e[EST_A], f_now, fs[FS_HOLD], c))
    area, m_raw, mu, f_star, beta, phase = eppc_step(e[EST_U], e[EST_V], e[EST_A], e[EST_P1], e[EST_P2], e[EST_T1],
                                                     e[EST_T2], e[EST_VALVE], c)
    wanted = max(area - e[EST_LEAK], 0.0)
    command = area
    if compensate:
        command, _ = invert_valve(wanted, e[EST_VALVE], e[EST_TAU], e[EST_RATE], area_max, dt)
    # Step 5: the fail-safe bound, while the valve may still stick and no fault is detected yet (after a
    # detected fault the valve no longer does what it is told).
    if hedging:
        refresh_if_due(a, fs, command, area_max, fs_every, fs_sigmas, fs_energy)
        fs[FS_AGE] -= 1.0
        if fs[FS_BOUND] >= 0.0:
            if command > fs[FS_BOUND]:  # it binds: with ``fs_plan`` hold at least the force it has reached
                fs[FS_HOLD] = max(fs[FS_HOLD], f_now)
            command = min(command, fs[FS_BOUND])
    command = min(max(command, 0.0), area_max)
    record_command(a[0], a[5], command)
    return command, m_raw, mu, f_star, beta, phase, fault, c[C_STROKE]


@njit(cache=True, inline="always")
def refresh_if_due(a: tuple, fs: np.ndarray, command: float, area_max: float, fs_every: int, fs_sigmas: float,
                   fs_energy: float) -> None:
    """Step 5's refresh of the bound ``fs[FS_BOUND]`` for a ``command`` [m^2] about to be sent, if it is due.

    Refreshed every ``fs_every`` decisions while the command comes near it, else every ``FAILSAFE_SLACK`` times
    as rarely (the bound falls fast while the gas is compressed behind a closed valve); never for a closed
    valve, which no bound can lower."""
    near = fs[FS_BOUND] < 0.0 or command > fs[FS_BOUND] - FAILSAFE_GUARD * area_max
    if command > 0.0 and fs[FS_AGE] <= 0.0 and (near or fs[FS_AGE] <= (1.0 - FAILSAFE_SLACK) * fs_every):
        sigma_u = math.sqrt(max(a[2][X_U, X_U], 0.0))
        fs[FS_BOUND], rollouts = refresh_bound(a[13], a[14], stop_face(a[14]) - fs_sigmas * sigma_u,
                                               math.sqrt(fs_energy) * fs[FS_V0], area_max,
                                               FAILSAFE_TOL * area_max, fs[FS_BOUND])
        fs[FS_AGE] = fs_every
        fs[FS_ROLLOUTS] += rollouts


@njit(cache=True)
def capped_correction(a: tuple, fs: np.ndarray, command: float, own: float, area_max: float, fs_every: int,
                      fs_sigmas: float, fs_energy: float) -> float:
    """A correction ``command`` [m^2] of this decision, whose own command was ``own``, under step 5's bound. A
    correction opening further is checked as the decision's own command was (the bound refreshed for it if due
    at this decision: a closed own command never calls for a refresh); one that does not is under the bound."""
    if command > own:
        fs[FS_AGE] += 1.0  # the age this decision's own check saw
        refresh_if_due(a, fs, command, area_max, fs_every, fs_sigmas, fs_energy)
        fs[FS_AGE] -= 1.0
    return min(command, fs[FS_BOUND]) if fs[FS_BOUND] >= 0.0 else command


@njit(cache=True, inline="always")
def hold_stroke_end(u: float, v: float, acc: float, force: float, hold: float, c: np.ndarray) -> float:
    """The stroke end [m] at which Eq. (37)'s target, with the mass EPPC identifies now (``mu = -a / F_p``, Eq. 36),
    is the held force ``hold`` [N]; infinite (no hold) before the force is built or once the object stops."""
    if force <= c[C_F_MIN] or v <= 0.0:
        return math.inf
    mu = max(-acc / force, c[C_MU_MIN])
    return u + v * v / (2.0 * mu * hold)


@njit(cache=True, inline="always")
def planned_stroke_end(u: float, stroke_end: float, margin: float, share: float) -> float:
    """The stroke end [m] EPPC plans for at displacement ``u`` [m]: ``margin`` [m] before ``stroke_end``, or ``share``
    of the stroke left once closer (module docstring, step 4); past ``stroke_end`` it is ``stroke_end``'s side."""
    remaining = stroke_end - u
    return u + max(remaining - margin, share * remaining)


class EPPCRobust(EstimatedMixin, EPPC):
    """EPPC on the state estimator with the valve's constraints (module docstring)."""

    name = "eppc-robust"

    def __init__(self, valve_area_max_m2: float, control_period_s: float, absorber: AbsorberParams | None = None,
                 terminal_margin_m: float = 0.0, terminal_margin_sigmas: float = 30.0, terminal_share: float = 0.5,
                 failsafe_until_s: float = 0.0, failsafe_every: int = 10, failsafe_margin_sigmas: float = 30.0,
                 failsafe_arrival_energy: float = 0.0, failsafe_plan: bool = False, failsafe_shrink_m: float = 0.0,
                 **kwargs: Any) -> None:
        ab = absorber if absorber is not None else AbsorberParams()
        checks = (
            ("terminal_margin_m", terminal_margin_m, lambda x: 0.0 <= x < 0.5 * ab.stroke_m, "in [0, stroke / 2) m"),
            ("terminal_margin_sigmas", terminal_margin_sigmas, lambda x: 0.0 <= x <= 1000.0, "in [0, 1000]"),
            ("terminal_share", terminal_share, lambda x: 0.0 < x <= 1.0, "in (0, 1]"),
            ("failsafe_until_s", failsafe_until_s, lambda x: 0.0 <= x <= 10.0, "in [0, 10] s"),
            ("failsafe_margin_sigmas", failsafe_margin_sigmas, lambda x: 0.0 <= x <= 1000.0, "in [0, 1000]"),
            ("failsafe_arrival_energy", failsafe_arrival_energy, lambda x: 0.0 <= x < 1.0, "in [0, 1)"),
            ("failsafe_shrink_m", failsafe_shrink_m, lambda x: 0.0 <= x < 0.5 * ab.stroke_m, "in [0, stroke / 2) m"),
        )
        for label, value, ok, rule in checks:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not ok(value):
                raise ValueError(f"{label} must be {rule}, got {value!r}")
        if isinstance(failsafe_every, (bool, np.bool_)) or not isinstance(failsafe_every, (int, np.integer)) \
                or not 1 <= failsafe_every <= 1000:
            raise ValueError(f"failsafe_every must be an integer in [1, 1000] decisions, got {failsafe_every!r}")
        if not isinstance(failsafe_plan, bool):
            raise ValueError(f"failsafe_plan must be True or False, got {failsafe_plan!r}")
        self.failsafe_plan = failsafe_plan
        self.failsafe_shrink_m = float(failsafe_shrink_m)
        self.failsafe_until_s = float(failsafe_until_s)
        self.failsafe_every = int(failsafe_every)
        self.failsafe_margin_sigmas = float(failsafe_margin_sigmas)
        self.failsafe_arrival_energy = float(failsafe_arrival_energy)
        self._failsafe: dict[int, np.ndarray] = {}
        self._hedging: dict[int, bool] = {}
        self.terminal_margin_m = float(terminal_margin_m)
        self.terminal_margin_sigmas = float(terminal_margin_sigmas)
        self.terminal_share = float(terminal_share)
        self._stroke_end = ab.stop_position_m - float(kwargs.get("stroke_margin_m", 0.0))  # EPPC's target end
        super().__init__(valve_area_max_m2, control_period_s, absorber, **kwargs)

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> EPPCRobust:
        """Built for ``env``; the fail-safe bound (unless given) over the window in which the env's realism profile
        documents that a valve can stick (``stuck_window_s``)."""
        if "failsafe_until_s" not in kwargs:
            base = env.unwrapped if hasattr(env, "unwrapped") else env
            kwargs["failsafe_until_s"] = stuck_window_s(base.config.realism)
        return super().from_env(env, **kwargs)

    def _warm_up(self) -> None:
        """Compile (or load from numba's cache) the whole decision now, on a throw-away estimator."""
        z = np.array([WARM_UP_FIRST_CONTACT[k] for k in OBS_FIELDS], dtype=np.float64)
        self._decide_si(z, {}, -1)
        z[8] = self.control_period_s
        self._decide_si(z, {}, -1)
        # A learned correction's cap (agents/robust_prior.py), so that its first decision is not a compile either.
        capped_correction(self._estimators[-1].arrays, self._failsafe[-1], 0.0, 0.0, self.valve_area_max_m2,
                          self.failsafe_every, self.failsafe_margin_sigmas, self.failsafe_arrival_energy)
        self._estimators.pop(-1, None)
        self._failsafe.pop(-1, None)
        self._hedging.pop(-1, None)

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve command [m^2] for sub-env 0 from a decoded observation (``predict`` is the fast path)."""
        return self._decide_si(np.array([measurement[k] for k in OBS_FIELDS], dtype=np.float64), memory, 0)

    def _decide_si(self, z: np.ndarray, memory: dict[str, Any], index: int) -> float:
        """Valve command [m^2]: estimate, EPPC on the estimate, the valve's constraints (one compiled call)."""
        est = self._estimator_for(index)
        fs = self._failsafe.get(index)
        if fs is None:
            fs = self._failsafe[index] = np.array([UNKNOWN, 0.0, 0.0, 0.0, 0.0])
        command, m_raw, mu, f_star, beta, phase, fault, planned_end = robust_decision(
            z, est.arrays, self._c, self.valve_area_max_m2, self.control_period_s, self.compensate_valve,
            self._stroke_end, self.terminal_margin_m, self.terminal_margin_sigmas, self.terminal_share, fs,
            self.failsafe_every, self.failsafe_until_s, self.failsafe_margin_sigmas, self.failsafe_arrival_energy,
            self.failsafe_plan, self.failsafe_shrink_m)
        # Whether step 5's bound was in force at this decision (its ``hedging``; record_command advanced E_N).
        n = est.arrays[0][E_N] - 1.0
        self._hedging[index] = n * self.control_period_s < self.failsafe_until_s and fault == FAULT_NONE
        self._record(memory, m_raw, mu, f_star, phase)
        memory["beta"] = beta
        memory["valve_fault"] = FAULT_NAMES[fault]
        memory["planned_stroke_end"] = planned_end
        memory["failsafe_rollouts"] = int(fs[FS_ROLLOUTS])
        if self.failsafe_until_s > 0.0:
            memory["failsafe_bound"] = fs[FS_BOUND]
        return command

    def cap_correction(self, index: int, command_m2: float, own_m2: float) -> float:
        """A correction ``command_m2`` [m^2] of sub-env ``index``'s last decision (whose own command was
        ``own_m2``), under the fail-safe bound if it was in force then (refreshed for a command opening further,
        if due, as for the controller's own); else unchanged. The caller records the command it sends
        (``StateEstimator.cmd``)."""
        if not self._hedging.get(index, False):
            return float(command_m2)
        return capped_correction(self._estimator_for(index).arrays, self._failsafe[index], float(command_m2),
                                 float(own_m2), self.valve_area_max_m2, self.failsafe_every,
                                 self.failsafe_margin_sigmas, self.failsafe_arrival_energy)

    def areas(self, si: np.ndarray) -> np.ndarray:
        raise NotImplementedError("eppc-robust keeps a state per episode: call predict step by step")


def stuck_window_s(realism: Any) -> float:
    """Until when [s after first contact] a valve can stick under a realism profile (name, dict or
    ``RealismParams``): its latest documented fault time if it draws stuck valves, else 0 (never)."""
    rp = RealismParams.from_any(realism)
    return float(rp.fault_time_s[1]) if rp.p_valve_stuck > 0.0 else 0.0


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
