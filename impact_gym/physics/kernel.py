"""The compiled physics kernel: right-hand side of the full model and the control-step integrator.

State (one float64 row per environment, layout in ``params.py``): displacement and velocity of object I
(``u1`` [m], ``v1`` [m/s], positive into the absorber), of object II (``u2``, ``v2``), gas masses ``m1``, ``m2``
[kg] and temperatures ``T1``, ``T2`` [K] of the top (1, expanding) and bottom (2, compressed) chambers, two
energy accumulators (work of the disturbance and external forces, work absorbed by the contact) [J], time
[s] and whether object II has arrived.

Equations: motion of both objects, Eqs. (4)-(7); mass balance, Eqs. (13)-(14); temperatures, Eqs. (17)-(18)
generalised to flow in both directions: the chamber that receives gas gets the upstream stagnation
enthalpy ``c_p T_up``, so for net inflow ``q_j`` into chamber ``j``

    m_j c_v dT_j/dt = q_j (c_p T_in - c_v T_j) - p_j dV_j/dt,   T_in = T_up (inflow) or T_j (outflow),

which is Eq. (17) for the top chamber and Eq. (18) for the bottom one when the bottom chamber is upstream.
The parts, one module each: the gas's state from the kernel state (``gas.py``: Eq. 1 and the volumes of Eq. 52),
the flow through the valve (``flow.py``), the other forces, the ends of the cylinder and Eq. (29)'s optimal force
(``forces.py``), the sub-step count (``substeps.py``) and the physical guard (``guard.py``).

The absorber's force is ``F_abs = F_p + F_dist + F_s`` (Eq. 28 with the stop: a bottoming-out shows in it as the
spike it is on a real absorber). The stop's work is accumulated with the disturbance's (``S_W_DIST``), and the
largest kinetic energy of the objects on arriving at the stop is kept in ``S_STOP_KE`` (the bottom-out test).

Integration: classic RK4 with sub-steps inside each control step, as many as ``substeps.substeps_needed`` asks
for; a step that still ends with the energy balance further off than the row's accuracy target (``P_EACC``) is
integrated again with twice the sub-steps, up to 16 times (``step_one``). The arrival of object II is an event:
the step is split there. The integration stops where the stop would
be crushed (``forces.crush_position``) and at the top end of the cylinder (``forces.top_position``).

The reward's tracking error stays here, on purpose: ``_observe`` evaluates the clipped normalised squared error
against Eq. (29) at every sub-step and ``step_one`` integrates it over the sub-steps (trapezoid, ``O_ERR2_MEAN``),
which is the reward's definition; only the kernel has the sub-step states, and the same error from the control
step's ends would be another reward (docs/physics.md, "Why part of the reward stays in the kernel"). Hence the
two reward columns of the parameter row, ``P_FREF`` and ``P_ERR_CAP``.

Nothing here produces NaN or inf for any valve signal: volumes, masses and temperatures are floored before
they divide (``gas.py``), pressure ratios are clipped to [0, 1] (``flow.py``). Nor finite garbage: every control
step ends with the physical guard (``guard.check``), and ``step_batch`` returns how many rows failed it (or are
not finite); the env refuses the step.
"""


from __future__ import annotations

import math
import os

import numba
import numpy as np
from numba import njit, prange

from .flow import mass_flow
from .forces import contact_force, crush_position, disturbance_force, optimal_force, stop_face, stop_force, top_position
from .gas import MASS_FLOOR_KG, gas_state
from .guard import check, energy_total, row_failed
from .params import (
    N_ODE,
    N_OUT,
    N_STATE,
    O_ACCEL1,
    O_ENERGY_RESIDUAL,
    O_ERR2_MEAN,
    O_FORCE_ABS,
    O_FORCE_CONTACT,
    O_FORCE_OPT,
    O_FORCE_PNEU,
    O_FORCE_STOP,
    O_GAS_ENERGY,
    O_GUARD,
    O_KINETIC,
    O_MASS_FLOW,
    O_N_SUBSTEPS,
    O_P1,
    O_P2,
    O_PEAK_FORCE,
    O_REACHED_END,
    P_AREA,
    P_CD,
    P_E0,
    P_EACC,
    P_ERR_CAP,
    P_F_EXT,
    P_FREF,
    P_KAPPA,
    P_LEAK_AREA,
    P_MASS1,
    P_MASS2,
    P_R,
    P_RLAM,
    P_T_CONTACT,
    S_M1,
    S_M2,
    S_SECOND_ACTIVE,
    S_STOP_KE,
    S_T1,
    S_T2,
    S_TIME,
    S_U1,
    S_U2,
    S_V1,
    S_V2,
    S_W_CONTACT,
    S_W_DIST,
)
from .substeps import REFINE_DOUBLINGS, substep_cap, substep_count, substeps_needed

