"""Env configuration: the defaults, and their validation shared by the single and the vector env."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .coerce import dataclass_from
from .envelope import check_randomization, check_with_absorber
from .physics.params import AbsorberParams
from .realism import RealismParams
from .reward import RewardParams
from .scenario import RandomizationSpec, Scenario, resolve_scenario

#: Control period [s]. The paper gives none; its outlook names fast piezoelectric valves and FPGA control, and
#: at 0.1 ms (10 kHz) a 20-40 ms impact spans 200-400 decisions, fine enough for EPPC's one-step prediction
#: (paper Eqs. 31-37 assume the force changes little within a step: its "static conditions of equivalence").
DEFAULT_CONTROL_PERIOD_S = 1e-4
CONTROL_PERIOD_RANGE_S = (1e-6, 1e-2)
#: Time limit [s]: the slowest default impact (3 m/s) needs about 2 d / v = 63 ms on the optimal path.
DEFAULT_MAX_EPISODE_TIME_S = 0.15


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an env instance (validated). ``scenario`` fixes the scenario of every reset."""

    absorber: AbsorberParams
    control_period_s: float
    max_episode_time_s: float
    randomization: RandomizationSpec
    reward: RewardParams
    scenario: Scenario | None
    realism: RealismParams = RealismParams()  # sensors, valve, faults, leakage (realism.py); ideal

    def check_scenario(self, spec: str | Mapping[str, Any] | Scenario) -> Scenario:
        """A scenario given by the user (reset options, ``scenario=``), validated against this config too."""
        sc = resolve_scenario(spec)
        check_with_absorber(sc, self.absorber)
        if sc.has_second_impact and not sc.second_time < self.max_episode_time_s:  # type: ignore[operator]
            raise ValueError(
                f"scenario.second_time must be < max_episode_time_s = {self.max_episode_time_s:g} s (the second "
                f"object would never arrive), got {sc.second_time!r}"
            )
        return sc

    @classmethod
    def build(
        cls,
        absorber: AbsorberParams | Mapping[str, Any] | None = None,
        control_period_s: float = DEFAULT_CONTROL_PERIOD_S,
        max_episode_time_s: float = DEFAULT_MAX_EPISODE_TIME_S,
        randomization: RandomizationSpec | Mapping[str, Any] | None = None,
        reward: RewardParams | Mapping[str, Any] | None = None,
        scenario: str | Mapping[str, Any] | Scenario | None = None,
        realism: str | Mapping[str, Any] | RealismParams | None = None,
    ) -> EnvConfig:
        lo, hi = CONTROL_PERIOD_RANGE_S
        if not isinstance(control_period_s, (int, float)) or not (lo <= control_period_s <= hi):
            raise ValueError(f"control_period_s must be a number in [{lo:g}, {hi:g}] s, got {control_period_s!r}")
        if not isinstance(max_episode_time_s, (int, float)) or not math.isfinite(max_episode_time_s) or not (
            control_period_s <= max_episode_time_s <= 10.0
        ):
            raise ValueError(
                f"max_episode_time_s must be in [control_period_s, 10] s = [{control_period_s:g}, 10], "
                f"got {max_episode_time_s!r}"
            )
        config = cls(
            absorber=dataclass_from(AbsorberParams, absorber, "absorber"),
            control_period_s=float(control_period_s),
            max_episode_time_s=float(max_episode_time_s),
            randomization=RandomizationSpec.from_any(randomization),
            reward=dataclass_from(RewardParams, reward, "reward"),
            scenario=None if scenario is None else resolve_scenario(scenario),
            realism=RealismParams.from_any(realism),
        )
        if config.scenario is not None:
            config.check_scenario(config.scenario)
        check_randomization(config.randomization, config.absorber, config.max_episode_time_s)
        return config
