"""The state estimator: fuses every sensor through the nominal absorber model and predicts past the delay.

One compiled call per control decision (``estimate``) does, for each new sample (the observation's time stamp
says which control step it was taken at; a repeated stamp is no new sample):

1. **Valve** (``valve_observer.py``): the bank of replicas driven by the commands sent is scored against the
   measured opening; the best one is the valve's actual opening over the sampled step, its lag and dead time
   are identified, a stuck or weakened valve is detected.
2. **Gas** (``gas.py``): the nominal gas model (``kernel.step_one``, one control step from the previous estimate
   with that opening and the estimated leak) predicts the chambers' pressures and temperatures; each sensor
   corrects it through a two-state filter that also estimates its bias. The leak area follows from the
   bottom chamber's mass deficit.
3. **Motion** (``mechanics.py``): object I's displacement and velocity, the inverse mass ``mu``, the other
   forces' deceleration ``d`` and the motion sensors' biases, a linear Kalman filter driven by the estimated
   pneumatic force; its innovations are checked against their covariance (NIS) and a jump in the force
   balance (a second impact) re-opens the mass identification; during that collision's transient the velocity
   walks too (``EstimatorParams.transient_velocity_walk_m_s2`` times ``dt`` per sample), since the collision
   changes it faster than the estimate of the other forces follows.

Then **delay compensation**: from the latest sample the same nominal model runs forward to the decision time
through the commands still in flight (the sensor delay, read off the time stamps, plus the identified dead
time), with the replica's openings. The output (``est``, ``EST_*``) is the state a controller acts on: the
current displacement, velocity, deceleration ``-mu F - d``, pressures, temperatures, the valve's opening
now, the leak, the identified valve and its fault.

Why compiled code of our own: a decision must take well under 50 us (a 10 kHz valve loop); one Python-level
filter step of a general library (filterpy's UKF/EKF: numpy calls on small matrices, sigma points through a
Python model) costs 100-500 us, and the model here is the project's compiled kernel anyway.

Assumes: the nominal absorber (``AbsorberParams``: geometry, gas, the initial state at first contact), the valve
model of ``impact_gym.valve`` with a lag in the candidate range and the nominal rate, the sensor model of
``impact_gym.sensors`` (white noise, constant biases, a first-order accelerometer low-pass of the nominal time
constant, a delay of whole control periods), commands known exactly, one object pushing the piston (object II
only through the force balance ``d``). Fails (or degrades): biases beyond their prior bounds are learnt slowly;
while the pneumatic force is constant ``mu`` and ``d`` are not separable (only their sum matters to EPPC); right
after a second impact the deceleration is a few samples late (the change gate needs one large innovation);
an accelerometer low-pass far from nominal biases the deceleration during fast force changes; a valve
behaving outside the bank (see ``valve_observer.py``); pressures near the sensors' floor.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from impact_gym.physics.flow import mass_flow
from impact_gym.physics.forces import stop_force
from impact_gym.physics.gas import VOLUME_FLOOR_M3, chamber_volumes
from impact_gym.physics.kernel import N_OUT, step_one
from impact_gym.physics.params import (
    G_AREA,
    G_CD,
    G_KAPPA,
    G_R,
    G_RLAM,
    G_V1_0,
    G_V2_0,
    N_GAS,
    N_PARAMS,
    N_STATE,
    P_ERR_CAP,
    P_F_EXT,
    P_FREF,
    P_LEAK_AREA,
    P_MASS1,
    P_MASS2,
    P_T_CONTACT,
    S_M1,
    S_M2,
    S_T1,
    S_T2,
    S_TIME,
    S_U1,
    S_U2,
    S_V1,
    AbsorberParams,
    absorber_row,
    gas_model_constants,
)

from .gas import channel_update, leak_update
from .mechanics import N_X, X_BA, X_BU, X_BV, X_D, X_MU, X_U, X_V, X_Y, mech_predict, mech_update
from .params import EstimatorParams
from .valve_observer import (
    FAULT_MISMATCH,
    FAULT_NAMES,
    FAULT_NONE,
    FAULT_REDUCED,
    FAULT_STUCK,
    advance_opening,
    bank_update,
    candidate_bank,
    command_at,
    refined_tau,
)

# Constants ``cfg`` (built once): the nominal gas model's constants first (``params.gas_model_constants``, layout
# ``G_*``), then the estimator's.
K_AREA, K_V1, K_V2, K_KAPPA, K_R, K_CD, K_RLAM = G_AREA, G_V1_0, G_V2_0, G_KAPPA, G_R, G_CD, G_RLAM
(K_DT, K_P0, K_T0, K_AMAX, K_MU0, K_MU0_VAR, K_D0_VAR, K_V0_VAR, K_ALPHA, K_MU_WALK, K_D_WALK, K_GAS_REL, K_GATE,
 K_FAULT_THR, K_FAULT_STEPS, K_MU_MIN, K_LEAK_PRIOR_VAR, K_V_WALK) = range(N_GAS, N_GAS + 18)
N_K = K_V_WALK + 1
# Scalars ``s`` of the running estimate.
E_J, E_N, E_FAULT, E_FAULT_COUNT, E_STUCK, E_AMAX_EFF, E_XF, E_BEST, E_F_PREV = 0, 1, 2, 3, 4, 5, 6, 7, 8
E_LEAK, E_LEAK_STD, E_Q1_PREV, E_I1, E_IV, E_NIS, E_CHANGED, E_AV_BIAS, E_NIS_GAS, E_N_SAMPLES = (
    9, 10, 11, 12, 13, 14, 15, 16, 17, 18)
E_NIS_SUM, E_M2_0, E_LEAK_ACC = 19, 20, 21  # E_LEAK_ACC, E_LEAK_ACC + 1: the leak's least-squares sums
E_FORGET = 23  # samples left of re-identifying the mass after a change
N_E = 24
#: Samples of a collision's transient after a detected change (2.5 ms at 0.1 ms: a contact spring-damper of the
#: default randomisation, 1e6 N/m with 1500-5000 N s/m on 1-3 kg, has settled by then).
FORGET_SAMPLES = 25
TRANSIENT_WALK_M_S2 = 30.0  # random walk of d per sample during the transient [m/s^2]: d follows the contact force
# Output ``est``: the state at the decision time (SI units).
(EST_U, EST_V, EST_A, EST_P1, EST_P2, EST_T1, EST_T2, EST_VALVE, EST_LEAK, EST_MU, EST_D, EST_TAU, EST_DEAD,
 EST_FAULT, EST_AMAX, EST_RATE, EST_DELAY, EST_NIS, EST_BA, EST_BU, EST_BV, EST_LEAK_STD) = range(22)
N_EST = 22
HISTORY = 256  # ring buffer of commands (decisions)
GAS_CHANNELS = 4  # p1, p2, T1, T2 (OBS_FIELDS 3..6)
#: Names of the ``est`` entries (``StateEstimator.estimate_dict``).
EST_NAMES = ("displacement_m", "velocity_m_s", "acceleration_m_s2", "pressure_top_pa", "pressure_bottom_pa",
             "temperature_top_k", "temperature_bottom_k", "valve_opening_m2", "leak_area_m2", "inverse_mass_per_kg",
             "other_deceleration_m_s2", "valve_tau_s", "valve_dead_steps", "valve_fault", "valve_max_opening_m2",
             "valve_rate_m2_s", "sensor_delay_steps", "nis", "bias_acceleration_m_s2", "bias_displacement_m",
             "bias_velocity_m_s", "leak_area_std_m2")


@njit(cache=True)
def _set_prm(prm: np.ndarray, x: np.ndarray, f: float, leak: float, mu_min: float) -> None:
    """The kernel row of the estimated single-object model: mass ``1 / mu``, a constant force giving ``a``.

    ``f``: the absorber's force on object I now [N] (pneumatic and end stop, ``_absorber_force``)."""
    mu = max(x[X_MU], mu_min)
    m = 1.0 / mu
    prm[P_MASS1] = m
    prm[P_F_EXT] = m * (-x[X_MU] * f - x[X_D]) + f  # (F_ext - F) / M is the estimated acceleration now
    prm[P_LEAK_AREA] = leak


