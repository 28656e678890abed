"""EPPC's compiled model (``impact_gym.baselines.eppc``'s docstring has the algorithm and the paper's equations):
the constant vector ``c`` of the nominal absorber (``model_constants``, layout ``C_*``), the closed-form required
opening of the predictive model (Eqs. 44-63), the identification of ``M_eq`` (Eq. 36), one decision of the
sub-optimal strategy (``eppc_step``, ``eppc_areas``) and of the optimal one (``optimal_step``, Eq. 53).
"""

from __future__ import annotations

import math

import numpy as np

# The njit(cache=True) functions of this module are cached under its import name, impact_gym.baselines.
from numba import njit

from impact_gym.physics.flow import mass_flow
from impact_gym.physics.gas import chamber_volumes
from impact_gym.physics.kernel import N_OUT, O_FORCE_PNEU, step_one
from impact_gym.physics.params import (
    G_AREA,
    G_CD,
    G_KAPPA,
    G_R,
    G_RLAM,
    G_V1_0,
    G_V2_0,
    N_GAS,
    N_STATE,
    P_MASS1,
    S_M1,
    S_M2,
    S_T1,
    S_T2,
    S_U1,
    S_U2,
    S_V1,
    AbsorberParams,
    gas_model_constants,
)

# Layout of the constant model vector ``c`` (nominal absorber and controller settings), built once: the nominal
# gas model's constants first (``params.gas_model_constants``, layout ``G_*``), then the controller's.
C_AREA, C_V1_0, C_V2_0, C_KAPPA, C_R, C_CD, C_RLAM = G_AREA, G_V1_0, G_V2_0, G_KAPPA, G_R, G_CD, G_RLAM
C_AMAX, C_STROKE, C_DT, C_MU_MIN, C_F_MIN, C_V_STOP, C_RATE, C_HORIZON = range(N_GAS, N_GAS + 8)
N_C = C_HORIZON + 1

# Phase codes returned by the compiled step (``PHASES`` names them).
PH_BUILD, PH_TRACK, PH_OPEN, PH_END = 0, 1, 2, 3
PHASES = ("build", "track", "open", "end")

_BIG = 1e30  # stands for an infinite required opening (sign kept)
_BISECT_ITERS = 48
#: Floors of the measured pressures [Pa] and temperatures [K]: a noisy (or failed) sensor may read zero or less,
#: and the prediction divides by both (gas masses ``p V / (R T)``, pressure ratios).
PRESSURE_FLOOR_PA = 1.0
TEMPERATURE_FLOOR_K = 1.0
NO_FLOOR_M3 = -math.inf  # ``max(V, -inf)`` is ``V``: the chamber volumes without a floor


@njit(cache=True, inline="always")
def _floored(p1: float, p2: float, t1: float, t2: float) -> tuple[float, float, float, float]:
    """The measured pressures and temperatures, floored at ``PRESSURE_FLOOR_PA`` and ``TEMPERATURE_FLOOR_K``."""
    return (max(p1, PRESSURE_FLOOR_PA), max(p2, PRESSURE_FLOOR_PA), max(t1, TEMPERATURE_FLOOR_K),
            max(t2, TEMPERATURE_FLOOR_K))


@njit(cache=True, inline="always")
def _start_volumes(u: float, c: np.ndarray) -> tuple[float, float]:
    """The chambers' volumes [m^3] at the measured displacement ``u`` [m] (``gas.chamber_volumes``), not floored:
    a floor would change EPPC's decisions where a noisy displacement reads beyond the cylinder's end."""
    return chamber_volumes(u, c[C_AREA], c[C_V1_0], c[C_V2_0], NO_FLOOR_M3, NO_FLOOR_M3)


