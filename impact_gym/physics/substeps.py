"""How many RK4 sub-steps a control step needs: from the model's rates, not from trial.

The fastest mode is pressure equalisation through the valve, rate ``kappa R T_up G (1/V1 + 1/V2)`` with ``G``
the laminar conductance (``flow.laminar_conductance``), largest for a wide valve and a small chamber; the gas
spring ``sqrt(kappa A^2 (p1/V1 + p2/V2) / M1)`` and the contact ``sqrt(k_c / mu)``, ``c_c / mu`` are the
others. RK4 is stable for rate times step below about 2.8; we keep it below ``STABILITY_NUMBER`` = 1 for
accuracy and never exceed ``MAX_SUBSTEP_S``. When the end stop can be reached within the step its rate
``sqrt(1.5 k_s delta_max^0.5 / M_I)`` is kept below ``STOP_STABILITY_NUMBER`` = 0.1 (some 30 sub-steps per half
period of the stop's spike, so its peak is sampled within 0.13 %) and its damping rate ``c_s delta_max^1.5 / M_I``
below 1. The rates are evaluated at the start of the step with the bottom volume the piston will leave at its
end, so the bound also holds as the bottom chamber vanishes at the stroke end. No sub-step carries the piston
more than a quarter of the end margin near either end of the cylinder. A step that needs more than
``substep_cap`` sub-steps is refused by the guard (``guard.py``).

These rates are necessary, not sufficient, for the energy balance: where RK4's truncation over a step still
leaves the balance further off than ``ENERGY_ACCURACY_TARGET`` of the energy in play (an impact of millijoules
against the gas's own error, a very stiff Hunt-Crossley contact, a re-contact of the linear contact), the kernel
integrates that step again with twice the sub-steps, up to ``REFINE_DOUBLINGS`` times (``kernel.step_one``;
docs/envelope.md): a refined step costs at most 1 + 2 + 4 + 8 + 16 = 31 times an unrefined one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .flow import laminar_conductance
from .forces import (
    CRUSH_FRACTION,
    FRICTION_VELOCITY_M_S,
    STOP_EXPONENT,
    TOP_MARGIN_FRACTION,
    crush_position,
    stop_face,
    stop_force,
    top_position,
)
from .gas import VOLUME_FLOOR_M3, gas_state
from .params import (
    P_AREA,
    P_C_CONTACT,
    P_CD,
    P_CONTACT_EXP,
    P_DAMP,
    P_END,
    P_F_EXT,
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
    S_M2,
    S_U1,
    S_U2,
    S_V1,
    S_V2,
)

STABILITY_NUMBER = 1.0  # largest rate * sub-step kept (RK4 is stable below ~2.8)
STOP_STABILITY_NUMBER = 0.1  # largest end-stop frequency * sub-step: its spike's peak sampled within 0.13 %
MAX_SUBSTEP_S = 2.5e-5  # accuracy bound on the sub-step [s]
MAX_SUBSTEPS = 2000  # per control step; the rate bound needs far fewer in any state the env can reach
# The cap scales with the control period, up to dt / MIN_SUBSTEP_S sub-steps: a fixed 2000 would let RK4
# diverge for control periods above ~1 ms, which EnvConfig accepts up to 10 ms (2000 for dt <= 0.1 ms).
MIN_SUBSTEP_S = 5e-8
# The accuracy-driven refinement (``kernel.step_one``): the energy balance's target, a fraction of the energy in
# play (E_imp + |F_ext| L; issue 15's goal is 1e-4 of it), and the most doublings of the sub-step count a step gets.
ENERGY_ACCURACY_TARGET = 5e-5
REFINE_DOUBLINGS = 4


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