@njit(cache=True, inline="always")
def _absorber_force(p1: float, p2: float, u: float, v: float, prm: np.ndarray, cfg: np.ndarray) -> float:
    """The absorber's force on object I [N]: pneumatic ``A (p2 - p1)`` and the end stop's (env -v1, nominal law)."""
    return cfg[K_AREA] * (p2 - p1) + stop_force(u, v, prm)


@njit(cache=True, inline="always")
def _volumes(u: float, cfg: np.ndarray) -> tuple[float, float]:
    """The chambers' volumes [m^3] at the displacement ``u`` [m] (``gas.chamber_volumes``, the kernel's floors)."""
    return chamber_volumes(u, cfg[K_AREA], cfg[K_V1], cfg[K_V2], VOLUME_FLOOR_M3, VOLUME_FLOOR_M3)


@njit(cache=True)
def _set_state(state: np.ndarray, u: float, v: float, g: np.ndarray, t: float, cfg: np.ndarray) -> None:
    """Kernel state from the estimates (gas masses from ``p V = m R T``)."""
    state[S_U1] = u
    state[S_V1] = v
    state[S_U2] = u
    vol1, vol2 = _volumes(u, cfg)
    state[S_T1] = max(g[2, 0], 1.0)
    state[S_T2] = max(g[3, 0], 1.0)
    state[S_M1] = max(g[0, 0], 1.0) * vol1 / (cfg[K_R] * state[S_T1])
    state[S_M2] = max(g[1, 0], 1.0) * vol2 / (cfg[K_R] * state[S_T2])
    state[S_TIME] = t