@njit(cache=True)
def _required_area(beta: float, tau: float, start: tuple[float, ...], c: np.ndarray) -> float:
    """Valve area [m^2] that the linear force law ``F_p(t_i) + beta tau`` needs at ``tau`` (Eqs. 55-63).

    ``start``: the step's start, ``(F_p [N], mu [1/kg], v [m/s], u [m], p1, p2 [Pa], T1, T2 [K])``.

    Analytical dynamics prediction of the equivalent model ``M_eq a = -F_p`` (``mu = 1 / M_eq``), gas energy
    from the work on the gas, isentropic upstream chamber, mass flow in closed form, divided by the flow
    through a unit area. ``+-_BIG`` where the law needs an infinite opening (predicted force reaching zero)
    or an impossible state (non-positive pressure).
    """
    f0, mu, v0, u0, p1i, p2i, t1i, t2i = start
    area = c[C_AREA]
    kappa = c[C_KAPPA]
    f = f0 + beta * tau
    tau2 = tau * tau
    v = v0 - mu * (f0 * tau + 0.5 * beta * tau2)
    du = v0 * tau - mu * (0.5 * f0 * tau2 + beta * tau2 * tau / 6.0)
    work = f0 * v0 * tau + 0.5 * (beta * v0 - mu * f0 * f0) * tau2 - 0.5 * mu * f0 * beta * tau2 * tau
    work -= 0.125 * mu * beta * beta * tau2 * tau2
    vol1i, vol2i = _start_volumes(u0, c)
    vol_t = vol1i + vol2i
    vol1 = vol1i + area * du
    vol2 = max(vol2i - area * du, 1e-12)
    s = p1i * vol1i + p2i * vol2i + (kappa - 1.0) * work
    p2 = (s + f * vol1 / area) / vol_t
    p1 = p2 - f / area
    if p1 <= 0.0 or p2 <= 0.0:
        return -_BIG if f > 0.0 else _BIG
    dp2 = (kappa * f * v + beta * vol1 / area) / vol_t
    if f >= 0.0:
        # Bottom chamber upstream: isentropic (Eq. 49), Q = -dm2/dt > 0 means outflow 2 -> 1.
        ratio = p2 / p2i
        m2 = p2i * vol2i / (c[C_R] * t2i) * (vol2 / vol2i) * ratio ** (1.0 / kappa)
        t2 = t2i * ratio ** ((kappa - 1.0) / kappa)
        t1 = t1i
        q = m2 * (area * v / vol2 - dp2 / (kappa * p2))
    else:
        # Rebound direction: the top chamber is upstream, Q = dm1/dt < 0 means outflow 1 -> 2.
        dp1 = dp2 - beta / area
        ratio = p1 / p1i
        m1 = p1i * vol1i / (c[C_R] * t1i) * (vol1 / vol1i) * ratio ** (1.0 / kappa)
        t1 = t1i * ratio ** ((kappa - 1.0) / kappa)
        t2 = t2i
        q = m1 * (area * v / vol1 + dp1 / (kappa * p1))
    q_unit, _ = mass_flow(1.0, p1, t1, p2, t2, kappa, c[C_R], c[C_CD], c[C_RLAM])
    if q_unit == 0.0:
        if q == 0.0:
            return 0.0
        return _BIG if (q > 0.0) == (f >= 0.0) else -_BIG
    return q / q_unit


@njit(cache=True)
def _beta_at_area_end(
    target: float, tau: float, beta_guess: float, beta_floor: float, start: tuple[float, ...], c: np.ndarray
) -> float:
    """``beta`` with ``A_v(beta, tau) = target`` (bisection; ``A_v`` decreases in ``beta``), ``beta >= beta_floor``;
    ``start`` as for ``_required_area``."""
    f0 = start[0]
    lo = max(beta_guess, beta_floor)
    hi = lo
    width = max(abs(beta_guess), abs(f0) / tau, 1.0) * 0.05
    # Bracket: A_v(lo) >= target >= A_v(hi).
    if _required_area(lo, tau, start, c) >= target:
        for _ in range(80):
            hi = lo + width
            if _required_area(hi, tau, start, c) < target:
                break
            lo = hi
            width *= 2.0
    else:
        hi = lo
        for _ in range(80):
            lo = max(hi - width, beta_floor)
            if lo <= beta_floor or _required_area(lo, tau, start, c) >= target:
                break
            hi = lo
            width *= 2.0
    for _ in range(_BISECT_ITERS):
        mid = 0.5 * (lo + hi)
        if _required_area(mid, tau, start, c) >= target:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-9 * (abs(lo) + abs(hi)) + 1e-9:
            break
    return 0.5 * (lo + hi)


@njit(cache=True, inline="always")
def measured_equivalent_mass(f_p: float, acc: float) -> float:
    """Eq. (36) as measured, ``M_eq = -F_p / a`` [kg]: ``+-inf`` (the sign of ``F_p``) at ``a = 0``, nan for 0 / 0."""
    if acc != 0.0:
        return -f_p / acc
    return math.nan if f_p == 0.0 else math.copysign(math.inf, f_p)


