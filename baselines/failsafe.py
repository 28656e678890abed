"""The fail-safe opening bound: never open the valve further than an opening at which, stuck, it still stops the object.

A valve can stick at whatever opening it holds (``impact_gym.valve``: from the fault time on it ignores every
command, the `harsh` profile draws it in 4 % of the episodes at 0-20 ms). No causal controller knows when; what
it can do is never *hold* an opening at which a stuck valve would let the object reach the end stop.

``stuck_stops`` plays the nominal model from the estimated state at the decision time (``StateEstimator``'s
kernel state and its single-object parameter row: the identified mass, the other forces' deceleration as a
constant force, the estimated leak) with the valve frozen at one opening, until the object stops (safe) or
passes a displacement limit (unsafe). It integrates with the kernel's own RK4 step (``kernel._rk4``, the same
right-hand side as ``kernel.step_one``) at a fixed ``ROLLOUT_STEP_S`` = 0.5 ms without the kernel's sub-step
control: the sub-steps resolve the end stop's force spike, and the rollout stops before the stop anyway. On a
harsh-track state this is within 0.05 mm of ``step_one`` at 0.1 ms in the stopping position and about 25 times
cheaper (15-40 us a rollout against 240-1500 us). The stopping distance grows with the frozen opening, so the
bound (the largest safe opening) is found by bracketing from the last bound and bisecting to ``tol``
(``refresh_bound``: typically 2-3 rollouts once the first bound is known).

Assumes: the stopping distance is monotone in the frozen opening; the other forces stay at their estimate (a
spring that stiffens, a second object or a changing friction are not foreseen); the estimated mass. A state
whose object no frozen opening stops (even the closed valve passes the limit) gets no bound (``NO_SAFE``): the
stuck valve would bottom out whatever the controller does, and a closed valve would only raise the force.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from impact_gym.physics.kernel import _rk4  # noqa: PLC2701 - the kernel's step, without its sub-step control
from impact_gym.physics.params import N_ODE, S_SECOND_ACTIVE, S_U1, S_V1

ROLLOUT_STEP_S = 5e-4  # the rollout's RK4 step [s]
ROLLOUT_HORIZON_S = 0.1  # still moving after this long counts as stopped [s]
ROLLOUT_FINE = 0.1  # near the limit the step shrinks once by this factor
NO_SAFE = -1.0  # ``refresh_bound``'s value when even the closed valve does not stop the object
UNKNOWN = -2.0  # no bound computed yet this episode


@njit(cache=True)
def stuck_stops(state: np.ndarray, prm: np.ndarray, area_m2: float, limit_u_m: float, arrival_v_m_s: float,
                work: np.ndarray, k: np.ndarray, tmp: np.ndarray) -> bool:
    """Whether the object, from kernel ``state`` with the valve frozen at ``area_m2`` [m^2], stops (its velocity
    reaches 0) before passing ``limit_u_m`` [m], or passes it no faster than ``arrival_v_m_s`` [m/s]."""
    work[:] = state
    h = ROLLOUT_STEP_S
    elapsed = 0.0
    while elapsed < ROLLOUT_HORIZON_S:
        # No step may reach the limit: its RK4 stages would sample the end stop's stiff force (the limit is at
        # or before its face) and throw the object back. Near it the steps shrink; at the last one the object
        # counts as arriving at its present speed.
        if work[S_U1] + work[S_V1] * h >= limit_u_m:
            if h > ROLLOUT_STEP_S * ROLLOUT_FINE:
                h *= ROLLOUT_FINE
                continue
            return work[S_V1] <= arrival_v_m_s
        _rk4(work, prm, area_m2, work[S_SECOND_ACTIVE], h, k, tmp)
        elapsed += h
        if work[S_V1] <= 0.0:
            return True
    return True


@njit(cache=True)
def refresh_bound(state: np.ndarray, prm: np.ndarray, limit_u_m: float, arrival_v_m_s: float, area_max_m2: float,
                  tol_m2: float, previous_m2: float) -> tuple[float, int]:
    """``(bound [m^2], rollouts)``: the largest opening in ``[0, area_max_m2]`` at which ``stuck_stops``, to within
    ``tol_m2`` below it, bracketed from ``previous_m2`` (the last bound, ``NO_SAFE``, or ``UNKNOWN``: none yet);
    ``NO_SAFE`` if the closed valve does not stop the object either."""
    work = np.empty_like(state)
    k = np.empty((4, N_ODE))
    tmp = np.empty(N_ODE)
    # From the last bound; none yet: from the open valve; NO_SAFE: from the closed one.
    start = area_max_m2 if previous_m2 == UNKNOWN else min(max(previous_m2, 0.0), area_max_m2)
    n = 1
    if stuck_stops(state, prm, start, limit_u_m, arrival_v_m_s, work, k, tmp):
        lo, hi, step = start, area_max_m2, tol_m2
        while lo < area_max_m2:  # grow the bracket upwards until an opening fails
            trial = min(lo + step, area_max_m2)
            n += 1
            if not stuck_stops(state, prm, trial, limit_u_m, arrival_v_m_s, work, k, tmp):
                hi = trial
                break
            lo = trial
            step *= 2.0
        if lo >= area_max_m2:
            return area_max_m2, n
    else:
        if start <= 0.0:
            return NO_SAFE, n
        lo, hi, step = 0.0, start, tol_m2
        while True:  # grow the bracket downwards until an opening stops the object
            trial = max(hi - step, 0.0)
            n += 1
            if stuck_stops(state, prm, trial, limit_u_m, arrival_v_m_s, work, k, tmp):
                lo = trial
                break
            hi = trial
            if trial <= 0.0:
                return NO_SAFE, n
            step *= 2.0
    while hi - lo > tol_m2:
        mid = 0.5 * (lo + hi)
        n += 1
        if stuck_stops(state, prm, mid, limit_u_m, arrival_v_m_s, work, k, tmp):
            lo = mid
        else:
            hi = mid
    return lo, n
