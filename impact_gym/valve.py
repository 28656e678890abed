"""A non-ideal valve between the agent's command and the kernel's orifice area.

The ideal valve of the paper opens to the commanded area at once and holds it for the control period. A
real (piezoelectric or solenoid) valve does not. Per control step of length ``dt``, for every env:

1. **Dead time** ``k`` whole control periods: the command that acts now is the one issued ``k`` steps ago
   (before the first command the valve is told to stay closed).
2. **Faults** from the fault time ``t_f`` on (time since first contact, checked at the start of a step):
   *stuck*: the opening freezes where it is and ignores every later command; *reduced maximum*: the target
   is limited to ``frac * A_max``.
3. **Minimum opening** ``A_min``: the target never goes below it (leakage through a closed valve); the valve
   starts there at reset.
4. **Dynamics** of the opening ``x(t)`` towards the target ``A*``: a first-order lag ``dx/dt = (A* - x) / tau``
   whose speed is limited to ``|dx/dt| <= r`` (rate limit, ``r = A_max / T_full`` with ``T_full`` the full-stroke
   time). Integrated exactly over the step (the rate-limited ramp, then the exponential), ``tau = 0`` gives
   a pure rate limiter and ``r = inf`` a pure lag; both off is the ideal valve, ``x = A*`` bit for bit.

The kernel holds one area over a control step, so it gets the **mean opening over the step** (exact for
the flow's linear dependence on the area), and that is what ``info["valve_area"]`` and observation entry 7
report; ``info["valve_command"]`` is what the agent asked for. With a lag alone, the gap to a constant
target after ``n`` steps is ``gap_n = A* exp(-n dt / tau) (tau / dt) (1 - exp(-dt / tau))``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FAULT_NONE, FAULT_STUCK, FAULT_REDUCED = 0, 1, 2


@njit(cache=True, inline="always")
def _advance(x: float, target: float, tau: float, rate: float, dt: float) -> tuple[float, float]:
    """Opening at the end of the step and its mean over the step, from ``x`` towards ``target``.

    ``rate`` <= 0 means no rate limit; ``tau`` = 0 no lag (the opening then moves at ``rate`` or jumps).
    """
    if rate <= 0.0 and tau <= 0.0:
        return target, target
    gap = target - x
    if gap == 0.0:
        return x, x
    sign = 1.0 if gap > 0.0 else -1.0
    mag = abs(gap)
    # Ramp phase at the rate limit while the lag would be faster than it (|gap| / tau > rate).
    t_ramp = 0.0
    if rate > 0.0:
        t_ramp = max(0.0, (mag - rate * tau) / rate)
    if t_ramp >= dt:
        x_end = x + sign * rate * dt
        return x_end, x + 0.5 * sign * rate * dt
    x1 = x + sign * rate * t_ramp
    integral = 0.5 * (x + x1) * t_ramp
    rest = dt - t_ramp
    gap1 = target - x1
    if tau > 0.0:
        e = math.exp(-rest / tau)
        x_end = target - gap1 * e
        integral += target * rest - gap1 * tau * (1.0 - e)
    else:
        x_end = target
        integral += target * rest
    return x_end, integral / dt


@njit(cache=True)
def valve_advance(
    x: float,
    target: float,
    time_s: float,
    dt: float,
    area_max: float,
    tau: float,
    rate: float,
    area_min: float,
    fault_kind: int,
    fault_time: float,
    fault_frac: float,
) -> tuple[float, float]:
    """One valve over one step from opening ``x`` [m^2] for the target acting now (after the dead time):
    ``(opening at the end, mean opening over the step)`` [m^2], with the fault and minimum opening (steps 2-4).

    Also what a privileged planner predicts the valve with (``baselines.oracle_realism``).
    """
    faulty = fault_kind != FAULT_NONE and time_s >= fault_time
    if faulty and fault_kind == FAULT_STUCK:
        return x, x
    if faulty and fault_kind == FAULT_REDUCED:
        target = min(target, fault_frac * area_max)
    target = max(target, area_min)
    return _advance(x, target, tau, rate, dt)


@njit(cache=True)
def valve_step(
    command: np.ndarray,
    time_s: np.ndarray,
    dt: float,
    area_max: float,
    opening: np.ndarray,
    tau: np.ndarray,
    rate: np.ndarray,
    area_min: np.ndarray,
    dead: np.ndarray,
    queue: np.ndarray,
    head: np.ndarray,
    fault_kind: np.ndarray,
    fault_time: np.ndarray,
    fault_frac: np.ndarray,
    applied: np.ndarray,
) -> None:
    """One control step of every valve: commands [m^2] in, mean openings over the step [m^2] into ``applied``."""
    length = queue.shape[1]
    for i in range(command.shape[0]):
        h = head[i]
        queue[i, h % length] = command[i]
        target = queue[i, (h - dead[i] + length) % length]
        head[i] = h + 1
        x_end, mean = valve_advance(opening[i], target, time_s[i], dt, area_max, tau[i], rate[i], area_min[i],
                                    fault_kind[i], fault_time[i], fault_frac[i])
        opening[i] = x_end
        applied[i] = mean


class ValveBatch:
    """The state of ``n`` non-ideal valves (per-env parameters set at each reset by ``begin_episode``)."""

    def __init__(self, n: int, area_max_m2: float, control_period_s: float, max_dead_steps: int) -> None:
        self.n = n
        self.area_max = float(area_max_m2)
        self.dt = float(control_period_s)
        self.opening = np.zeros(n)
        self.tau = np.zeros(n)
        self.rate = np.zeros(n)
        self.area_min = np.zeros(n)
        self.dead = np.zeros(n, dtype=np.int64)
        self.queue = np.zeros((n, max_dead_steps + 1))
        self.head = np.zeros(n, dtype=np.int64)
        self.fault_kind = np.zeros(n, dtype=np.int64)
        self.fault_time = np.full(n, math.inf)
        self.fault_frac = np.ones(n)
        self.applied = np.zeros(n)

    def begin_episode(
        self,
        i: int,
        tau_s: float,
        full_stroke_time_s: float,
        min_opening_frac: float,
        dead_steps: int,
        fault_kind: int,
        fault_time_s: float,
        fault_frac: float,
    ) -> float:
        """Reset valve ``i`` (closed, at its minimum opening); returns that opening [m^2]."""
        self.tau[i] = tau_s
        self.rate[i] = self.area_max / full_stroke_time_s if full_stroke_time_s > 0.0 else 0.0
        self.area_min[i] = min_opening_frac * self.area_max
        self.dead[i] = dead_steps
        self.queue[i] = 0.0
        self.head[i] = 0
        self.fault_kind[i] = fault_kind
        self.fault_time[i] = fault_time_s if fault_kind != FAULT_NONE else math.inf
        self.fault_frac[i] = fault_frac
        self.opening[i] = self.area_min[i]
        return float(self.opening[i])

    def step(self, command_m2: np.ndarray, time_s: np.ndarray) -> np.ndarray:
        """Mean openings over the coming control step [m^2] for the commanded areas (a new array)."""
        valve_step(
            np.ascontiguousarray(command_m2, dtype=np.float64),
            np.ascontiguousarray(time_s, dtype=np.float64),
            self.dt,
            self.area_max,
            self.opening,
            self.tau,
            self.rate,
            self.area_min,
            self.dead,
            self.queue,
            self.head,
            self.fault_kind,
            self.fault_time,
            self.fault_frac,
            self.applied,
        )
        return self.applied.copy()