#: The kernel's interface: the step functions, and the layout of their output row (defined in ``params.py``
#: with the other row layouts, so that ``guard.py`` can write its verdict into it).
__all__ = ["N_OUT", "O_ACCEL1", "O_ENERGY_RESIDUAL", "O_ERR2_MEAN", "O_FORCE_ABS", "O_FORCE_CONTACT",
           "O_FORCE_OPT", "O_FORCE_PNEU", "O_FORCE_STOP", "O_GAS_ENERGY", "O_GUARD", "O_KINETIC", "O_MASS_FLOW",
           "O_N_SUBSTEPS", "O_P1", "O_P2", "O_PEAK_FORCE", "O_REACHED_END", "observe_batch", "rhs", "step_batch",
           "step_batch_parallel", "step_one", "unrefined_substeps"]

# The parallel kernel's threads: numba's default OpenMP layer spin-waits for its peers, which on a 2-core machine
# with anything else running made the 1024-env vector env slower than the serial kernel (184k vs 295k env-steps/s,
# benchmarks/bench_env.py); the workqueue layer does not spin (423k in the same conditions). A user's own choice
# (NUMBA_THREADING_LAYER, a .numba_config.yaml, or numba.config set before this import) wins. The layer is
# process-wide and chosen at the first parallel launch; workqueue does not allow parallel kernels to run from
# several Python threads at once (one vector env per thread is fine with step_batch, parallel=False).
if numba.config.THREADING_LAYER == "default" and "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"


@njit(cache=True)
def rhs(y: np.ndarray, prm: np.ndarray, area_m2: float, active: float, dydt: np.ndarray) -> None:
    """Time derivative of the ODE block ``y[:N_ODE]`` for valve area ``area_m2`` [m^2] (Eqs. 4-7, 13-14, 17-18)."""
    kappa = prm[P_KAPPA]
    gas_r = prm[P_R]
    cv = gas_r / (kappa - 1.0)
    cp = cv + gas_r
    a = prm[P_AREA]
    u1, v1 = y[S_U1], y[S_V1]
    p1, p2, t1, t2, vol1, vol2 = gas_state(y, prm)
    # The parasitic leak (``P_LEAK_AREA``, 0 by default) is an orifice in parallel with the valve.
    q, t_up = mass_flow(area_m2 + prm[P_LEAK_AREA], p1, t1, p2, t2, kappa, gas_r, prm[P_CD], prm[P_RLAM])
    f_p = a * (p2 - p1)
    f_dist = disturbance_force(u1, v1, prm) + stop_force(u1, v1, prm)
    f_c = contact_force(y, prm, active)
    dv1 = (prm[P_F_EXT] - f_dist - f_p + f_c) / prm[P_MASS1]
    dvol1 = a * v1  # dV1/dt
    dvol2 = -a * v1  # dV2/dt
    m1 = max(y[S_M1], MASS_FLOOR_KG)
    m2 = max(y[S_M2], MASS_FLOOR_KG)
    # q > 0: bottom (2) -> top (1); the receiving chamber gets c_p T_up, the sending one loses c_p T_own.
    if q >= 0.0:
        dt1 = (q * (cp * t_up - cv * t1) - p1 * dvol1) / (cv * m1)
        dt2 = (-q * gas_r * t2 - p2 * dvol2) / (cv * m2)
    else:
        dt1 = (q * gas_r * t1 - p1 * dvol1) / (cv * m1)
        dt2 = (-q * (cp * t_up - cv * t2) - p2 * dvol2) / (cv * m2)
    dydt[S_U1] = v1
    dydt[S_V1] = dv1
    if active > 0.5:
        dydt[S_U2] = y[S_V2]
        dydt[S_V2] = -f_c / prm[P_MASS2]
    else:
        dydt[S_U2] = v1  # object II not yet arrived: its slot rides along, unused
        dydt[S_V2] = 0.0
    dydt[S_M1] = q
    dydt[S_M2] = -q
    dydt[S_T1] = dt1
    dydt[S_T2] = dt2
    dydt[S_W_DIST] = (f_dist - prm[P_F_EXT]) * v1
    dydt[S_W_CONTACT] = f_c * (y[S_V2] - y[S_V1])


