"""The valve's actual opening: a bank of nominal valve replicas, lag identification, fault detection, inversion.

The valve is deterministic given its commands (``impact_gym.valve``: dead time, first-order lag, rate limit), so
a replica of it driven by the commands the controller sent gives the actual opening exactly when its
parameters are right. The measured valve-area channel (the mean opening over the last sampled step, noisy,
biased, delayed like the rest) tells which replica is right: the bank holds one replica per candidate
``(lag, rate, dead time)`` (lags spanning the nominal range and beyond it, the nominal rate, dead times
``0..max``), each scored by an exponentially forgotten sum of squared residuals with its mean residual (the
sensor's bias) removed; the best scoring candidate is the identified valve (``tau`` refined by a parabola
through the scores of its neighbours).

Faults: when the best replica's residual exceeds ``threshold`` for ``fault_steps`` samples in a row, the valve
does not do what it is told. *Stuck*: the measured opening stayed (within the threshold) where it was over
those samples while the replica moved; from then on the opening is that value whatever the command.
*Reduced maximum*: the measured opening lags below the replica; the largest measured opening since is the
new maximum. Anything else (measured above the replica) is flagged as a model mismatch and not acted on.

``invert_valve`` gives the command whose mean opening over the coming step is a wanted one, from the current
opening, through the identified lag and rate (bisection: the mean grows with the target), clipped to what the
valve can give: this is how the lag and rate constraints enter the controller (paper Eqs. 69-72).

Assumes: the valve model of ``impact_gym.valve`` (first-order lag with rate limit), commands known exactly,
closed at the first contact, the rate limit at its nominal value. Fails: a lag outside the candidate range
(it picks the nearest end), a minimum opening (seen as part of the leak), faults while the commands do not
move the valve (undetectable and harmless), a stuck valve read as reduced if it sticks while still closing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from impact_gym.valve import FAULT_NONE as VALVE_HEALTHY
from impact_gym.valve import valve_advance

FAULT_NONE, FAULT_STUCK, FAULT_REDUCED, FAULT_MISMATCH = 0, 1, 2, 3
FAULT_NAMES = ("none", "stuck", "reduced_max", "mismatch")
FORGET = 0.97  # forgetting factor of the bank's scores (about 30 samples of memory)
BIAS_FORGET = 0.99


@njit(cache=True, inline="always")
def advance_opening(x: float, target: float, tau: float, rate: float, dt: float) -> tuple[float, float]:
    """``(opening at the end, mean opening over the step)`` [m^2] of a healthy valve (``valve.valve_advance``)."""
    return valve_advance(x, target, 0.0, dt, 1.0, tau, rate, 0.0, VALVE_HEALTHY, math.inf, 1.0)


@njit(cache=True, inline="always")
def command_at(cmd: np.ndarray, i: int) -> float:
    """The command of decision ``i`` (0 before the first one); ``cmd`` is a ring buffer by decision index."""
    if i < 0:
        return 0.0
    return cmd[i % cmd.shape[0]]


@njit(cache=True)
def bank_update(j: int, measured: float, cmd: np.ndarray, cand: np.ndarray, xo: np.ndarray, score: np.ndarray,
                rmean: np.ndarray, means: np.ndarray, dt: float) -> int:
    """Advance every replica over step ``j`` and score it against the measured mean opening of that step.

    ``cand`` rows ``(tau [s], rate [m^2/s], dead steps)``; ``xo`` the replicas' openings at the previous sample
    (advanced in place), ``means`` receives their mean openings over step ``j``. Returns the best candidate.
    """
    best = 0
    for c in range(cand.shape[0]):
        target = max(command_at(cmd, j - 1 - int(cand[c, 2])), 0.0)
        x_end, mean = advance_opening(xo[c], target, cand[c, 0], cand[c, 1], dt)
        xo[c] = x_end
        means[c] = mean
        r = measured - mean
        e = r - rmean[c]
        score[c] = FORGET * score[c] + e * e
        rmean[c] = BIAS_FORGET * rmean[c] + (1.0 - BIAS_FORGET) * r
        if score[c] < score[best]:
            best = c
    return best


@njit(cache=True)
def refined_tau(best: int, cand: np.ndarray, score: np.ndarray) -> float:
    """The best candidate's lag [s], refined by a parabola through its neighbours' scores (same rate, dead)."""
    tau = cand[best, 0]
    lo, hi = best - 1, best + 1
    if lo < 0 or hi >= cand.shape[0]:
        return tau
    if cand[lo, 1] != cand[best, 1] or cand[hi, 1] != cand[best, 1] or cand[lo, 2] != cand[best, 2] \
            or cand[hi, 2] != cand[best, 2]:
        return tau
    s0, s1, s2 = score[lo], score[best], score[hi]
    den = s0 - 2.0 * s1 + s2
    if den <= 0.0:
        return tau
    h = 0.5 * (cand[hi, 0] - cand[lo, 0])
    return tau + 0.5 * h * (s0 - s2) / den


@njit(cache=True)
def invert_valve(wanted: float, x0: float, tau: float, rate: float, area_max: float, dt: float) -> tuple[float, float]:
    """``(command, mean opening)``: the target in ``[0, area_max]`` whose mean opening over the step from ``x0`` is
    ``wanted`` [m^2], or the nearest end when it cannot be reached in one step."""
    _, m_lo = advance_opening(x0, 0.0, tau, rate, dt)
    if wanted <= m_lo:
        return 0.0, m_lo
    _, m_hi = advance_opening(x0, area_max, tau, rate, dt)
    if wanted >= m_hi:
        return area_max, m_hi
    lo, hi = 0.0, area_max
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        _, m = advance_opening(x0, mid, tau, rate, dt)
        if m < wanted:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-4 * math.fabs(wanted) + 1e-12:
            break
    t = 0.5 * (lo + hi)
    return t, advance_opening(x0, t, tau, rate, dt)[1]


def candidate_bank(tau_range_s: tuple[float, float], full_stroke_range_s: tuple[float, float],
                   max_dead_steps: int, area_max_m2: float, n_tau: int = 9) -> np.ndarray:
    """Rows ``(tau [s], rate [m^2/s], dead steps)``: lags over ``[0, 2 hi]`` (``hi`` at least 0.1 ms), dead times
    ``0..max_dead_steps``, rates from the full-stroke times ``low, mid, high`` of the range (none when 0).
    Rows of one (rate, dead) pair are consecutive in ``tau`` (``refined_tau``)."""
    hi = max(2.0 * tau_range_s[1], 1e-4)
    taus = np.linspace(0.0, hi, n_tau)
    lo_t, hi_t = full_stroke_range_s
    times = sorted({lo_t, 0.5 * (lo_t + hi_t), hi_t}) if hi_t > 0.0 else [0.0]
    rates = [area_max_m2 / t if t > 0.0 else 0.0 for t in times]
    rows = [(t, r, float(k)) for k in range(max_dead_steps + 1) for r in rates for t in taus]
    return np.array(rows, dtype=np.float64)