@njit(cache=True)
def _identify(
    u: float, v: float, acc: float, p1: float, p2: float, c: np.ndarray
) -> tuple[float, float, float, float, int]:
    """Identification and target (Eqs. 36-37) with the termination checks of Fig. 2.

    Returns ``(F_p, mu, M_eq identified, F*, phase)``; ``phase`` is ``PH_TRACK`` when the step must be solved,
    else the extreme opening to apply: ``PH_BUILD`` closed, ``PH_OPEN`` fully open (kinematic rule below the
    force threshold), ``PH_END`` fully open (stopped, or at the target stroke end).
    """
    f0 = c[C_AREA] * (p2 - p1)
    m_raw = measured_equivalent_mass(f0, acc)  # at a = 0 M_eq passes through infinity
    remaining = c[C_STROKE] - u
    if v <= c[C_V_STOP] or remaining <= 0.0:
        return f0, 0.0, m_raw, 0.0, PH_END
    if f0 <= c[C_F_MIN]:
        # No pneumatic force to identify from: Eq. (37) in its kinematic form F* = F_p a_opt / (-a) says
        # whether more force is wanted (decelerating less than a_opt = v^2 / (2 (d - u))): then close to build
        # it (the start of every impact); else the disturbance alone suffices: open fully.
        if -acc < v * v / (2.0 * remaining):
            return f0, 0.0, m_raw, math.inf, PH_BUILD
        return f0, 0.0, m_raw, 0.0, PH_OPEN
    mu = max(-acc / f0, c[C_MU_MIN])
    f_star = v * v / (2.0 * mu * remaining)
    return f0, mu, m_raw, f_star, PH_TRACK


@njit(cache=True, inline="always")
def _rate_limited(area_m2: float, prev_area: float, c: np.ndarray) -> float:
    """The opening moved at most ``valve_rate_limit * dt`` from the last applied one (no limit when 0)."""
    rate = c[C_RATE]
    if rate > 0.0:
        step = rate * c[C_DT]
        area_m2 = min(max(area_m2, prev_area - step), prev_area + step)
    return area_m2


@njit(cache=True)
def eppc_step(
    u: float,
    v: float,
    acc: float,
    p1: float,
    p2: float,
    t1: float,
    t2: float,
    prev_area: float,
    c: np.ndarray,
) -> tuple[float, float, float, float, float, int]:
    """One EPPC decision (sub-optimal analytical strategy, module docstring steps 1-5).

    Returns ``(valve area [m^2], M_eq identified [kg], mu used [1/kg], F* [N], beta [N/s], phase)``. The measured
    pressures and temperatures are floored (``PRESSURE_FLOOR_PA``, ``TEMPERATURE_FLOOR_K``).
    """
    p1, p2, t1, t2 = _floored(p1, p2, t1, t2)
    dt = c[C_DT]
    horizon = c[C_HORIZON] * dt
    amax = c[C_AMAX]
    f0, mu, m_raw, f_star, phase = _identify(u, v, acc, p1, p2, c)
    if phase != PH_TRACK:
        extreme = 0.0 if phase == PH_BUILD else amax
        return _rate_limited(extreme, prev_area, c), m_raw, mu, f_star, 0.0, phase
    beta_star = -1.5 * (f0 - f_star) / horizon
    beta_floor = -f0 / horizon * (1.0 - 1e-9)  # the predicted force must not reach zero within the horizon
    # tau = 0: A_v(beta, 0) is linear in beta; solve A_v = 0 and A_v = A_max exactly.
    area = c[C_AREA]
    kappa = c[C_KAPPA]
    vol1i, vol2i = _start_volumes(u, c)
    vol_t = vol1i + vol2i
    m2i = p2 * vol2i / (c[C_R] * t2)
    q_unit0, _ = mass_flow(1.0, p1, t1, p2, t2, kappa, c[C_R], c[C_CD], c[C_RLAM])
    scale = area / vol1i
    base = area * v / vol2i * vol_t * kappa * p2 - kappa * f0 * v
    beta_closed0 = scale * base
    beta_open0 = scale * (base - amax * q_unit0 / m2i * vol_t * kappa * p2)
    # tau = horizon: bisection from the tau = 0 edges.
    start = (f0, mu, v, u, p1, p2, t1, t2)
    beta_closed1 = _beta_at_area_end(0.0, horizon, beta_closed0, beta_floor, start, c)
    beta_open1 = _beta_at_area_end(amax, horizon, beta_open0, beta_floor, start, c)
    beta_hi = min(beta_closed0, beta_closed1)  # A_v >= 0 at both ends
    beta_lo = max(beta_open0, beta_open1, beta_floor)  # A_v <= A_max at both ends
    if beta_lo <= beta_hi:
        if beta_star >= beta_hi:
            return _rate_limited(0.0, prev_area, c), m_raw, mu, f_star, beta_hi, PH_BUILD
        if beta_star <= beta_lo:
            return _rate_limited(amax, prev_area, c), m_raw, mu, f_star, beta_lo, PH_OPEN
        beta = beta_star
    else:
        # No beta keeps the opening in range at both ends of the step: take the one between the two edges
        # closest to beta* and clip the opening.
        beta = min(max(beta_star, beta_hi), beta_lo)
    a0 = _required_area(beta, 0.0, start, c)
    am = _required_area(beta, 0.5 * dt, start, c)
    a1 = _required_area(beta, dt, start, c)
    a0 = min(max(a0, 0.0), amax)
    am = min(max(am, 0.0), amax)
    a1 = min(max(a1, 0.0), amax)
    mean = (a0 + 4.0 * am + a1) / 6.0
    return _rate_limited(mean, prev_area, c), m_raw, mu, f_star, beta, PH_TRACK


