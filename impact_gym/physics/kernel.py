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
Pressures follow from the equation of state ``p = m R T / V`` (Eq. 1) with ``V1 = V1_0 + A u1``,
``V2 = V2_0 - A u1`` (Eq. 52).

Forces on object I: pneumatic ``F_p = A (p2 - p1)``; disturbance ``F_dist = k u1 + c v1 + F_fric tanh(v1 / v_eps)``
(Coulomb friction smoothed over ``v_eps`` = 1 mm/s so the right-hand side stays Lipschitz); the end stop at
``d_s = d - end_margin`` (``stop_face``), a Hunt-Crossley law ``F_s = delta^1.5 (k_s + c_s d(delta)/dt)`` for
``delta = u1 - d_s > 0``, never pulling (``hunt_crossley``, parameters in ``params.py``); the external force
``F_ext`` pushing the object into the absorber; and the contact force of object II, a unilateral
spring-damper ``F_c = max(0, k_c delta + c_c d(delta)/dt)`` for overlap ``delta = u2 - u1 > 0`` (it never pulls),
or, with ``P_BONDED`` (``Scenario.contact_bonded``), ``k_c delta + c_c d(delta)/dt`` of either sign once object
II has arrived (the objects stay joined; ``F_c`` and with it Eq. (29)'s ``F_opt`` can then be negative).

The absorber's force is ``F_abs = F_p + F_dist + F_s`` (Eq. 28 with the stop: a bottoming-out shows in it as the
spike it is on a real absorber). The stop's work is accumulated with the disturbance's (``S_W_DIST``), and the
largest kinetic energy of the objects on arriving at the stop is kept in ``S_STOP_KE`` (the bottom-out test).

