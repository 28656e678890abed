"""Passive absorbers: a fixed valve opening for the whole impact.

``Passive`` (``"passive"``) holds one opening ``area_m2`` from the first contact to the end (7.3 mm^2 by
default, the best fixed orifice of the nominal case in ``shared/reference/facts.md``). It is the
non-adaptive reference of the paper's introduction: with a fixed orifice the force is set by the flow law
(Saint-Venant-Wantzel, ``impact_gym.physics.flow``) and the piston velocity, so it cannot be flat, and an
orifice tuned for one mass is too small or too large for another.

``PassiveTuned`` (``"passive-tuned"``) is ``Passive`` at the opening tuned for the env's absorber and control
period; the tuning plays harness episodes, so it is done outside the controller, by
``impact_gym.baselines.passive_tuning.tuned_passive`` (the registry's entry point of ``"passive-tuned"``).
"""

from __future__ import annotations

import math
from typing import Any

from impact_gym.physics.params import AbsorberParams

from .base import Controller

DEFAULT_PASSIVE_AREA_M2 = 7.3e-6


class Passive(Controller):
    """Fixed opening ``area_m2`` [m^2] throughout; it must be in ``[0, A_max]`` (a ``ValueError`` otherwise)."""

    name = "passive"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        area_m2: float = DEFAULT_PASSIVE_AREA_M2,
    ) -> None:
        super().__init__(valve_area_max_m2, control_period_s, absorber)
        if not (isinstance(area_m2, (int, float)) and math.isfinite(area_m2) and area_m2 >= 0.0):
            raise ValueError(f"area_m2 must be a finite number >= 0 m^2, got {area_m2!r}")
        if area_m2 > valve_area_max_m2:
            raise ValueError(
                f"area_m2 = {area_m2:g} m^2 is above the valve's largest opening {valve_area_max_m2:g} m^2"
            )
        self.area_m2 = float(area_m2)

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """The fixed opening [m^2], whatever the measurement."""
        return self.area_m2


class PassiveTuned(Passive):
    """``Passive`` at the tuned opening ``area_m2`` (``impact_gym.baselines.passive_tuning.tuned_passive`` finds it
    and builds this controller)."""

    name = "passive-tuned"