@njit(cache=True)
def eppc_areas(si: np.ndarray, c: np.ndarray) -> np.ndarray:
    """EPPC's openings [m^2] for a batch of SI observations ``(n, 9)`` (``OBS_FIELDS`` order), one ``eppc_step``
    per row: the decision is a function of the observation alone (the previous opening is channel 7)."""
    out = np.empty(si.shape[0])
    for i in range(si.shape[0]):
        out[i] = eppc_step(si[i, 0], si[i, 1], si[i, 2], si[i, 3], si[i, 4], si[i, 5], si[i, 6], si[i, 7], c)[0]
    return out


@njit(cache=True)
def _predicted_cost(
    area_m2: float, state0: np.ndarray, prm: np.ndarray, f0: float, f_star: float, n_sub: int, dt: float,
    mean_force: bool, work: np.ndarray, out: np.ndarray,
) -> float:
    """Numerical dynamics prediction over the step for a constant opening (composite Simpson, ``n_sub`` even).

    ``mean_force`` False: the predicted ``integral_0^dt (F_p - F*)^2 dtau`` (Eq. 53); True: the predicted mean
    force minus ``F*`` (its root matches the step's impulse to the target's).
    """
    for j in range(state0.shape[0]):
        work[j] = state0[j]
    h = dt / n_sub
    e = f0 - f_star
    total = e if mean_force else e * e
    for k in range(1, n_sub + 1):
        step_one(work, prm, area_m2, h, out)
        e = out[O_FORCE_PNEU] - f_star
        w = 1.0 if k == n_sub else (4.0 if k % 2 == 1 else 2.0)
        total += w * (e if mean_force else e * e)
    total *= h / 3.0
    return total / dt if mean_force else total


@njit(cache=True)
def optimal_step(
    meas: np.ndarray, c: np.ndarray, prm: np.ndarray, n_sub: int, n_eval: int, mean_force: bool
) -> tuple[float, float, float, float, int]:
    """One EPPCOptimal decision (Eq. 53) over the constant openings ``[0, A_max]``.

    ``mean_force`` False: golden-section minimum of the predicted tracking integral (``n_eval`` predictions,
    the closed valve also a candidate); True: bisection root of the predicted mean force minus ``F*``
    (decreasing in the opening), the extremes when it has none. ``prm`` is a kernel parameter row of the
    nominal absorber (its mass column is overwritten with ``M_eq``).
    ``meas``: the first eight observation fields in SI units (``OBS_FIELDS``: displacement to the applied opening).
    Returns ``(valve area [m^2], M_eq identified [kg], mu used [1/kg], F* [N], phase)``.
    """
    amax = c[C_AMAX]
    dt = c[C_HORIZON] * c[C_DT]  # prediction interval, the opening held constant over it
    prev_area = meas[7]
    f0, mu, m_raw, f_star, phase, state0 = _prediction_start(meas, c, prm)
    if phase != PH_TRACK:
        extreme = 0.0 if phase == PH_BUILD else amax
        return _rate_limited(extreme, prev_area, c), m_raw, mu, f_star, phase
    work = np.empty(N_STATE)
    out = np.empty(N_OUT)
    if mean_force:
        area_m2, phase = _opening_root(state0, prm, f0, f_star, prev_area, c, dt, n_sub, n_eval, False, work, out)
        return area_m2, m_raw, mu, f_star, phase
    ratio = 0.5 * (math.sqrt(5.0) - 1.0)
    lo, hi = 0.0, amax
    x1 = hi - ratio * (hi - lo)
    x2 = lo + ratio * (hi - lo)
    j1 = _predicted_cost(x1, state0, prm, f0, f_star, n_sub, dt, False, work, out)
    j2 = _predicted_cost(x2, state0, prm, f0, f_star, n_sub, dt, False, work, out)
    for _ in range(n_eval - 3):
        if j1 <= j2:
            hi, x2, j2 = x2, x1, j1
            x1 = hi - ratio * (hi - lo)
            j1 = _predicted_cost(x1, state0, prm, f0, f_star, n_sub, dt, False, work, out)
        else:
            lo, x1, j1 = x1, x2, j2
            x2 = lo + ratio * (hi - lo)
            j2 = _predicted_cost(x2, state0, prm, f0, f_star, n_sub, dt, False, work, out)
    best, j_best = (x1, j1) if j1 <= j2 else (x2, j2)
    # The ends of the interval are never evaluated by the search: the closed valve is a candidate of its own
    # (the build-up phase), the full opening is taken when the search ends next to it.
    j_closed = _predicted_cost(0.0, state0, prm, f0, f_star, n_sub, dt, False, work, out)
    if j_closed <= j_best:
        return _rate_limited(0.0, prev_area, c), m_raw, mu, f_star, PH_BUILD
    if hi >= amax and best >= amax * (1.0 - 2e-3):
        return _rate_limited(amax, prev_area, c), m_raw, mu, f_star, PH_OPEN
    return _rate_limited(best, prev_area, c), m_raw, mu, f_star, PH_TRACK