Integration: classic RK4 with sub-steps inside each control step. The sub-step count comes from the
stiffness, not from trial: the fastest mode is pressure equalisation through the valve, rate
``kappa R T_up G (1/V1 + 1/V2)`` with ``G`` the laminar conductance (``flow.laminar_conductance``), largest for a
wide valve and a small chamber; the gas spring ``sqrt(kappa A^2 (p1/V1 + p2/V2) / M1)`` and the contact
``sqrt(k_c / mu)``, ``c_c / mu`` are the others. RK4 is stable for rate times step below about 2.8; we keep it
below ``STABILITY_NUMBER`` = 1 for accuracy and never exceed ``MAX_SUBSTEP_S``. When the end stop can be
reached within the step its rate ``sqrt(1.5 k_s delta_max^0.5 / M_I)`` is kept below ``STOP_STABILITY_NUMBER``
= 0.1 (some 30 sub-steps per half period of the stop's spike, so its peak is sampled within 0.13 %) and its
damping rate ``c_s delta_max^1.5 / M_I`` below 1. The rates are evaluated at the
start of the step with the bottom volume the piston will leave at its end, so the bound also holds as the
bottom chamber vanishes at the stroke end. The arrival of object II is an event: the step is split there.

Nothing here produces NaN or inf for any valve signal: volumes, masses and temperatures are floored before
they divide, pressure ratios are clipped to [0, 1], and the integration stops where the stop would be crushed
(``crush_position``, 80 % of the gas gap behind its face) and at the top end of the cylinder (``top_position``;
no sub-step carries the piston more than a quarter of the end margin near either).

Nor finite garbage: every control step ends with the physical guard (``_guard``): positive gas masses and
temperatures, the energy balance of Eq. (21) (``energy_total`` against its initial value ``P_E0``, within
``P_ETOL``), and no state that needed more sub-steps than ``substep_cap``. ``step_batch`` returns how many rows
failed it (or are not finite) and the env refuses the step. The scenarios the env accepts are those whose rates
the sub-steps resolve (``impact_gym.envelope``, docs/envelope.md); inside them the guard fired on 1 of
5000 fuzzed episodes (a very stiff Hunt-Crossley contact), and refused that step rather than return it.
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
from numba import njit, prange

from .flow import laminar_conductance, mass_flow
from .params import (
    N_ODE,
    P_AREA,
    P_BONDED,
    P_C_CONTACT,
    P_CD,
    P_CONTACT_EXP,
    P_DAMP,
    P_E0,
    P_END,
    P_ERR_CAP,
    P_ETOL,
    P_F_EXT,
    P_FREF,
    P_FRICTION,
    P_K_CONTACT,
    P_KAPPA,
    P_LEAK_AREA,
    P_MASS1,
    P_MASS2,
    P_R,
    P_RLAM,
    P_STIFF,
    P_STOP_C,
    P_STOP_K,
    P_STROKE,
    P_T_CONTACT,
    P_VOL1_0,
    P_VOL2_0,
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

# The parallel kernel's threads: numba's default OpenMP layer spin-waits for its peers, which on a 2-core machine
# with anything else running made the 1024-env vector env slower than the serial kernel (184k vs 295k env-steps/s,
# benchmarks/bench_env.py); the workqueue layer does not spin (423k in the same conditions). A user's own choice
# (NUMBA_THREADING_LAYER, a .numba_config.yaml, or numba.config set before this import) wins. The layer is
# process-wide and chosen at the first parallel launch; workqueue does not allow parallel kernels to run from
# several Python threads at once (one vector env per thread is fine with step_batch, parallel=False).
if numba.config.THREADING_LAYER == "default" and "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

STABILITY_NUMBER = 1.0  # largest rate * sub-step kept (RK4 is stable below ~2.8)
STOP_STABILITY_NUMBER = 0.1  # largest end-stop frequency * sub-step: its spike's peak sampled within 0.13 %
STOP_EXPONENT = 1.5  # the end stop's Hunt-Crossley exponent (an elastomer stiffening as it is compressed)
CRUSH_FRACTION = 0.8  # the stop is crushed at this fraction of its gas gap (the bottom chamber keeps the rest)
TOP_MARGIN_FRACTION = 0.125  # the top end: the top chamber down to this fraction of the gap (0.25 mm)
REMAINING_FLOOR_FRACTION = 1e-3  # Eq. (29)'s d - u is floored at this fraction of the gas gap (2 um)
MAX_SUBSTEP_S = 2.5e-5  # accuracy bound on the sub-step [s]
MAX_SUBSTEPS = 2000  # per control step; the rate bound needs far fewer in any state the env can reach
# The cap scales with the control period, up to dt / MIN_SUBSTEP_S sub-steps: a fixed 2000 would let RK4
# diverge for control periods above ~1 ms, which EnvConfig accepts up to 10 ms (2000 for dt <= 0.1 ms).
MIN_SUBSTEP_S = 5e-8
FRICTION_VELOCITY_M_S = 1e-3  # Coulomb friction smoothing velocity [m/s]
VOLUME_FLOOR_M3 = 1e-12  # floors keep every division finite
MASS_FLOOR_KG = 1e-15
TEMPERATURE_FLOOR_K = 1.0

# Output row of ``step_batch`` (one float64 row per environment), read by the env and the harness.
O_FORCE_ABS, O_FORCE_PNEU, O_FORCE_OPT, O_FORCE_CONTACT = 0, 1, 2, 3
O_ACCEL1, O_ERR2_MEAN, O_PEAK_FORCE, O_KINETIC = 4, 5, 6, 7
O_REACHED_END, O_N_SUBSTEPS, O_P1, O_P2 = 8, 9, 10, 11
O_GAS_ENERGY, O_MASS_FLOW, O_FORCE_STOP = 12, 13, 14
O_GUARD, O_ENERGY_RESIDUAL = 15, 16  # the physical guard's verdict (bits ``GUARD_*``, 0: sound), E - E0 [J]
N_OUT = 17

# The physical guard (``_guard``), evaluated at the end of every control step. A finite state can still be
# garbage (RK4 past its stability limit diverges without overflowing: -1.3e9 K, 1.9e10 J out of a 0.005 J
# impact), so besides finiteness the step is refused (the env raises ``simulator.PhysicsGuardError``) when:
GUARD_SUBSTEP_CAP = 1  # the state needed more sub-steps than ``substep_cap`` (RK4 would run past its bound)
GUARD_NEGATIVE_GAS = 2  # a gas mass or temperature is at or below its floor (the floors would hide it)
GUARD_ENERGY = 4  # the total energy (``energy_total``) departs from its initial value by more than ``P_ETOL``
# ``P_ETOL`` = ENERGY_TOLERANCE * (E_imp + |F_ext| L) + GAS_ENERGY_TOLERANCE * U_gas0, and for the unilateral
# linear contact RECONTACT_TOLERANCE * z^2 (E_imp + |F_ext| L) (``simulator.energy_tolerance_j``). Measured on
# valid episodes (docs/envelope.md): at most 3.4e-5 of E_imp + |F_ext| L over the paper presets and 1000 draws of
# the default randomization (a re-contact of the unilateral linear contact inside a sub-step, where its force
# jumps from 0 to c_c v), about 1e-4 at the edges of the envelope, up to 0.03 z^2 for such a re-contact
# (1.8e-3 at the contact damping's bound, z = c_c 25 us / mu = 0.25: a light object thrown back into a heavy one),
# and 4.4e-8 of the gas's internal energy for impacts of millijoules with a slammed valve. The tolerances leave
# a factor of 7 and more above that; garbage (a 4 % or 49 % energy error of a too stiff disturbance, 1e10 J) is
# far beyond.
ENERGY_TOLERANCE = 1e-3
GAS_ENERGY_TOLERANCE = 1e-6
RECONTACT_TOLERANCE = 0.2


@njit(cache=True, inline="always")
def _volumes(u1: float, prm: np.ndarray) -> tuple[float, float]:
    a = prm[P_AREA]
    return max(prm[P_VOL1_0] + a * u1, VOLUME_FLOOR_M3), max(prm[P_VOL2_0] - a * u1, VOLUME_FLOOR_M3)


@njit(cache=True, inline="always")
def gas_state(y: np.ndarray, prm: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """Pressures [Pa], temperatures [K] and volumes [m^3] of both chambers: (p1, p2, T1, T2, V1, V2)."""
    v1_m3, v2_m3 = _volumes(y[S_U1], prm)
    t1 = max(y[S_T1], TEMPERATURE_FLOOR_K)
    t2 = max(y[S_T2], TEMPERATURE_FLOOR_K)
    gas_r = prm[P_R]
    p1 = max(y[S_M1], MASS_FLOOR_KG) * gas_r * t1 / v1_m3
    p2 = max(y[S_M2], MASS_FLOOR_KG) * gas_r * t2 / v2_m3
    return p1, p2, t1, t2, v1_m3, v2_m3


@njit(cache=True, inline="always")
def disturbance_force(u1: float, v1: float, prm: np.ndarray) -> float:
    """F_dist = k u + c v + F_fric tanh(v / v_eps) [N], opposing the motion of object I."""
    return prm[P_STIFF] * u1 + prm[P_DAMP] * v1 + prm[P_FRICTION] * math.tanh(v1 / FRICTION_VELOCITY_M_S)


@njit(cache=True, inline="always")
def hunt_crossley(delta: float, rate: float, k: float, c: float, n: float) -> float:
    """Hunt-Crossley force ``k delta^n + c delta^n d(delta)/dt`` [N] for penetration ``delta`` > 0, never pulling.

    Hunt and Crossley (1975), "Coefficient of restitution interpreted as damping in vibroimpact", J. Appl. Mech.
    42: a stiffness term and a mixed stiffness-damping term. The damping grows with the penetration, so the
    force starts from zero at the touch (no jump, unlike a linear dashpot) and the coefficient of restitution
    depends only on ``alpha v_in`` with ``alpha = c / k`` (e = 0.94, 0.75, 0.59, 0.41 at alpha v_in = 0.1, 0.5, 1, 2).
    """
    if delta <= 0.0:
        return 0.0
    dn = delta if n == 1.0 else delta**n
    return max(0.0, dn * (k + c * rate))


@njit(cache=True, inline="always")
def stop_face(prm: np.ndarray) -> float:
    """Where the piston meets the end stop, ``d - end_margin`` [m]: the usable stroke (Eq. 29's ``d``)."""
    return prm[P_STROKE] - prm[P_END]


@njit(cache=True, inline="always")
def crush_position(prm: np.ndarray) -> float:
    """80 % of the gas gap behind the stop's face [m]: a stop compressed this far is crushed; the integration ends."""
    return prm[P_STROKE] - (1.0 - CRUSH_FRACTION) * prm[P_END]


@njit(cache=True, inline="always")
def remaining_stroke(u1: float, prm: np.ndarray) -> float:
    """Eq. (29)'s ``d - u`` [m] with ``d`` the stop's face, floored at a tenth of its gas gap (finite everywhere)."""
    return max(stop_face(prm) - u1, REMAINING_FLOOR_FRACTION * prm[P_END])


@njit(cache=True, inline="always")
def stop_force(u1: float, v1: float, prm: np.ndarray) -> float:
    """Force of the end stop on object I [N] (>= 0, pushing it back out)."""
    return hunt_crossley(u1 - stop_face(prm), v1, prm[P_STOP_K], prm[P_STOP_C], STOP_EXPONENT)


@njit(cache=True, inline="always")
def contact_force(y: np.ndarray, prm: np.ndarray, active: float) -> float:
    """Contact force of object II on object I [N].

    ``P_CONTACT_EXP`` = 0: the linear spring-damper ``k_c delta + c_c d(delta)/dt``, unilateral by default (>= 0,
    never pulls: the objects may separate and hit again); with ``P_BONDED`` the objects stay joined once object
    II has arrived and the same spring-damper acts in tension too. ``P_CONTACT_EXP`` = n > 0: the Hunt-Crossley
    law ``delta^n (k_c + c_c d(delta)/dt)`` (``hunt_crossley``; unilateral, zero at the touch).
    """
    if active < 0.5:
        return 0.0
    overlap = y[S_U2] - y[S_U1]
    if prm[P_CONTACT_EXP] > 0.0:
        return hunt_crossley(overlap, y[S_V2] - y[S_V1], prm[P_K_CONTACT], prm[P_C_CONTACT], prm[P_CONTACT_EXP])
    if prm[P_BONDED] > 0.5:
        return prm[P_K_CONTACT] * overlap + prm[P_C_CONTACT] * (y[S_V2] - y[S_V1])
    # ``< 0``, not ``<= 0``: at the arrival of object II the overlap is exactly 0 while the objects close at
    # v2 - v1 > 0, and the force's right limit there is c_c (v2 - v1); dropping it would make the first RK4
    # stage after a mid-step arrival wrong (an O(h) error in v1). At zero overlap and opening speed it is 0.
    if overlap < 0.0:
        return 0.0
    return max(0.0, prm[P_K_CONTACT] * overlap + prm[P_C_CONTACT] * (y[S_V2] - y[S_V1]))


@njit(cache=True, inline="always")
def optimal_force(u1: float, v1: float, f_contact: float, prm: np.ndarray) -> float:
    """Actually optimal total absorber force, Eq. (29): M_I v^2 / (2 (d - u)) + F_c + F_ext [N].

    ``d`` is the stop's face (``stop_face``), ``d - u`` is floored at a tenth of the gas gap behind it, and a
    receding object (v < 0) has no kinetic energy left to absorb, so the value stays finite in every state.
    """
    vp = max(v1, 0.0)
    remaining = remaining_stroke(u1, prm)
    return prm[P_MASS1] * vp * vp / (2.0 * remaining) + f_contact + prm[P_F_EXT]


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


@njit(cache=True, inline="always")
def top_position(prm: np.ndarray) -> float:
    """The top end of the cylinder [m] (< 0), where the top chamber is down to 0.25 mm of cylinder.

    A rebounding object I (while object II is still to come or still moving) or a pulling external force can
    drive the piston back towards the top (u = -V1_0 / A, -6 mm); with the valve open the top chamber would
    vanish. The integration stops there as it does at the crushed end stop (``O_REACHED_END``): the episode ends.
    """
    return TOP_MARGIN_FRACTION * prm[P_END] - prm[P_VOL1_0] / prm[P_AREA]


@njit(cache=True, inline="always")
def substep_cap(dt: float) -> int:
    """Most RK4 sub-steps in a control step of ``dt`` [s]: ``MAX_SUBSTEPS``, or sub-steps of ``MIN_SUBSTEP_S``."""
    return max(MAX_SUBSTEPS, int(dt / MIN_SUBSTEP_S))


@njit(cache=True)
def substep_count(y: np.ndarray, prm: np.ndarray, area_m2: float, dt: float, contact: bool) -> int:
    """Number of RK4 sub-steps used for a control step of ``dt`` [s]: the larger of ``substeps_needed``'s two
    counts, each at most ``substep_cap`` (the guard refuses a step whose needed count is above the cap)."""
    needed, legacy = substeps_needed(y, prm, area_m2, dt, contact)
    cap = substep_cap(dt)
    return max(min(needed, cap), min(legacy, cap))


@njit(cache=True)
def substeps_needed(y: np.ndarray, prm: np.ndarray, area_m2: float, dt: float, contact: bool) -> tuple[int, int]:
    """RK4 sub-steps for a control step of ``dt`` [s], not capped: ``(needed, legacy)``.

    ``needed`` is what the fastest rate of the model needs (the guard compares it with the cap). ``legacy`` is
    the count of env -v1 as first released, whose three estimates (the top chamber's volume floor, the stop
    approach, the backward speed at the top end) could ask for fewer sub-steps than RK4 needs, or for far more;
    the kernel uses the larger of both, so a step the old count integrated well is integrated exactly as before
    (the dynamics of -v1 are unchanged) and only steps it under-resolved get more sub-steps.
    """
    kappa = prm[P_KAPPA]
    gas_r = prm[P_R]
    p1, p2, t1, t2, vol1, vol2 = gas_state(y, prm)
    # Bottom volume at the end of the step if the piston keeps its speed: the chamber shrinks fastest there.
    vol2_end = max(vol2 - prm[P_AREA] * max(y[S_V1], 0.0) * dt, prm[P_AREA] * (prm[P_STROKE] - crush_position(prm)))
    # The top chamber likewise down to half its volume at the top end (the integration stops there, and no
    # sub-step carries the piston more than half the top margin near it); a floor of ``VOLUME_FLOOR_M3`` made a
    # fast rebound within a long step ask for 1e9 sub-steps.
    vol1_shrunk = vol1 + prm[P_AREA] * min(y[S_V1], 0.0) * dt
    vmin2 = min(vol2, vol2_end)
    t_up = max(t1, t2)
    g = laminar_conductance(area_m2 + prm[P_LEAK_AREA], t_up, kappa, gas_r, prm[P_CD], prm[P_RLAM])
    p_hi = max(p1, p2) * (vol2 / vmin2) ** kappa
    rates = np.empty(2)  # the gas's rate with the top volume floored as now, and as in -v1's first release
    for i, floor in enumerate((0.5 * TOP_MARGIN_FRACTION * prm[P_END] * prm[P_AREA], VOLUME_FLOOR_M3)):
        vmin1 = min(vol1, max(vol1_shrunk, floor))
        omega_gas = math.sqrt(kappa * prm[P_AREA] ** 2 * (p1 / vmin1 + p_hi / vmin2) / prm[P_MASS1])
        rates[i] = max(kappa * gas_r * t_up * g * (1.0 / vmin1 + 1.0 / vmin2), omega_gas)
    rate = 0.0
    if contact:
        inv_mu = 1.0 / prm[P_MASS1] + 1.0 / prm[P_MASS2]
        n_c = prm[P_CONTACT_EXP]
        if n_c > 0.0:
            # Hunt-Crossley: the tangent stiffness n k delta^(n-1) and damping c delta^n at the deepest overlap the
            # step can reach: the overlap now (and as much again: the load it carries) plus what the closing
            # speed's energy compresses.
            k_c = prm[P_K_CONTACT]
            closing = abs(y[S_V2] - y[S_V1]) + abs(y[S_V1]) + max(y[S_V2], 0.0)
            e_rel = 0.5 * closing * closing / inv_mu
            depth = 2.0 * max(y[S_U2] - y[S_U1], 0.0) + ((n_c + 1.0) * e_rel / k_c) ** (1.0 / (n_c + 1.0))
            rate = max(rate, math.sqrt(n_c * k_c * depth ** (n_c - 1.0) * inv_mu),
                       prm[P_C_CONTACT] * depth**n_c * inv_mu)
        else:
            rate = max(rate, math.sqrt(prm[P_K_CONTACT] * inv_mu), prm[P_C_CONTACT] * inv_mu)
    # The disturbance's own rates: the smoothed Coulomb friction is a damper of F_fric / v_eps near v = 0, plus
    # the viscous c and the spring k; light objects with strong friction would make RK4 unstable at the stop.
    m1 = prm[P_MASS1]
    rate = max(rate, (prm[P_DAMP] + prm[P_FRICTION] / FRICTION_VELOCITY_M_S) / m1, math.sqrt(prm[P_STIFF] / m1))
    n_rate = int(math.ceil(max(rate, rates[0]) * dt / STABILITY_NUMBER))
    n_rate_legacy = int(math.ceil(max(rate, rates[1]) * dt / STABILITY_NUMBER))
    n_acc = int(math.ceil(dt / MAX_SUBSTEP_S - 1e-9))
    # If the piston can reach the end stop within this step, no sub-step may carry it more than half the gas gap
    # behind the crushed stop (a tenth of the end margin, 0.2 mm), so no RK4 stage lands beyond the cylinder's
    # bottom where the bottom chamber would vanish (a fast bottom-out, e.g. 35 kg at 27 m/s, or 500 kg at 50 m/s:
    # a quarter of the margin, the former bound, let the last stage overshoot the 0.4 mm left); below 8 m/s the
    # 25 us sub-step is shorter anyway. The stop's own rates then bound the sub-step. The same at the top end of
    # the cylinder (``top_position``), reached on a rebound, where the backward speed can grow within the step by
    # what the forces on object I now (the gas, the spring, the stop, a pulling external force) give it, but not
    # beyond what the energy that can throw it back allows (the bottom chamber's internal energy, the spring's and
    # the stop's, the pulling force's work up to the top end): a light object squeezed on a crushed gas would
    # otherwise be credited 1e5 m/s.
    v_fwd = max(y[S_V1], 0.0) + max(prm[P_F_EXT], 0.0) / m1 * dt
    m_push = m1
    if contact:
        v_fwd = max(v_fwd, y[S_V2])
        m_push = m1 + prm[P_MASS2]
    u1 = y[S_U1]
    face = stop_face(prm)
    f_back = (prm[P_AREA] * (p2 - p1) + prm[P_STIFF] * u1 + prm[P_DAMP] * y[S_V1] + prm[P_FRICTION]
              + stop_force(u1, y[S_V1], prm))  # the friction at its largest: no tanh
    v_back = max(-y[S_V1], 0.0) + max(-prm[P_F_EXT], f_back - prm[P_F_EXT], 0.0) / m1 * dt
    v_back_legacy = max(-y[S_V1], 0.0) + max(-prm[P_F_EXT], 0.0) / m1 * dt
    n_end = 1
    n_end_legacy = 1
    if y[S_U1] + v_fwd * dt >= face:
        n_end = int(math.ceil(v_fwd * dt / (0.5 * (1.0 - CRUSH_FRACTION) * prm[P_END])))
        n_end_legacy = int(math.ceil(v_fwd * dt / (0.25 * prm[P_END])))
        # Deepest penetration this step can reach: the crush depth at most, less where the energy that can
        # arrive (the objects' kinetic energy and the external force's work over the step) is absorbed sooner.
        ke = 0.5 * m_push * v_fwd * v_fwd + max(prm[P_F_EXT], 0.0) * v_fwd * dt
        depth_e = (ke * (STOP_EXPONENT + 1.0) / prm[P_STOP_K]) ** (1.0 / (STOP_EXPONENT + 1.0))
        depth = min(max(y[S_U1] - face, 0.0) + depth_e, crush_position(prm) - face)
        k_tan = STOP_EXPONENT * prm[P_STOP_K] * depth ** (STOP_EXPONENT - 1.0)  # dF/d(delta) there
        c_eff = prm[P_STOP_C] * depth**STOP_EXPONENT
        rate_stop = max(math.sqrt(k_tan / m1) / STOP_STABILITY_NUMBER, c_eff / m1)
        n_end = max(n_end, int(math.ceil(rate_stop * dt)))
        n_end_legacy = max(n_end_legacy, int(math.ceil(rate_stop * dt)))
    if y[S_U1] - v_back_legacy * dt <= top_position(prm):
        top_step = 0.5 * TOP_MARGIN_FRACTION * prm[P_END]
        n_end_legacy = max(n_end_legacy, int(math.ceil(v_back_legacy * dt / top_step)))
    if y[S_U1] - v_back * dt <= top_position(prm):
        e_back = gas_r / (kappa - 1.0) * max(y[S_M2], 0.0) * t2 + 0.5 * prm[P_STIFF] * u1 * u1
        e_back += stop_force(u1, 0.0, prm) * max(u1 - face, 0.0)
        e_back += max(-prm[P_F_EXT], 0.0) * max(u1 - top_position(prm), 0.0)
        v_back = min(v_back, math.sqrt(max(-y[S_V1], 0.0) ** 2 + 2.0 * e_back / m1))
        n_end = max(n_end, int(math.ceil(v_back * dt / (0.5 * TOP_MARGIN_FRACTION * prm[P_END]))))
    return max(n_rate, n_acc, n_end, 1), max(n_rate_legacy, n_acc, n_end_legacy, 1)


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


@njit(cache=True)
def step_one(state: np.ndarray, prm: np.ndarray, area_m2: float, dt: float, out: np.ndarray) -> None:
    """Advance one environment by one control step ``dt`` [s] at constant valve area ``area_m2`` [m^2].

    Writes the end-of-step forces, the mean clipped squared tracking error over the step (trapezoidal over
    the sub-steps), the peak total force over the sub-steps, and flags into ``out`` (layout ``O_*``).
    """
    k = np.empty((4, N_ODE))
    tmp = np.empty(N_ODE)
    y = state
    t_contact = prm[P_T_CONTACT]
    t0 = y[S_TIME]
    t_end = t0 + dt
    end_pos = crush_position(prm)
    face = stop_face(prm)
    arrives = y[S_SECOND_ACTIVE] < 0.5 and t_contact < t_end and prm[P_MASS2] > 0.0
    n_need, n_legacy = substeps_needed(y, prm, area_m2, dt, arrives or y[S_SECOND_ACTIVE] > 0.5)
    n = max(min(n_need, substep_cap(dt)), min(n_legacy, substep_cap(dt)))  # ``substep_count``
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
    out[O_ERR2_MEAN] = err_sum / elapsed if elapsed > 0.0 else err_prev
    out[O_PEAK_FORCE] = peak
    out[O_KINETIC] = 0.5 * prm[P_MASS1] * y[S_V1] ** 2 + 0.5 * prm[P_MASS2] * y[S_V2] ** 2
    out[O_REACHED_END] = 1.0 if reached_end else 0.0
    out[O_N_SUBSTEPS] = n
    p1, p2, t1, t2, vol1, vol2 = gas_state(y, prm)
    out[O_GAS_ENERGY] = (p1 * vol1 + p2 * vol2) / (prm[P_KAPPA] - 1.0)
    q, t_up = mass_flow(area_m2 + prm[P_LEAK_AREA], p1, t1, p2, t2, prm[P_KAPPA], prm[P_R], prm[P_CD], prm[P_RLAM])
    out[O_MASS_FLOW] = q
    _guard(y, prm, n_need > n, out)


@njit(cache=True, inline="always")
def energy_total(y: np.ndarray, prm: np.ndarray) -> float:
    """Total energy of Eq. (21) [J]: kinetic energy of both objects, internal energy ``c_v (m1 T1 + m2 T2)`` of the
    gas, and the work the absorber's surroundings took (disturbance, end stop, external force, contact).

    Conserved by the model (every force's work is in one of the terms), so it stays at its value at the first
    contact (``P_E0``) up to RK4's truncation. From the raw state (no floors), so a non-physical state shows."""
    cv = prm[P_R] / (prm[P_KAPPA] - 1.0)
    kinetic = 0.5 * prm[P_MASS1] * y[S_V1] ** 2 + 0.5 * prm[P_MASS2] * y[S_V2] ** 2
    return kinetic + cv * (y[S_M1] * y[S_T1] + y[S_M2] * y[S_T2]) + y[S_W_DIST] + y[S_W_CONTACT]


@njit(cache=True, inline="always")
def _guard(y: np.ndarray, prm: np.ndarray, capped: bool, out: np.ndarray) -> None:
    """The physical guard's bits (``GUARD_*``) and the energy residual into ``out`` (see ``ENERGY_TOLERANCE``)."""
    bits = GUARD_SUBSTEP_CAP if capped else 0
    if min(y[S_M1], y[S_M2]) <= MASS_FLOOR_KG or min(y[S_T1], y[S_T2]) <= TEMPERATURE_FLOOR_K:
        bits |= GUARD_NEGATIVE_GAS
    residual = energy_total(y, prm) - prm[P_E0]
    out[O_ENERGY_RESIDUAL] = residual
    # ``not <=`` so that a NaN residual also fails; rows without a tolerance (``P_ETOL`` = 0) are not checked.
    if prm[P_ETOL] > 0.0 and not abs(residual) <= prm[P_ETOL]:
        bits |= GUARD_ENERGY
    out[O_GUARD] = bits


@njit(cache=True, inline="always")
def _row_failed(y: np.ndarray, out: np.ndarray) -> int:
    """1 if the guard refused the step or any state or output value is not finite, else 0."""
    if out[O_GUARD] != 0.0:
        return 1
    for j in range(y.shape[0]):
        if not math.isfinite(y[j]):
            return 1
    for j in range(out.shape[0]):
        if not math.isfinite(out[j]):
            return 1
    return 0


@njit(cache=True)
def step_batch(state: np.ndarray, prm: np.ndarray, area_m2: np.ndarray, dt: float, out: np.ndarray) -> int:
    """``step_one`` over every row (serial; the single env and small batches); returns how many rows failed
    (``_row_failed``: non-finite, or refused by the physical guard)."""
    failed = 0
    for i in range(state.shape[0]):
        step_one(state[i], prm[i], area_m2[i], dt, out[i])
        failed += _row_failed(state[i], out[i])
    return failed


@njit(cache=True, parallel=True)
def step_batch_parallel(state: np.ndarray, prm: np.ndarray, area_m2: np.ndarray, dt: float, out: np.ndarray) -> int:
    """``step_one`` over every row on all cores; per row bit-identical to ``step_batch`` (same return value)."""
    failed = 0
    for i in prange(state.shape[0]):
        step_one(state[i], prm[i], area_m2[i], dt, out[i])
        failed += _row_failed(state[i], out[i])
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