@njit(cache=True)
def _unit_flow(g: np.ndarray, cfg: np.ndarray) -> float:
    q, _ = mass_flow(1.0, max(g[0, 0], 1.0), max(g[2, 0], 1.0), max(g[1, 0], 1.0), max(g[3, 0], 1.0),
                     cfg[K_KAPPA], cfg[K_R], cfg[K_CD], cfg[K_RLAM])
    return q


@njit(cache=True)
def _initialise(z: np.ndarray, s: np.ndarray, x: np.ndarray, p: np.ndarray, g: np.ndarray, gp: np.ndarray,
                cfg: np.ndarray, rvar: np.ndarray, bvar: np.ndarray, state: np.ndarray, ph: np.ndarray) -> None:
    """The estimate at first contact (sample 0): nominal gas at rest, u = 0, the reset measurement."""
    x[:] = 0.0
    p[:, :] = 0.0
    x[X_V] = z[1]
    x[X_MU] = cfg[K_MU0]
    x[X_Y] = 0.0
    p[X_V, X_V] = cfg[K_V0_VAR]
    p[X_MU, X_MU] = cfg[K_MU0_VAR]
    p[X_D, X_D] = cfg[K_D0_VAR]
    p[X_Y, X_Y] = cfg[K_D0_VAR]  # at t = 0, F = 0: y = a = -d exactly
    p[X_Y, X_D] = -cfg[K_D0_VAR]
    p[X_D, X_Y] = -cfg[K_D0_VAR]
    p[X_BA, X_BA] = bvar[2] + 1e-12
    p[X_BU, X_BU] = bvar[0] + 1e-18
    p[X_BV, X_BV] = bvar[1] + 1e-12
    nis, _ = mech_update(x, p, z[0], z[1], z[2], rvar, 1e300, 0.0, False, False, cfg[K_MU_MIN], cfg[K_ALPHA], ph)
    for c in range(GAS_CHANNELS):
        nominal = cfg[K_P0] if c < 2 else cfg[K_T0]
        g[c, 0] = nominal
        g[c, 1] = 0.0
        gp[c, :, :] = 0.0
        gp[c, 1, 1] = bvar[3 if c < 2 else 4] + 1e-12
        channel_update(g, gp, c, nominal, 0.0, z[3 + c], rvar[3 if c < 2 else 4])
    s[:] = 0.0
    s[E_J] = 0.0
    s[E_FAULT] = FAULT_NONE
    s[E_AMAX_EFF] = cfg[K_AMAX]
    s[E_NIS] = nis
    s[E_NIS_SUM] = nis
    s[E_N_SAMPLES] = 1.0
    s[E_F_PREV] = cfg[K_AREA] * (g[1, 0] - g[0, 0])  # u = 0: the end stop is far
    s[E_M2_0] = cfg[K_P0] * cfg[K_V2] / (cfg[K_R] * cfg[K_T0])
    _set_state(state, x[X_U], x[X_V], g, 0.0, cfg)