@njit(cache=True)
def _rk4(y: np.ndarray, prm: np.ndarray, area_m2: float, active: float, h: float, k: np.ndarray, tmp: np.ndarray):
    rhs(y, prm, area_m2, active, k[0])
    for j in range(N_ODE):
        tmp[j] = y[j] + 0.5 * h * k[0, j]
    rhs(tmp, prm, area_m2, active, k[1])
    for j in range(N_ODE):
        tmp[j] = y[j] + 0.5 * h * k[1, j]
    rhs(tmp, prm, area_m2, active, k[2])
    for j in range(N_ODE):
        tmp[j] = y[j] + h * k[2, j]
    rhs(tmp, prm, area_m2, active, k[3])
    for j in range(N_ODE):
        y[j] += h / 6.0 * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j])


@njit(cache=True)
def _observe(y: np.ndarray, prm: np.ndarray, out: np.ndarray) -> float:
    """Forces at the current state into ``out``; returns the clipped normalised squared tracking error."""
    p1, p2, t1, t2, vol1, vol2 = gas_state(y, prm)
    active = y[S_SECOND_ACTIVE]
    f_p = prm[P_AREA] * (p2 - p1)
    f_dist = disturbance_force(y[S_U1], y[S_V1], prm)
    f_s = stop_force(y[S_U1], y[S_V1], prm)
    f_c = contact_force(y, prm, active)
    f_abs = f_p + f_dist + f_s  # Eq. (28), with the end stop
    f_opt = optimal_force(y[S_U1], y[S_V1], f_c, prm)
    out[O_FORCE_ABS] = f_abs
    out[O_FORCE_STOP] = f_s
    out[O_FORCE_PNEU] = f_p
    out[O_FORCE_OPT] = f_opt
    out[O_FORCE_CONTACT] = f_c
    out[O_ACCEL1] = (prm[P_F_EXT] - f_abs + f_c) / prm[P_MASS1]
    out[O_P1] = p1
    out[O_P2] = p2
    cap = prm[P_ERR_CAP]
    e = min(max((f_abs - f_opt) / prm[P_FREF], -cap), cap)
    return e * e


@njit(cache=True, inline="always")
def _arrives(y: np.ndarray, prm: np.ndarray, dt: float) -> bool:
    """Whether object II arrives within the coming control step of ``dt`` [s] (the step is split there)."""
    return y[S_SECOND_ACTIVE] < 0.5 and prm[P_T_CONTACT] < y[S_TIME] + dt and prm[P_MASS2] > 0.0


@njit(cache=True)
def unrefined_substeps(y: np.ndarray, prm: np.ndarray, area_m2: float, dt: float) -> int:
    """The sub-step count ``step_one`` starts the coming control step with (``substeps.substep_count``); the step
    used more (``O_N_SUBSTEPS``) only if the accuracy-driven refinement redid it."""
    return substep_count(y, prm, area_m2, dt, _arrives(y, prm, dt) or y[S_SECOND_ACTIVE] > 0.5)


