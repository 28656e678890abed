"""The chambers' pressures and temperatures (model-predicted, bias-corrected) and the leak area.

Gas channels (p1, p2, T1, T2): each is a two-state Kalman filter ``[value, sensor bias]`` whose prediction is the
nominal absorber's own gas model (``kernel.step_one`` over the step, with the estimated valve opening and
leak, from the previous estimate): the physics says how the gas must have moved, the sensor corrects the
model's error. Every chamber starts at the nominal initial state (``p0``, ``T0`` of ``AbsorberParams``: the gas
is at rest at first contact), which is what makes each sensor's bias observable from the first samples.

Leak: the bottom chamber only loses gas through the orifices (valve and leak in parallel, ``dm2/dt = -Q``), and
its initial mass is known, so the deficit ``m2(0) - m2(t)`` (bias-corrected measurements) equals
``integral (A_v + A_leak) Q_1 dt`` with ``Q_1`` the flow through a unit area at the estimated state. With
``I_v = integral A_v Q_1 dt`` (the identified valve opening) and ``I_1 = integral Q_1 dt`` every sample is one
equation ``deficit - I_v = A_leak I_1 + noise``: recursive least squares with a zero-mean prior gives
``A_leak`` and its standard deviation. A minimum opening of the valve shows as leak while the valve is closed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def channel_update(g: np.ndarray, gp: np.ndarray, c: int, predicted: float, q: float, z: float, r: float) -> float:
    """Channel ``c``: predict ``value = predicted`` (process variance ``q``), update with ``z = value + bias``.

    ``g[c] = (value, bias)``, ``gp[c]`` its 2x2 covariance. Returns the normalised innovation squared.
    """
    g[c, 0] = predicted
    gp[c, 0, 0] += q
    p00, p01, p11 = gp[c, 0, 0], gp[c, 0, 1], gp[c, 1, 1]
    s = p00 + 2.0 * p01 + p11 + r
    nu = z - g[c, 0] - g[c, 1]
    k0 = (p00 + p01) / s
    k1 = (p01 + p11) / s
    g[c, 0] += k0 * nu
    g[c, 1] += k1 * nu
    gp[c, 0, 0] = max(p00 - k0 * (p00 + p01), 0.0)
    gp[c, 0, 1] = p01 - k0 * (p01 + p11)
    gp[c, 1, 0] = gp[c, 0, 1]
    gp[c, 1, 1] = max(p11 - k1 * (p01 + p11), 0.0)
    return nu * nu / s


@njit(cache=True)
def leak_update(acc: np.ndarray, deficit_kg: float, valve_flow_kg: float, unit_flow_kg_m2: float,
                deficit_var: float, prior_var: float) -> tuple[float, float]:
    """One equation ``deficit - I_v = A_leak I_1`` into the sums ``acc = (sum I_1^2 / var, sum I_1 y / var)``.

    Returns ``(A_leak [m^2], its std [m^2])``, the posterior with the prior ``N(0, prior_var)``, ``A_leak >= 0``.
    """
    acc[0] += unit_flow_kg_m2 * unit_flow_kg_m2 / deficit_var
    acc[1] += unit_flow_kg_m2 * (deficit_kg - valve_flow_kg) / deficit_var
    info = acc[0] + 1.0 / prior_var
    return max(acc[1] / info, 0.0), math.sqrt(1.0 / info)