@njit(cache=True)
def _valve_sample(j: int, z_area: float, s: np.ndarray, cmd: np.ndarray, cand: np.ndarray, xo: np.ndarray,
                  score: np.ndarray, rmean: np.ndarray, means: np.ndarray, mhist: np.ndarray,
                  cfg: np.ndarray) -> float:
    """Valve step of sample ``j``: bank, faults; returns the estimated mean opening over step ``j`` [m^2]."""
    best = bank_update(j, z_area, cmd, cand, xo, score, rmean, means, cfg[K_DT])
    s[E_BEST] = best
    nh = mhist.shape[0]
    mhist[j % nh] = z_area
    fault = int(s[E_FAULT])
    steps = int(cfg[K_FAULT_STEPS])
    thr = cfg[K_FAULT_THR]
    if fault == FAULT_NONE:
        r = z_area - means[best] - rmean[best]
        s[E_FAULT_COUNT] = s[E_FAULT_COUNT] + 1.0 if abs(r) > thr else 0.0
        if s[E_FAULT_COUNT] >= steps and j > steps:
            bias = rmean[best]
            s[E_AV_BIAS] = bias
            lo, hi, tot = 1e300, -1e300, 0.0
            for k in range(steps):
                m = mhist[(j - k) % nh]
                lo, hi, tot = min(lo, m), max(hi, m), tot + m
            # stuck: the measured opening stayed put while the replica says the valve had to move
            moved = abs(means[best] - (tot / steps - bias)) > 2.0 * thr
            if hi - lo < thr and moved:
                fault = FAULT_STUCK
                s[E_STUCK] = max(tot / steps - bias, 0.0)
            elif r < 0.0:
                fault = FAULT_REDUCED
                s[E_AMAX_EFF] = max(hi - bias, 0.0)
                s[E_XF] = max(z_area - bias, 0.0)
            else:
                fault = FAULT_MISMATCH
            s[E_FAULT] = fault
        else:
            return means[best]
    bias = s[E_AV_BIAS]
    measured = max(z_area - bias, 0.0)
    if fault == FAULT_STUCK:
        return s[E_STUCK]
    if fault == FAULT_REDUCED:
        s[E_AMAX_EFF] = max(s[E_AMAX_EFF], measured)
        target = min(max(command_at(cmd, j - 1 - int(cand[best, 2])), 0.0), s[E_AMAX_EFF])
        x_end, _ = advance_opening(s[E_XF], target, cand[best, 0], cand[best, 1], cfg[K_DT])
        s[E_XF] = 0.5 * (x_end + measured)  # the measured opening corrects the clipped replica
    return measured


