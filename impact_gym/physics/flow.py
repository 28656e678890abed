"""Compressible orifice flow between the chambers (isentropic nozzle, Saint-Venant-Wantzel).

With ``r = p_down / p_up`` and the critical ratio ``r_c = (2 / (kappa + 1))^(kappa / (kappa - 1))`` (0.528 for air),
the mass flow through an effective area ``Cd A`` is

- choked, ``r <= r_c``:  ``Q = Cd A p_up sqrt(kappa / (R T_up) (2 / (kappa + 1))^((kappa + 1) / (kappa - 1)))``
- unchoked:              ``Q = Cd A p_up sqrt(2 kappa / ((kappa - 1) R T_up) (r^(2/kappa) - r^((kappa+1)/kappa)))``

The unchoked branch has an infinite slope at ``r = 1`` (``Q ~ sqrt(1 - r)``), which makes the right-hand side
non-Lipschitz: fixed-step integrators lose their order there and adaptive ones crawl. Above
``r_lam`` (``laminar_pressure_ratio``, 0.99 by default) the flow is therefore a laminar linear segment
``Q = Q(r_lam) (1 - r) / (1 - r_lam)``, continuous at ``r_lam`` and linear in ``p_up - p_down``. Below 1 % of
pressure difference the force this changes is far below anything a controller can resolve.

The functions are compiled (numba, no fastmath, so results are bit-reproducible) and shared by the
simulator and the controllers' prediction models.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def flow_function(r: float, kappa: float, r_lam: float) -> float:
    """Dimensionless flow ``psi(r)`` with ``Q = Cd A p_up psi(r) / sqrt(R T_up)``, regularised above ``r_lam``.

    ``r`` is clipped to ``[0, 1]`` (a pressure ratio outside it is not physical and only arises from
    round-off at equal pressures).
    """
    r = min(max(r, 0.0), 1.0)
    r_c = (2.0 / (kappa + 1.0)) ** (kappa / (kappa - 1.0))
    if r <= r_c:
        return math.sqrt(kappa * (2.0 / (kappa + 1.0)) ** ((kappa + 1.0) / (kappa - 1.0)))
    if r < r_lam:
        return math.sqrt(2.0 * kappa / (kappa - 1.0) * (r ** (2.0 / kappa) - r ** ((kappa + 1.0) / kappa)))
    psi_lam = math.sqrt(2.0 * kappa / (kappa - 1.0) * (r_lam ** (2.0 / kappa) - r_lam ** ((kappa + 1.0) / kappa)))
    return psi_lam * (1.0 - r) / (1.0 - r_lam)


@njit(cache=True, inline="always")
def mass_flow(
    area_m2: float, p1: float, t1: float, p2: float, t2: float, kappa: float, gas_r: float, cd: float, r_lam: float
) -> tuple[float, float]:
    """Mass flow from chamber 2 (bottom) into chamber 1 (top) [kg/s], and the upstream temperature [K].

    Positive when the bottom chamber is upstream (``p2 > p1``), negative on rebound. The upstream chamber
    carries its own stagnation enthalpy ``c_p T_up`` into the other one.
    """
    if p2 >= p1:
        psi = flow_function(p1 / p2, kappa, r_lam)
        return cd * area_m2 * p2 * psi / math.sqrt(gas_r * t2), t2
    psi = flow_function(p2 / p1, kappa, r_lam)
    return -cd * area_m2 * p1 * psi / math.sqrt(gas_r * t1), t1


@njit(cache=True, inline="always")
def laminar_conductance(area_m2: float, t_up: float, kappa: float, gas_r: float, cd: float, r_lam: float) -> float:
    """Slope ``dQ / d(p_up - p_down)`` of the laminar segment [kg/(s Pa)]: the stiffest part of the flow law."""
    psi_lam = flow_function(r_lam, kappa, r_lam)
    return cd * area_m2 * psi_lam / ((1.0 - r_lam) * math.sqrt(gas_r * t_up))
