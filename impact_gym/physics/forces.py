"""The forces on the objects besides the gas's, the ends of the cylinder and Eq. (29)'s optimal force.

Forces on object I: pneumatic ``F_p = A (p2 - p1)`` (in ``kernel.rhs``); disturbance
``F_dist = k u1 + c v1 + F_fric tanh(v1 / v_eps)`` (Coulomb friction smoothed over ``v_eps`` = 1 mm/s so the
right-hand side stays Lipschitz); the end stop at ``d_s = d - end_margin`` (``stop_face``), a Hunt-Crossley law
``F_s = delta^1.5 (k_s + c_s d(delta)/dt)`` for ``delta = u1 - d_s > 0``, never pulling (``hunt_crossley``,
parameters in ``params.py``); the external force ``F_ext`` pushing the object into the absorber; and the contact
force of object II, a unilateral spring-damper ``F_c = max(0, k_c delta + c_c d(delta)/dt)`` for overlap
``delta = u2 - u1 > 0`` (it never pulls), or, with ``P_BONDED`` (``Scenario.contact_bonded``),
``k_c delta + c_c d(delta)/dt`` of either sign once object II has arrived (the objects stay joined; ``F_c`` and
with it Eq. (29)'s ``F_opt`` can then be negative).

The integration stops where the stop would be crushed (``crush_position``, 80 % of the gas gap behind its face)
and at the top end of the cylinder (``top_position``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .params import (
    P_AREA,
    P_BONDED,
    P_C_CONTACT,
    P_CONTACT_EXP,
    P_DAMP,
    P_END,
    P_F_EXT,
    P_FRICTION,
    P_K_CONTACT,
    P_MASS1,
    P_STIFF,
    P_STOP_C,
    P_STOP_K,
    P_STROKE,
    P_VOL1_0,
    S_U1,
    S_U2,
    S_V1,
    S_V2,
)

STOP_EXPONENT = 1.5  # the end stop's Hunt-Crossley exponent (an elastomer stiffening as it is compressed)
CRUSH_FRACTION = 0.8  # the stop is crushed at this fraction of its gas gap (the bottom chamber keeps the rest)
TOP_MARGIN_FRACTION = 0.125  # the top end: the top chamber down to this fraction of the gap (0.25 mm)
REMAINING_FLOOR_FRACTION = 1e-3  # Eq. (29)'s d - u is floored at this fraction of the gas gap (2 um)
FRICTION_VELOCITY_M_S = 1e-3  # Coulomb friction smoothing velocity [m/s]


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
def top_position(prm: np.ndarray) -> float:
    """The top end of the cylinder [m] (< 0), where the top chamber is down to 0.25 mm of cylinder.

    A rebounding object I (while object II is still to come or still moving) or a pulling external force can
    drive the piston back towards the top (u = -V1_0 / A, -6 mm); with the valve open the top chamber would
    vanish. The integration stops there as it does at the crushed end stop (``O_REACHED_END``): the episode ends.
    """
    return TOP_MARGIN_FRACTION * prm[P_END] - prm[P_VOL1_0] / prm[P_AREA]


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