@njit(cache=True)
def _prediction_start(
    meas: np.ndarray, c: np.ndarray, prm: np.ndarray
) -> tuple[float, float, float, float, int, np.ndarray]:
    """Identification (``_identify``) and the kernel state of the predictive model from the measurement ``meas``
    (``optimal_step``), gas masses from ``p V = m R T``; ``prm``'s mass set to ``M_eq`` when tracking. Returns
    ``(F_p, mu, M_eq identified, F*, phase, state)``. The measured pressures and temperatures are floored
    (``PRESSURE_FLOOR_PA``, ``TEMPERATURE_FLOOR_K``)."""
    u, v, acc = meas[0], meas[1], meas[2]
    p1, p2, t1, t2 = _floored(meas[3], meas[4], meas[5], meas[6])
    f0, mu, m_raw, f_star, phase = _identify(u, v, acc, p1, p2, c)
    state0 = np.zeros(N_STATE)
    if phase == PH_TRACK:
        prm[P_MASS1] = 1.0 / mu
        state0[S_U1] = u
        state0[S_V1] = v
        state0[S_U2] = u
        vol1, vol2 = _start_volumes(u, c)
        state0[S_M1] = p1 * vol1 / (c[C_R] * t1)
        state0[S_M2] = p2 * vol2 / (c[C_R] * t2)
        state0[S_T1] = t1
        state0[S_T2] = t2
    return f0, mu, m_raw, f_star, phase, state0


@njit(cache=True)
def _end_force_error(
    area_m2: float, state0: np.ndarray, prm: np.ndarray, f_star: float, n_sub: int, dt: float, work: np.ndarray,
    out: np.ndarray,
) -> float:
    """Predicted force at the end of ``dt`` [s] at a constant opening, minus ``F*`` [N]; ``work`` holds the end
    state."""
    for j in range(state0.shape[0]):
        work[j] = state0[j]
    h = dt / n_sub
    for _ in range(n_sub):
        step_one(work, prm, area_m2, h, out)
    return out[O_FORCE_PNEU] - f_star


@njit(cache=True, inline="always")
def _force_excess(area_m2: float, state0: np.ndarray, prm: np.ndarray, f0: float, f_star: float, n_sub: int,
                  dt: float, end_point: bool, work: np.ndarray, out: np.ndarray) -> float:
    """The predicted force over ``dt`` [s] at a constant opening less ``F*`` [N]: at the end (``end_point``) or
    its mean; both decrease with the opening."""
    if end_point:
        return _end_force_error(area_m2, state0, prm, f_star, n_sub, dt, work, out)
    return _predicted_cost(area_m2, state0, prm, f0, f_star, n_sub, dt, True, work, out)