@njit(cache=True)
def _sample(j: int, z: np.ndarray, s: np.ndarray, x: np.ndarray, p: np.ndarray, g: np.ndarray, gp: np.ndarray,
            cmd: np.ndarray, cand: np.ndarray, xo: np.ndarray, score: np.ndarray, rmean: np.ndarray,
            means: np.ndarray, mhist: np.ndarray, state: np.ndarray, prm: np.ndarray, out: np.ndarray,
            cfg: np.ndarray, rvar: np.ndarray, q: np.ndarray, phi: np.ndarray, tmp: np.ndarray,
            ph: np.ndarray) -> None:
    """Fuse sample ``j`` (the measurement ``z`` taken at the end of control step ``j``)."""
    dt = cfg[K_DT]
    area_j = _valve_sample(j, z[7], s, cmd, cand, xo, score, rmean, means, mhist, cfg)
    # Gas: the nominal model over step j from the previous estimate, then the sensors.
    _set_prm(prm, x, s[E_F_PREV], s[E_LEAK], cfg[K_MU_MIN])
    step_one(state, prm, area_j, dt, out)
    vol1, vol2 = _volumes(state[S_U1], cfg)
    p1 = state[S_M1] * cfg[K_R] * state[S_T1] / vol1
    p2 = state[S_M2] * cfg[K_R] * state[S_T2] / vol2
    rel = cfg[K_GAS_REL]
    nis_gas = 0.0
    for c in range(GAS_CHANNELS):
        predicted = (p1, p2, state[S_T1], state[S_T2])[c]
        nis_gas += channel_update(g, gp, c, predicted, (rel * predicted) ** 2, z[3 + c], rvar[3 if c < 2 else 4])
    s[E_NIS_GAS] = nis_gas
    f1 = _absorber_force(g[0, 0], g[1, 0], state[S_U1], state[S_V1], prm, cfg)  # at the kernel's predicted motion
    # Motion, driven by the estimated pneumatic force.
    mu_scale = max(x[X_MU], cfg[K_MU_MIN])
    q[:] = 0.0
    q[X_U] = 1e-18
    q[X_V] = (cfg[K_V_WALK] * dt) ** 2 if s[E_FORGET] > 1.0 else 1e-10  # a collision moves v too
    q[X_MU] = (cfg[K_MU_WALK] * mu_scale) ** 2
    q[X_D] = (TRANSIENT_WALK_M_S2 if s[E_FORGET] > 1.0 else cfg[K_D_WALK]) ** 2
    q[X_Y] = 1e-12  # y follows the model: an innovation moves mu, d or the bias, so -mu F - d is the estimate
    mech_predict(x, p, s[E_F_PREV], f1, dt, cfg[K_ALPHA], q, phi, tmp)
    transient = s[E_FORGET] > 1.0
    release = s[E_FORGET] == 1.0
    nis, changed = mech_update(x, p, z[0], z[1], z[2], rvar, cfg[K_GATE], (0.5 * mu_scale) ** 2, transient,
                               release, cfg[K_MU_MIN], cfg[K_ALPHA], ph)
    s[E_FORGET] = FORGET_SAMPLES + 1.0 if changed else max(s[E_FORGET] - 1.0, 0.0)
    s[E_NIS] = nis
    s[E_NIS_SUM] += nis
    s[E_N_SAMPLES] += 1.0
    s[E_CHANGED] = 1.0 if changed else 0.0
    s[E_F_PREV] = f1
    # Leak: the bottom chamber's mass deficit against the flow through the identified valve.
    q1 = _unit_flow(g, cfg)
    flow = 0.5 * (q1 + s[E_Q1_PREV]) * dt
    s[E_Q1_PREV] = q1
    s[E_I1] += flow
    s[E_IV] += area_j * flow
    p2_meas = max(z[4] - g[1, 1], 1.0)
    m2 = p2_meas * vol2 / (cfg[K_R] * max(g[3, 0], 1.0))
    var_m2 = m2 * m2 * (rvar[3] / (p2_meas * p2_meas) + gp[3, 0, 0] / max(g[3, 0], 1.0) ** 2 + 1e-6)
    s[E_LEAK], s[E_LEAK_STD] = leak_update(s[E_LEAK_ACC:E_LEAK_ACC + 2], s[E_M2_0] - m2, s[E_IV], s[E_I1], var_m2,
                                           cfg[K_LEAK_PRIOR_VAR])
    _set_state(state, x[X_U], x[X_V], g, j * dt, cfg)


