"""The physical guard at the end of every control step: a finite state can still be garbage.

RK4 past its stability limit diverges without overflowing (-1.3e9 K, 1.9e10 J out of a 0.005 J impact), so
besides finiteness ``check`` refuses the step (the env raises ``guard_errors.PhysicsGuardError``) when the gas
masses or temperatures are not positive, when the energy balance of Eq. (21) (``energy_total`` against its
initial value ``P_E0``) is off by more than ``P_ETOL``, or when the state needed more sub-steps than
``substeps.substep_cap``. ``kernel.step_batch`` returns how many rows failed it (``row_failed``: also any
non-finite value) and the env refuses the step. The scenarios the env accepts are those whose rates the
sub-steps resolve (``impact_gym.envelope``, docs/envelope.md), and the kernel integrates again with more sub-steps
a step that leaves the balance further off than its accuracy target (``kernel.step_one``), far inside the
tolerance; the guard is the net behind both (docs/envelope.md has how often it fired in the fuzz).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .gas import MASS_FLOOR_KG, TEMPERATURE_FLOOR_K
from .params import (
    O_ENERGY_RESIDUAL,
    O_GUARD,
    P_E0,
    P_ETOL,
    P_KAPPA,
    P_MASS1,
    P_MASS2,
    P_R,
    S_M1,
    S_M2,
    S_T1,
    S_T2,
    S_V1,
    S_V2,
    S_W_CONTACT,
    S_W_DIST,
)

# The guard's verdict (``O_GUARD``), bits of what it found:
GUARD_SUBSTEP_CAP = 1  # the state needed more sub-steps than ``substeps.substep_cap`` (RK4 would run past its bound)
GUARD_NEGATIVE_GAS = 2  # a gas mass or temperature is at or below its floor (the floors would hide it)
GUARD_ENERGY = 4  # the total energy (``energy_total``) departs from its initial value by more than ``P_ETOL``
# ``P_ETOL`` = ENERGY_TOLERANCE * (E_imp + |F_ext| L) + GAS_ENERGY_TOLERANCE * U_gas0, and for the unilateral
# linear contact RECONTACT_TOLERANCE * z^2 (E_imp + |F_ext| L) (``guard_errors.energy_tolerance_j``). Measured on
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
def energy_total(y: np.ndarray, prm: np.ndarray) -> float:
    """Total energy of Eq. (21) [J]: kinetic energy of both objects, internal energy ``c_v (m1 T1 + m2 T2)`` of the
    gas, and the work the absorber's surroundings took (disturbance, end stop, external force, contact).

    Conserved by the model (every force's work is in one of the terms), so it stays at its value at the first
    contact (``P_E0``) up to RK4's truncation. From the raw state (no floors), so a non-physical state shows."""
    cv = prm[P_R] / (prm[P_KAPPA] - 1.0)
    kinetic = 0.5 * prm[P_MASS1] * y[S_V1] ** 2 + 0.5 * prm[P_MASS2] * y[S_V2] ** 2
    return kinetic + cv * (y[S_M1] * y[S_T1] + y[S_M2] * y[S_T2]) + y[S_W_DIST] + y[S_W_CONTACT]


@njit(cache=True, inline="always")
def check(y: np.ndarray, prm: np.ndarray, capped: bool, out: np.ndarray) -> None:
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
def row_failed(y: np.ndarray, out: np.ndarray) -> int:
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
