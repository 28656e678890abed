"""The controller interface shared by every scripted baseline: stable-baselines3's ``predict``.

A controller sees only the observation (decoded to SI units with ``impact_gym.decode_observation``): no true
mass, no disturbance, no knowledge of a second impact. It returns the Gymnasium action in ``[-1, 1]`` that
maps linearly to the valve area ``A_v = (a + 1) / 2 * A_max``. ``predict`` accepts one observation ``(9,)`` or a
batch ``(n, 9)`` (one vector env), keeping a separate memory per sub-environment, so a scripted controller
and an SB3 model are interchangeable in the harness.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from impact_gym.action import area_to_action
from impact_gym.observation import decode_observation
from impact_gym.physics.params import AbsorberParams


class Controller(ABC):
    """Base class: subclasses implement ``decide(measurement, memory) -> valve area [m^2]``."""

    name: str = "controller"
    #: True only for controllers that read the simulator's hidden state (the oracle).
    privileged: bool = False

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
    ) -> None:
        if not valve_area_max_m2 > 0.0:
            raise ValueError(f"valve_area_max_m2 must be > 0 m^2, got {valve_area_max_m2!r}")
        if not control_period_s > 0.0:
            raise ValueError(f"control_period_s must be > 0 s, got {control_period_s!r}")
        self.valve_area_max_m2 = float(valve_area_max_m2)
        self.control_period_s = float(control_period_s)
        self.absorber = absorber if absorber is not None else AbsorberParams()
        self._memory: dict[int, dict[str, Any]] = {}

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> Controller:
        """Build for an env (single or vector): its valve range, control period and nominal absorber."""
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        return cls(
            valve_area_max_m2=base.valve_area_max,
            control_period_s=base.control_period_s,
            absorber=base.absorber,
            **kwargs,
        )

    def reset(self) -> None:
        """Forget everything about the current episode(s)."""
        self._memory.clear()

    def memory(self, index: int = 0) -> dict[str, Any]:
        """What the controller keeps about sub-env ``index``'s episode (read-only view for the harness)."""
        return self._memory.get(index, {})

    def area_to_action(self, area_m2: float) -> float:
        """Valve area [m^2] to the action in [-1, 1] (the inverse of the env's linear map), clipped to range."""
        return float(area_to_action(area_m2, self.valve_area_max_m2))

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style policy call: actions of shape ``(1,)`` for one observation, ``(n, 1)`` for a batch."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None, :] if single else obs
        starts = np.zeros(len(batch), dtype=bool)
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (len(batch),))
        actions = np.empty((len(batch), 1), dtype=np.float32)
        for i, row in enumerate(batch):
            if starts[i]:
                self._memory.pop(i, None)
            memory = self._memory.setdefault(i, {})
            area = self.decide(decode_observation(row), memory)
            actions[i, 0] = self.area_to_action(area)
        return (actions[0] if single else actions), state

    @abstractmethod
    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve area [m^2] for the coming control step from one decoded observation and this env's memory."""
