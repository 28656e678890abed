"""The validated envelope of a scenario: the ranges the integrator handles, and their check at the boundary.

Every scenario the env accepts (``Scenario`` construction: reset options, the ``scenario=`` argument, files, the
vector env's ``scenarios``) is checked here; a value outside is a ``ValueError`` naming the field and its accepted
range, before any physics runs. The reasons (``docs/envelope.md`` has the table and the measurements):

- **Float range and physical sense** (absolute ranges): masses 1e-2 to 1e3 kg (and at least what the end stop
  allows, ``lightest_mass_kg``), velocities 1e-2 to 30 m/s, external force up to 1e4 m/s^2 times the mass.
  Outside, the reward's normalisations overflow or divide by zero (``velocity=1e-170``, ``1e300``), the gas is
  compressed past any meaning (``mass=1e-80``), or fast light objects near the cylinder's ends need more
  sub-steps than the cap (found by the fuzz at 50 m/s); object II at most 100 times object I (the sub-steps
  near the ends are sized on object I).
- **Accuracy of RK4** (rates relative to the mass): the kernel's sub-step is at most ``MAX_SUBSTEP_S`` = 25 us and
  keeps every rate times the sub-step below 1 (stability), but at 1 RK4 loses 2.4 % of an oscillator's energy
  per sub-step and misplaces 2 % of a damped mode's: the disturbance's spring and damper, which act over the
  whole motion, must be slow at 25 us (rate * 25 us <= ``ACCURACY_NUMBER`` = 0.1: ``sqrt(k / M) <= 4000 1/s``,
  ``c / M <= 4000 1/s``; RK4's error there is 1e-8 of the mode's energy per sub-step), the linear contact
  between the objects (a collision of a few sub-steps) at ``CONTACT_ACCURACY_NUMBER`` = 0.25 (the default
  randomization reaches 0.17).
- **Round-off** (``ROUNDOFF_ENERGY_FRACTION``): the energy in play at least 3e-7 of the gas's internal energy
  (28 uJ for Table 2's absorber), else float64's round-off of the gas's energy over the sub-steps reaches 1e-4 of
  it; the kernel's accuracy-driven refinement (``kernel.step_one``) cannot help there.
- **The sub-step cap** (rates that are stiff only briefly: the smoothed Coulomb friction near rest, the
  Hunt-Crossley contact at its deepest overlap): the kernel resolves them at rate * h <= 1 with h down to
  ``MIN_SUBSTEP_S`` = 50 ns; they must need at most half the cap (rate <= 1e7 1/s), so the sub-step count never
  hits it. A state that would still need more is refused at run time by the kernel's guard (``guard.check``).
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .physics.forces import CRUSH_FRACTION, FRICTION_VELOCITY_M_S, STOP_EXPONENT
from .physics.substeps import MAX_SUBSTEP_S, MIN_SUBSTEP_S, STOP_STABILITY_NUMBER

if TYPE_CHECKING:
    from .physics.params import AbsorberParams

# ``Scenario`` and ``RandomizationSpec`` (``scenario.py``, which calls this module) are duck-typed here.
Scenario = RandomizationSpec = Any

MASS_RANGE_KG = (1e-2, 1e3)  # both objects
VELOCITY_RANGE_M_S = (1e-2, 30.0)  # both objects
EXTERNAL_ACCELERATION_LIMIT_M_S2 = 1e4  # |F_ext| / M_I
MASS_RATIO_LIMIT = 100.0  # M_II / M_I
ACCURACY_NUMBER = 0.1  # largest rate * MAX_SUBSTEP_S of the disturbance's spring and damper, the contact spring
CONTACT_DAMPING_ACCURACY_NUMBER = 0.25  # the same for the linear contact's damper
CAP_RATE_1_S = 0.5 / MIN_SUBSTEP_S  # largest rate resolved within half the sub-step cap [1/s]
DISTURBANCE_RATE_1_S = ACCURACY_NUMBER / MAX_SUBSTEP_S  # 4000 1/s
CONTACT_DAMPING_RATE_1_S = CONTACT_DAMPING_ACCURACY_NUMBER / MAX_SUBSTEP_S  # 1e4 1/s
# Least energy in play (E_imp + |F_ext| L) over the gas's internal energy: below it float64's round-off of the gas's
# energy over the sub-steps (~1e-14 J a sub-step for Table 2's 94 J) reaches 1e-4 of the energy in play.
ROUNDOFF_ENERGY_FRACTION = 3e-7


def _within(name: str, value: float, low: float, high: float, unit: str, why: str = "") -> None:
    if not low <= value <= high:
        raise ValueError(f"scenario.{name} must be in [{low:.6g}, {high:.6g}] {unit}{why}, got {value!r}")


def hunt_crossley_rate_1_s(k: float, c: float, n: float, mu_kg: float, closing_m_s: float) -> float:
    """Fastest rate [1/s] of the Hunt-Crossley contact at the deepest overlap a closing speed can reach: the
    tangent stiffness ``n k delta^(n-1)`` and the damping ``c delta^n`` over the reduced mass (``kernel``'s bound)."""
    depth = ((n + 1.0) * 0.5 * mu_kg * closing_m_s**2 / k) ** (1.0 / (n + 1.0))
    return max(math.sqrt(n * k * depth ** (n - 1.0) / mu_kg), c * depth**n / mu_kg)


def check_envelope(sc: Scenario) -> None:
    """``ValueError`` naming the field and its accepted range if ``sc`` is outside the validated envelope."""
    _within("mass", sc.mass, *MASS_RANGE_KG, "kg")
    _within("velocity", sc.velocity, *VELOCITY_RANGE_M_S, "m/s")
    m = sc.mass
    lim = EXTERNAL_ACCELERATION_LIMIT_M_S2 * m
    _within("external_force", sc.external_force, -lim, lim, "N", f" for mass {m:g} kg (|F_ext| / M <= "
            f"{EXTERNAL_ACCELERATION_LIMIT_M_S2:g} m/s^2: the end's approach within the sub-step cap)")
    rk4 = f" for mass {m:g} kg (RK4 at 25 us sub-steps resolves rates up to {DISTURBANCE_RATE_1_S:g} 1/s)"
    _within("stiffness", sc.stiffness, 0.0, DISTURBANCE_RATE_1_S**2 * m, "N/m", rk4.replace("rates", "sqrt(k / M)"))
    _within("damping", sc.damping, 0.0, DISTURBANCE_RATE_1_S * m, "N s/m", rk4.replace("rates", "c / M"))
    _within("friction", sc.friction, 0.0, CAP_RATE_1_S * FRICTION_VELOCITY_M_S * m, "N",
            f" for mass {m:g} kg (its smoothing rate F / (1 mm/s M) within the sub-step cap, {CAP_RATE_1_S:g} 1/s)")
    if not sc.has_second_impact:
        return
    m2, v2 = float(sc.second_mass), float(sc.second_velocity)  # type: ignore[arg-type]
    _within("second_mass", m2, MASS_RANGE_KG[0], min(MASS_RANGE_KG[1], MASS_RATIO_LIMIT * m), "kg",
            f" for mass {m:g} kg (at most {MASS_RATIO_LIMIT:g} times object I: the sub-steps near the ends are sized "
            "on object I, the energy a heavier object II pushes into them is not resolved)")
    _within("second_velocity", v2, *VELOCITY_RANGE_M_S, "m/s")
    mu = m * m2 / (m + m2)
    pair = f" for masses {m:g} and {m2:g} kg (reduced mass {mu:.4g} kg"
    if sc.contact_law == "linear":
        rate = DISTURBANCE_RATE_1_S
        _within("contact_stiffness", sc.contact_stiffness, 0.0, rate**2 * mu, "N/m",
                f"{pair}, sqrt(k_c / mu) <= {rate:g} 1/s)")
        rate = CONTACT_DAMPING_RATE_1_S
        _within("contact_damping", sc.contact_damping, 0.0, rate * mu, "N s/m", f"{pair}, c_c / mu <= {rate:g} 1/s)")
        return
    # Hunt-Crossley: stiff only at the deepest overlap; the kernel adapts to it, within the cap. The closing speed
    # is bounded as the kernel bounds it (object I may come back at up to its impact speed).
    closing = 2.0 * (sc.velocity + v2)
    rate = hunt_crossley_rate_1_s(sc.contact_stiffness, sc.contact_damping, sc.contact_exponent, mu, closing)
    if rate > CAP_RATE_1_S:
        raise ValueError(
            f"scenario.contact_stiffness and contact_damping (Hunt-Crossley) must keep the contact's rate at its "
            f"deepest overlap <= {CAP_RATE_1_S:g} 1/s (the sub-step cap){pair}), got {rate:.3g} 1/s for "
            f"k_c = {sc.contact_stiffness!r}, c_c = {sc.contact_damping!r}"
        )


def energy_in_play_j(sc: Scenario, absorber: AbsorberParams) -> float:
    """The energy in play [J]: the impact energy plus the most work the external force can do along the cylinder
    (``|F_ext| (V1_0 + V2_0) / A``): what the energy balance is measured against (``guard_errors``)."""
    return sc.impact_energy_j + abs(sc.external_force) * absorber.cylinder_length_m


def least_energy_in_play_j(absorber: AbsorberParams) -> float:
    """The least energy in play [J] whose balance float64 resolves to 1e-4 (``ROUNDOFF_ENERGY_FRACTION`` of the gas's
    internal energy: 28.2 uJ for Table 2's absorber)."""
    return ROUNDOFF_ENERGY_FRACTION * absorber.gas_energy0_j


def lightest_mass_kg(absorber: AbsorberParams) -> float:
    """The lightest object I [kg] for ``absorber``'s end stop: its stiffness and damping rates at the crush depth
    over the mass (``substeps.substeps_needed``'s stop rates) within half the sub-step cap (23.7 g for Table 2's)."""
    depth = CRUSH_FRACTION * absorber.end_margin_m
    k_tan = STOP_EXPONENT * absorber.stop_stiffness_n_m * depth ** (STOP_EXPONENT - 1.0)
    per_kg = max(k_tan / (STOP_STABILITY_NUMBER * CAP_RATE_1_S) ** 2,
                 absorber.stop_damping_n_s_m2 * depth**STOP_EXPONENT / CAP_RATE_1_S)
    return max(MASS_RANGE_KG[0], per_kg)


def check_with_absorber(sc: Scenario, absorber: AbsorberParams) -> None:
    """``ValueError`` if object I is too light for ``absorber``'s end stop (``lightest_mass_kg``), or the energy in
    play too small for its gas (``least_energy_in_play_j``; the error names object I's velocity)."""
    _within("mass", sc.mass, lightest_mass_kg(absorber), MASS_RANGE_KG[1], "kg",
            " for this absorber (its end stop's rates at the crush depth over the mass within the sub-step cap)")
    least, in_play = least_energy_in_play_j(absorber), energy_in_play_j(sc, absorber)
    if in_play < least:
        rest = in_play - 0.5 * sc.mass * sc.velocity**2  # object II's, the external force's
        v_min = math.sqrt(2.0 * (least - rest) / sc.mass)
        _within("velocity", sc.velocity, v_min, VELOCITY_RANGE_M_S[1], "m/s",
                f" for mass {sc.mass:g} kg and this absorber (the energy in play E_imp + |F_ext| L at least "
                f"{ROUNDOFF_ENERGY_FRACTION:g} of the gas's internal energy, {least:.3g} J: below it float64's "
                "round-off of the gas's energy exceeds 1e-4 of the energy in play)")


class _Corner:
    """Stands in for the generator of ``RandomizationSpec.sample``: its 16 uniform numbers, fixed."""

    def __init__(self, u: np.ndarray) -> None:
        self.u = u

    def random(self, n: int) -> np.ndarray:
        return self.u[:n]


# ``RandomizationSpec.sample``'s uniform numbers that pick a value in a range (the others decide presence).
_VALUE_DRAWS = {0: "mass_kg", 1: "velocity_m_s", 3: "stiffness_rel", 5: "damping_rel", 7: "friction_rel",
                9: "external_force_rel", 11: "second_mass_kg", 12: "second_velocity_m_s",
                14: "contact_damping_n_s_m", 15: "contact_stiffness_n_m"}


#: ``RandomizationSpec.sample``'s uniform numbers that decide presence (a draw below the probability: present).
_PRESENCE_DRAWS = (2, 4, 6, 8, 10)
_ABSENT = float(np.nextafter(1.0, 0.0))  # the largest uniform number: absent unless the probability is 1


@functools.lru_cache(maxsize=64)
def check_randomization(spec: RandomizationSpec, absorber: AbsorberParams, max_time_s: float) -> None:
    """``ValueError`` if ``spec`` can draw a scenario outside the envelope. Every bound of the envelope is monotone
    in each drawn value, so the corners of the ranges decide, each with every disturbance and the second impact
    present (the largest rates) and with each of them absent where its probability allows (the least energy in
    play); an external force whose range spans 0 is also tried at 0 (``|F_ext|`` is least there)."""
    varying = [i for i, name in _VALUE_DRAWS.items() if getattr(spec, name)[0] != getattr(spec, name)[1]]
    values = {i: (0.0, 1.0) for i in varying}
    lo, hi = spec.external_force_rel
    if 9 in values and lo < 0.0 < hi:
        values[9] = (0.0, 1.0, -lo / (hi - lo))
    for presence in (0.0, _ABSENT):
        for ends in itertools.product(*(values[i] for i in varying)):
            u = np.zeros(16)
            u[list(_PRESENCE_DRAWS)] = presence
            u[varying] = ends
            try:
                check_with_absorber(spec.sample(_Corner(u), absorber.stroke_m, max_time_s), absorber)
            except ValueError as err:
                high = [_VALUE_DRAWS[i] for i, e in zip(varying, ends, strict=True) if e == 1.0]
                corner = f"{', '.join(high)} at the high end, the others low" if high else "every range at its low end"
                if 9 in values and len(values[9]) == 3 and ends[varying.index(9)] not in (0.0, 1.0):
                    corner += ", the external force 0"
                corner += ("; every disturbance and the second impact present" if presence == 0.0 else
                           "; the disturbances and the second impact absent where their probability is below 1")
                raise ValueError(f"randomization can draw a scenario outside the validated envelope ({corner}): "
                                 f"{err}") from None