@njit(cache=True)
def _integrate(y: np.ndarray, prm: np.ndarray, area_m2: float, dt: float, n: int, arrives: bool, out: np.ndarray,
               k: np.ndarray, tmp: np.ndarray) -> tuple[float, float, float, float, bool]:
    """RK4 over one control step ``dt`` [s] in ``n`` sub-steps (the step split at object II's arrival); returns
    ``(err_sum, elapsed, err_last, peak, reached_end)``: the trapezoidal integral of the tracking error, the time
    integrated [s], the last sub-step's error, the peak total force [N], whether an end of the cylinder stopped it."""
    t_contact = prm[P_T_CONTACT]
    t0 = y[S_TIME]
    t_end = t0 + dt
    end_pos = crush_position(prm)
    face = stop_face(prm)
    err_prev = _observe(y, prm, out)
    peak = out[O_FORCE_ABS]
    err_sum = 0.0
    elapsed = 0.0
    top_pos = top_position(prm)  # either end of the cylinder stops the integration
    reached_end = y[S_U1] >= end_pos or y[S_U1] <= top_pos
    # Two segments: up to the arrival of object II (if it arrives in this step), then the rest.
    seg_edges = (t0, t_end)
    if arrives:
        seg_edges = (t0, max(t_contact, t0))
    for seg in range(2):
        if reached_end:
            break
        if seg == 0:
            seg_len = seg_edges[1] - t0
        else:
            if arrives and y[S_SECOND_ACTIVE] < 0.5:
                y[S_SECOND_ACTIVE] = 1.0
                y[S_U2] = y[S_U1]  # object II touches object I at t_c with its own velocity
            seg_len = t_end - y[S_TIME]
        if seg_len <= 0.0:
            continue
        n_seg = max(1, int(math.ceil(n * seg_len / dt - 1e-9)))
        h = seg_len / n_seg
        for _ in range(n_seg):
            u_before = y[S_U1]
            ke_before = 0.5 * prm[P_MASS1] * y[S_V1] ** 2 + 0.5 * prm[P_MASS2] * y[S_V2] ** 2
            _rk4(y, prm, area_m2, y[S_SECOND_ACTIVE], h, k, tmp)
            y[S_TIME] += h
            if u_before < face <= y[S_U1]:  # arrival at the end stop (energy at the sub-step before the touch)
                y[S_STOP_KE] = max(y[S_STOP_KE], ke_before)
            err = _observe(y, prm, out)
            err_sum += 0.5 * (err + err_prev) * h
            elapsed += h
            err_prev = err
            peak = max(peak, out[O_FORCE_ABS])
            if y[S_U1] >= end_pos or y[S_U1] <= top_pos:
                reached_end = True
                break
    if reached_end and y[S_TIME] < t_end:
        y[S_TIME] = t_end  # frozen at the crushed stop (or the top end) for the rest of the step
    return err_sum, elapsed, err_prev, peak, reached_end


@njit(cache=True)
def step_one(state: np.ndarray, prm: np.ndarray, area_m2: float, dt: float, out: np.ndarray) -> None:
    """Advance one environment by one control step ``dt`` [s] at constant valve area ``area_m2`` [m^2].

    Writes the end-of-step forces, the mean clipped squared tracking error over the step (trapezoidal over
    the sub-steps), the peak total force over the sub-steps, and flags into ``out`` (layout ``O_*``).

    Accuracy-driven refinement (rows with an accuracy target ``P_EACC`` > 0, the env's): a step that ends with
    the energy balance off by more than the target is integrated again from its start with twice the sub-steps,
    at most ``REFINE_DOUBLINGS`` times, and no further once a doubling no longer lowers the step's own energy
    error (round-off; the integration before that doubling is kept). The first doubling may gain little where
    the step is not yet in RK4's asymptotic range (a stiff Hunt-Crossley contact: 1.4x from 1x to 2x, then 10x
    from 2x to 4x), so any gain continues. A step within the target is never redone, so its result is the one
    without refinement, bit for bit. An error older than the step is not undone: once an episode's balance is
    beyond the target, each later step is refined until its own error stops falling (at most 31x its cost).
    """
    k = np.empty((4, N_ODE))
    tmp = np.empty(N_ODE)
    y = state
    arrives = _arrives(y, prm, dt)
    n_need, n_legacy = substeps_needed(y, prm, area_m2, dt, arrives or y[S_SECOND_ACTIVE] > 0.5)
    n = max(min(n_need, substep_cap(dt)), min(n_legacy, substep_cap(dt)))  # ``substep_count``
    capped = n_need > n
    target = prm[P_EACC]
    start = np.empty(N_STATE)  # the state to integrate again from (only with a target)
    if target > 0.0:
        start[:] = y
    err_sum, elapsed, err_prev, peak, reached_end = _integrate(y, prm, area_m2, dt, n, arrives, out, k, tmp)
    if target > 0.0:
        r_start = energy_total(start, prm) - prm[P_E0]
        r_end = energy_total(y, prm) - prm[P_E0]
        own = abs(r_end - r_start)  # this step's own energy error
        best_y = np.empty(N_STATE)
        best_out = np.empty(out.shape[0])
        for _ in range(REFINE_DOUBLINGS):
            if abs(r_end) <= target:
                break
            best_y[:] = y  # the integration to keep if this doubling gains nothing
            best_out[:] = out
            best = (err_sum, elapsed, err_prev, peak, reached_end, r_end)
            n *= 2
            y[:] = start
            err_sum, elapsed, err_prev, peak, reached_end = _integrate(y, prm, area_m2, dt, n, arrives, out, k, tmp)
            r_end = energy_total(y, prm) - prm[P_E0]
            own_refined = abs(r_end - r_start)
            if not own_refined < own:  # no gain: round-off, more sub-steps would not help; keep the better one
                n //= 2
                y[:] = best_y
                out[:] = best_out
                err_sum, elapsed, err_prev, peak, reached_end, r_end = best
                break
            own = own_refined
    out[O_ERR2_MEAN] = err_sum / elapsed if elapsed > 0.0 else err_prev
    out[O_PEAK_FORCE] = peak
    out[O_KINETIC] = 0.5 * prm[P_MASS1] * y[S_V1] ** 2 + 0.5 * prm[P_MASS2] * y[S_V2] ** 2
    out[O_REACHED_END] = 1.0 if reached_end else 0.0
    out[O_N_SUBSTEPS] = n
    p1, p2, t1, t2, vol1, vol2 = gas_state(y, prm)
    out[O_GAS_ENERGY] = (p1 * vol1 + p2 * vol2) / (prm[P_KAPPA] - 1.0)
    q, t_up = mass_flow(area_m2 + prm[P_LEAK_AREA], p1, t1, p2, t2, prm[P_KAPPA], prm[P_R], prm[P_CD], prm[P_RLAM])
    out[O_MASS_FLOW] = q
    check(y, prm, capped, out)


