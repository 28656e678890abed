"""The env's side of the kernel's physical guard (``physics/guard.py``): the energy tolerance each episode gives
it, the error a refused step raises, and the guard's verdict in words."""

from __future__ import annotations

import numpy as np

from .envelope import energy_in_play_j
from .physics import guard
from .physics.params import O_ENERGY_RESIDUAL, P_ETOL, S_M1, S_M2, S_T1, S_T2, AbsorberParams
from .physics.substeps import ENERGY_ACCURACY_TARGET, MAX_SUBSTEP_S
from .scenario import Scenario


class PhysicsGuardError(FloatingPointError):
    """The kernel's physical guard refused a step (``physics.guard.GUARD_*``): a state it cannot integrate soundly."""


def energy_accuracy_target_j(absorber: AbsorberParams, scenario: Scenario) -> float:
    """The energy balance's accuracy target [J] (``P_EACC``): ``ENERGY_ACCURACY_TARGET`` of the energy in play; a
    control step that ends further off is integrated again with more sub-steps (``kernel.step_one``)."""
    return ENERGY_ACCURACY_TARGET * energy_in_play_j(scenario, absorber)


def energy_tolerance_j(absorber: AbsorberParams, scenario: Scenario) -> float:
    """The energy guard's tolerance [J] (``physics.guard.ENERGY_TOLERANCE``), measured in docs/envelope.md:

    - ``ENERGY_TOLERANCE`` of the energy in play, the impact energy plus the most work the external force can do
      along the cylinder (``|F_ext| (V1_0 + V2_0) / A``);
    - ``GAS_ENERGY_TOLERANCE`` of the gas's initial internal energy (RK4's error on the gas's own energy, which
      dominates for impacts of millijoules: 94 J of gas in Table 2's absorber);
    - for the unilateral linear contact with damping, ``RECONTACT_TOLERANCE z^2`` of the energy in play, with
      ``z = c_c MAX_SUBSTEP_S / mu``: its force jumps from 0 to ``c_c`` times the closing speed when the objects
      meet again inside a sub-step (no event there, unlike the first arrival), an error measured at up to
      0.03 z^2 of the energy in play (a light object thrown back into a heavy one).
    """
    in_play_j = energy_in_play_j(scenario, absorber)
    rel = guard.ENERGY_TOLERANCE
    if scenario.has_second_impact and scenario.contact_law == "linear" and not scenario.contact_bonded:
        mu = scenario.mass * scenario.second_mass / (scenario.mass + scenario.second_mass)
        rel += guard.RECONTACT_TOLERANCE * (scenario.contact_damping * MAX_SUBSTEP_S / mu) ** 2
    return rel * in_play_j + guard.GAS_ENERGY_TOLERANCE * absorber.gas_energy0_j


def guard_reason(bits: int, out: np.ndarray, state: np.ndarray, prm: np.ndarray) -> str:
    """What the physical guard found in one row, in words."""
    reasons = []
    if bits & guard.GUARD_NEGATIVE_GAS:
        reasons.append(f"gas masses {state[S_M1]:.3g}, {state[S_M2]:.3g} kg and temperatures {state[S_T1]:.3g}, "
                       f"{state[S_T2]:.3g} K (top, bottom) must stay positive")
    if bits & guard.GUARD_ENERGY:
        reasons.append(f"the energy balance is off by {out[O_ENERGY_RESIDUAL]:.3g} J, more than its tolerance "
                       f"{prm[P_ETOL]:.3g} J (energy_tolerance_j)")
    if bits & guard.GUARD_SUBSTEP_CAP:
        reasons.append("the state needs more RK4 sub-steps than the cap allows")
    return "; ".join(reasons)
