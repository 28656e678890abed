"""What both envs expose about themselves: the absorber's design (public) and the kernel batch behind them."""

from __future__ import annotations

from typing import Any

from .absorber_batch import AbsorberBatch
from .physics.params import AbsorberParams


class AbsorberEnvFacts:
    """What both envs expose about themselves (``config`` and ``_sim`` are set by the env).

    ``absorber``, ``valve_area_max`` and ``control_period_s`` are the absorber's design: public facts a
    controller may use. ``simulator`` is the kernel batch behind the env: privileged (oracle, harness).
    """

    config: Any
    _sim: AbsorberBatch

    @property
    def absorber(self) -> AbsorberParams:
        return self.config.absorber

    @property
    def valve_area_max(self) -> float:
        """Largest valve opening A_max [m^2]."""
        return self.config.absorber.valve_area_max_m2

    @property
    def control_period_s(self) -> float:
        """Control period [s]: how long each action holds the valve."""
        return self.config.control_period_s

    @property
    def simulator(self) -> AbsorberBatch:
        """The kernel batch behind this env (privileged)."""
        return self._sim