@njit(cache=True)
def _opening_root(
    state0: np.ndarray, prm: np.ndarray, f0: float, f_star: float, prev_area: float, c: np.ndarray, dt: float,
    n_sub: int, n_eval: int, end_point: bool, work: np.ndarray, out: np.ndarray,
) -> tuple[float, int]:
    """The constant opening over ``dt`` [s] whose predicted force (its mean, or at the end: ``_force_excess``)
    is ``F*`` (bisection): closed while even the closed valve stays below ``F*``, fully open while even the
    open one stays above. Returns ``(area [m^2], phase)``."""
    amax = c[C_AMAX]
    if _force_excess(0.0, state0, prm, f0, f_star, n_sub, dt, end_point, work, out) <= 0.0:
        return _rate_limited(0.0, prev_area, c), PH_BUILD
    if _force_excess(amax, state0, prm, f0, f_star, n_sub, dt, end_point, work, out) >= 0.0:
        return _rate_limited(amax, prev_area, c), PH_OPEN
    lo, hi = 0.0, amax
    for _ in range(n_eval):
        mid = 0.5 * (lo + hi)
        if _force_excess(mid, state0, prm, f0, f_star, n_sub, dt, end_point, work, out) > 0.0:
            lo = mid
        else:
            hi = mid
    return _rate_limited(0.5 * (lo + hi), prev_area, c), PH_TRACK


@njit(cache=True)
def optimal_profile(
    meas: np.ndarray, c: np.ndarray, prm: np.ndarray, n_sub: int, n_eval: int, areas_out: np.ndarray
) -> tuple[float, float, float, int]:
    """Eq. (53) with the opening varied within the prediction interval, as the paper implements it (section 5.1):
    ``len(areas_out)`` valve periods of ``c[C_DT]`` make one prediction interval, identified once at its start.

    Period by period along the predicted trajectory (the kernel with ``M_eq``, no disturbance), the opening that
    brings the predicted force to the interval's fixed target ``F*`` at the period's end: closed (or fully open)
    until the force reaches ``F*``, then the opening that holds it. (A mean-force match per period would
    overshoot and alternate period by period, the marginal stability of ``mean-force``; the end-point match
    reaches ``F*`` and stays on it.) ``meas`` as for ``optimal_step``. Fills ``areas_out`` [m^2]; returns
    ``(M_eq identified [kg], mu used [1/kg], F* [N], phase at the interval's start)``.
    """
    n_steps = areas_out.shape[0]
    prev_area = meas[7]
    f0, mu, m_raw, f_star, phase, state0 = _prediction_start(meas, c, prm)
    if phase != PH_TRACK:
        extreme = 0.0 if phase == PH_BUILD else c[C_AMAX]
        for k in range(n_steps):
            prev_area = _rate_limited(extreme, prev_area, c)
            areas_out[k] = prev_area
        return m_raw, mu, f_star, phase
    work = np.empty(N_STATE)
    out = np.empty(N_OUT)
    first_phase = PH_TRACK
    for k in range(n_steps):
        area_k, phase_k = _opening_root(state0, prm, f0, f_star, prev_area, c, c[C_DT], n_sub, n_eval, True, work,
                                        out)
        if k == 0:
            first_phase = phase_k
        areas_out[k] = area_k
        prev_area = area_k
        _end_force_error(area_k, state0, prm, f_star, n_sub, c[C_DT], work, out)  # advance the model
        for j in range(N_STATE):
            state0[j] = work[j]
    return m_raw, mu, f_star, first_phase


def model_constants(
    absorber: AbsorberParams,
    valve_area_max_m2: float,
    control_period_s: float,
    equivalent_mass_cap_kg: float,
    force_threshold_n: float,
    stop_velocity_m_s: float,
    stroke_margin_m: float,
    valve_rate_limit_m2_s: float | None,
    horizon_steps: float = 1.0,
) -> np.ndarray:
    """The constant vector ``c`` of the compiled steps (layout ``C_*``) from the nominal absorber (SI)."""
    c = np.zeros(N_C)
    c[:N_GAS] = gas_model_constants(absorber)
    c[C_AMAX] = valve_area_max_m2
    c[C_STROKE] = absorber.stop_position_m - stroke_margin_m
    c[C_DT] = control_period_s
    c[C_MU_MIN] = 1.0 / equivalent_mass_cap_kg
    c[C_F_MIN] = force_threshold_n
    c[C_V_STOP] = stop_velocity_m_s
    c[C_RATE] = 0.0 if valve_rate_limit_m2_s is None else valve_rate_limit_m2_s
    c[C_HORIZON] = horizon_steps
    return c
