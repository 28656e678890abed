"""The gas in the two chambers: volumes, pressures and temperatures from the kernel state (Eq. 1, Eq. 52).

Pressures follow from the equation of state ``p = m R T / V`` (Eq. 1) with ``V1 = V1_0 + A u1``,
``V2 = V2_0 - A u1`` (Eq. 52). Volumes, masses and temperatures are floored before they divide, so no state
gives NaN or inf here; the guard (``guard.py``) refuses a state whose gas sits on a floor. The flow between the
chambers is ``flow.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .params import P_AREA, P_R, P_VOL1_0, P_VOL2_0, S_M1, S_M2, S_T1, S_T2, S_U1

VOLUME_FLOOR_M3 = 1e-12  # floors keep every division finite
MASS_FLOOR_KG = 1e-15
TEMPERATURE_FLOOR_K = 1.0


@njit(cache=True, inline="always")
def chamber_volumes(u1: float, area_m2: float, top_volume0_m3: float, bottom_volume0_m3: float, top_floor_m3: float,
                    bottom_floor_m3: float) -> tuple[float, float]:
    """Volumes [m^3] of the top and bottom chambers with the piston at ``u1`` [m] (Eq. 52), floored.

    The one chamber-volume model: the kernel (``VOLUME_FLOOR_M3`` both), and the controllers' and agents' nominal
    gas models on measured displacements (HPC floors the bottom chamber at half the end margin's volume, EPPC
    not at all: ``-inf``)."""
    return max(top_volume0_m3 + area_m2 * u1, top_floor_m3), max(bottom_volume0_m3 - area_m2 * u1, bottom_floor_m3)


@njit(cache=True, inline="always")
def _volumes(u1: float, prm: np.ndarray) -> tuple[float, float]:
    return chamber_volumes(u1, prm[P_AREA], prm[P_VOL1_0], prm[P_VOL2_0], VOLUME_FLOOR_M3, VOLUME_FLOOR_M3)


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