@njit(cache=True)
def estimate(z: np.ndarray, s: np.ndarray, x: np.ndarray, p: np.ndarray, g: np.ndarray, gp: np.ndarray,
             cmd: np.ndarray, cand: np.ndarray, xo: np.ndarray, score: np.ndarray, rmean: np.ndarray,
             means: np.ndarray, mhist: np.ndarray, state: np.ndarray, work: np.ndarray, prm: np.ndarray,
             out: np.ndarray, cfg: np.ndarray, rvar: np.ndarray, bvar: np.ndarray, q: np.ndarray,
             phi: np.ndarray, tmp: np.ndarray, ph: np.ndarray, est: np.ndarray) -> None:
    """One decision's estimate from the raw SI observation ``z`` (``OBS_FIELDS`` order) into ``est``.

    ``s[E_N]`` is the index of this decision (0 at the first contact); the caller records the command it sends
    with ``record_command``.
    """
    dt = cfg[K_DT]
    j_obs = int(math.floor(z[8] / dt + 0.5))
    if j_obs < s[E_J]:  # the clock restarted: a new episode that nobody announced
        s[E_J] = -1.0
        s[E_N] = 0.0
    n = int(s[E_N])
    if n == 0 or s[E_J] < 0.0:
        _initialise(z, s, x, p, g, gp, cfg, rvar, bvar, state, ph)
        xo[:] = 0.0
        score[:] = 0.0
        rmean[:] = 0.0
        mhist[:] = 0.0
    j = int(s[E_J])
    while j < j_obs:
        j += 1
        _sample(j, z, s, x, p, g, gp, cmd, cand, xo, score, rmean, means, mhist, state, prm, out, cfg, rvar, q,
                phi, tmp, ph)
        s[E_J] = j
    best = int(s[E_BEST])
    tau = refined_tau(best, cand, score)
    rate = cand[best, 1]
    dead = int(cand[best, 2])
    fault = int(s[E_FAULT])
    # Delay compensation: the model forward through the commands in flight to decision n (+ the dead time).
    work[:] = state
    _set_prm(prm, x, s[E_F_PREV], s[E_LEAK], cfg[K_MU_MIN])
    xv = xo[best] if fault != FAULT_REDUCED else s[E_XF]
    if fault == FAULT_STUCK:
        xv = s[E_STUCK]
    for i in range(j, n + dead):
        if fault == FAULT_STUCK:
            mean = xv
        else:
            target = max(command_at(cmd, i - dead), 0.0)
            if fault == FAULT_REDUCED:
                target = min(target, s[E_AMAX_EFF])
            xv, mean = advance_opening(xv, target, tau, rate, dt)
        step_one(work, prm, mean, dt, out)
    vol1, vol2 = _volumes(work[S_U1], cfg)
    p1 = work[S_M1] * cfg[K_R] * work[S_T1] / vol1
    p2 = work[S_M2] * cfg[K_R] * work[S_T2] / vol2
    f = _absorber_force(p1, p2, work[S_U1], work[S_V1], prm, cfg)
    est[EST_U] = work[S_U1]
    est[EST_V] = work[S_V1]
    est[EST_A] = -x[X_MU] * f - x[X_D]
    est[EST_P1] = p1
    est[EST_P2] = p2
    est[EST_T1] = work[S_T1]
    est[EST_T2] = work[S_T2]
    est[EST_VALVE] = xv
    est[EST_LEAK] = s[E_LEAK]
    est[EST_MU] = x[X_MU]
    est[EST_D] = x[X_D]
    est[EST_TAU] = tau
    est[EST_DEAD] = dead
    est[EST_FAULT] = fault
    est[EST_AMAX] = s[E_AMAX_EFF] if fault == FAULT_REDUCED else (xv if fault == FAULT_STUCK else cfg[K_AMAX])
    est[EST_RATE] = rate
    est[EST_DELAY] = n - j_obs
    est[EST_NIS] = s[E_NIS]
    est[EST_BA] = x[X_BA]
    est[EST_BU] = x[X_BU]
    est[EST_BV] = x[X_BV]
    est[EST_LEAK_STD] = s[E_LEAK_STD]


@njit(cache=True)
def record_command(s: np.ndarray, cmd: np.ndarray, area_m2: float) -> None:
    """The command of the current decision; advances the decision counter."""
    n = int(s[E_N])
    cmd[n % cmd.shape[0]] = area_m2
    s[E_N] = n + 1