@njit(cache=True)
def step_batch(state: np.ndarray, prm: np.ndarray, area_m2: np.ndarray, dt: float, out: np.ndarray) -> int:
    """``step_one`` over every row (serial; the single env and small batches); returns how many rows failed
    (``_row_failed``: non-finite, or refused by the physical guard)."""
    failed = 0
    for i in range(state.shape[0]):
        step_one(state[i], prm[i], area_m2[i], dt, out[i])
        failed += row_failed(state[i], out[i])
    return failed


@njit(cache=True, parallel=True)
def step_batch_parallel(state: np.ndarray, prm: np.ndarray, area_m2: np.ndarray, dt: float, out: np.ndarray) -> int:
    """``step_one`` over every row on all cores; per row bit-identical to ``step_batch`` (same return value)."""
    failed = 0
    for i in prange(state.shape[0]):
        step_one(state[i], prm[i], area_m2[i], dt, out[i])
        failed += row_failed(state[i], out[i])
    return failed


@njit(cache=True)
def observe_batch(state: np.ndarray, prm: np.ndarray, area_m2: np.ndarray, out: np.ndarray) -> None:
    """Forces and pressures at the current state (reset), layout ``O_*``; the per-step fields are neutral."""
    for i in range(state.shape[0]):
        y = state[i]
        _observe(y, prm[i], out[i])
        out[i, O_ERR2_MEAN] = 0.0
        out[i, O_PEAK_FORCE] = out[i, O_FORCE_ABS]
        out[i, O_KINETIC] = 0.5 * prm[i, P_MASS1] * y[S_V1] ** 2 + 0.5 * prm[i, P_MASS2] * y[S_V2] ** 2
        out[i, O_REACHED_END] = 0.0
        out[i, O_N_SUBSTEPS] = 0.0
        p1, p2, t1, t2, vol1, vol2 = gas_state(y, prm[i])
        out[i, O_GAS_ENERGY] = (p1 * vol1 + p2 * vol2) / (prm[i, P_KAPPA] - 1.0)
        out[i, O_MASS_FLOW] = 0.0
        out[i, O_GUARD] = 0.0
        out[i, O_ENERGY_RESIDUAL] = energy_total(y, prm[i]) - prm[i, P_E0]