class StateEstimator:
    """The estimator of one absorber (module docstring): ``update(obs_si) -> est``, ``command(area)`` after it.

    ``params``: ``EstimatorParams`` (the nominal sensors and valve); ``absorber``: the nominal absorber;
    ``valve_area_max_m2`` and ``control_period_s`` those of the env.
    """

    def __init__(self, params: EstimatorParams, absorber: AbsorberParams | None, valve_area_max_m2: float,
                 control_period_s: float) -> None:
        if not isinstance(params, EstimatorParams):
            raise ValueError(f"params must be an EstimatorParams, got {type(params).__name__}")
        if not (valve_area_max_m2 > 0.0 and math.isfinite(valve_area_max_m2)):
            raise ValueError(f"valve_area_max_m2 must be > 0 m^2, got {valve_area_max_m2!r}")
        if not (control_period_s > 0.0 and math.isfinite(control_period_s)):
            raise ValueError(f"control_period_s must be > 0 s, got {control_period_s!r}")
        ab = absorber if absorber is not None else AbsorberParams()
        self.params = params
        self.absorber = ab
        dt = float(control_period_s)
        cfg = np.zeros(N_K)
        cfg[K_DT] = dt
        cfg[:N_GAS] = gas_model_constants(ab)
        cfg[K_P0] = ab.pressure0_pa
        cfg[K_T0] = ab.temperature0_k
        cfg[K_AMAX] = valve_area_max_m2
        cfg[K_MU0] = 1.0 / params.prior_mass_kg
        cfg[K_MU0_VAR] = (params.prior_mass_rel_std / params.prior_mass_kg) ** 2
        cfg[K_D0_VAR] = 100.0**2
        cfg[K_V0_VAR] = 10.0**2
        tau_a = params.accel_filter_tau_s
        cfg[K_ALPHA] = 1.0 - math.exp(-dt / tau_a) if tau_a > 0.0 else 1.0
        cfg[K_MU_WALK] = params.mass_walk_rel_std
        cfg[K_D_WALK] = params.decel_walk_std_m_s2
        cfg[K_GAS_REL] = params.gas_process_rel_std
        cfg[K_GATE] = params.change_gate
        cfg[K_V_WALK] = params.transient_velocity_walk_m_s2
        self.rvar = params.measurement_variances()
        cfg[K_FAULT_THR] = max(params.fault_threshold_m2, 5.0 * math.sqrt(self.rvar[5]))
        cfg[K_FAULT_STEPS] = params.fault_steps
        cfg[K_MU_MIN] = 1e-3
        cfg[K_LEAK_PRIOR_VAR] = (1e-6) ** 2
        self.cfg = cfg
        self.bvar = params.bias_variances()
        self.cand = candidate_bank(params.valve_tau_range_s, params.valve_full_stroke_range_s,
                                   params.valve_max_dead_steps, valve_area_max_m2)
        nc = self.cand.shape[0]
        self.s = np.zeros(N_E)
        self.x = np.zeros(N_X)
        self.p = np.zeros((N_X, N_X))
        self.g = np.zeros((GAS_CHANNELS, 2))
        self.gp = np.zeros((GAS_CHANNELS, 2, 2))
        self.cmd = np.zeros(HISTORY)
        self.xo = np.zeros(nc)
        self.score = np.zeros(nc)
        self.rmean = np.zeros(nc)
        self.means = np.zeros(nc)
        self.mhist = np.zeros(16)
        self.state = np.zeros(N_STATE)
        self.work = np.zeros(N_STATE)
        row = absorber_row(ab)
        row[P_MASS2] = 0.0
        row[P_T_CONTACT] = math.inf
        row[P_FREF] = 1.0
        row[P_ERR_CAP] = 10.0
        self.prm = row
        assert row.shape[0] == N_PARAMS
        self.out = np.zeros(N_OUT)
        self.q = np.zeros(N_X)
        self.phi = np.zeros((N_X, N_X))
        self.tmp = np.zeros((N_X, N_X))
        self.ph = np.zeros(N_X)
        self.est = np.zeros(N_EST)
        self.reset()

    def reset(self) -> None:
        """A new episode: the next ``update`` is the first contact's sample."""
        self.s[:] = 0.0
        self.s[E_J] = -1.0

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """Everything ``estimate`` takes after the observation, in its order (for compiled callers)."""
        return (self.s, self.x, self.p, self.g, self.gp, self.cmd, self.cand, self.xo, self.score, self.rmean,
                self.means, self.mhist, self.state, self.work, self.prm, self.out, self.cfg, self.rvar, self.bvar,
                self.q, self.phi, self.tmp, self.ph, self.est)

    def update(self, z_si: np.ndarray) -> np.ndarray:
        """The estimate at this decision (``est``, ``EST_*``) from the raw observation in SI units (9 values)."""
        estimate(np.ascontiguousarray(z_si, dtype=np.float64), *self.arrays)
        return self.est

    def command(self, area_m2: float) -> None:
        """Record the valve command sent at this decision [m^2] (the valve replicas and the prediction use it)."""
        record_command(self.s, self.cmd, float(area_m2))

    def estimate_dict(self) -> dict[str, Any]:
        """The last estimate by name (``EST_NAMES``); ``valve_fault`` as its name."""
        d: dict[str, Any] = {k: float(v) for k, v in zip(EST_NAMES, self.est, strict=True)}
        d["valve_fault"] = FAULT_NAMES[int(self.est[EST_FAULT])]
        d["mean_nis"] = float(self.s[E_NIS_SUM] / max(self.s[E_N_SAMPLES], 1.0))
        return d
