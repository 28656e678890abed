"""Incremental valve actions (agent side): the policy moves the valve instead of placing it.

With ``valve_increment = s`` (a fraction of ``A_max`` per control step) the policy's action ``b`` in [-1, 1]
becomes the env action for the opening ``clip(A_prev / A_max + s b, 0, 1)``, where ``A_prev`` is the opening of
the last step, read from the observation (channel 7). Holding a constant force needs a smoothly varying
opening; as increments, that is a small, nearly constant action with feedback around it, which an MLP policy
learns more precisely than the absolute opening. The env and its action space are unchanged: this is part of
the agent's pipeline, like its observation features, and ``agents.policy`` applies it at evaluation.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from impact_gym.observation import OBS_SCALES

VALVE_CHANNEL = 7


def absolute_action(increment: np.ndarray, raw_obs: np.ndarray, valve_area_max_m2: float,
                    step_frac: float) -> np.ndarray:
    """Policy increments ``(n, 1)`` and the raw observations ``(n, 9)`` they answer to -> env actions ``(n, 1)``."""
    prev = np.asarray(raw_obs, dtype=np.float64)[:, VALVE_CHANNEL] * OBS_SCALES[VALVE_CHANNEL] / valve_area_max_m2
    b = np.clip(np.asarray(increment, dtype=np.float64).reshape(len(prev)), -1.0, 1.0)
    frac = np.clip(prev + step_frac * b, 0.0, 1.0)
    return (2.0 * frac - 1.0).astype(np.float32).reshape(-1, 1)


class VecIncrementalValve(VecEnvWrapper):
    """SB3 vec-env wrapper turning increments into openings; must sit directly on the raw observations."""

    def __init__(self, venv, valve_area_max_m2: float, step_frac: float) -> None:
        if not 0.0 < step_frac <= 2.0:
            raise ValueError(f"valve_increment must be in (0, 2] (fraction of A_max per step), got {step_frac!r}")
        super().__init__(venv)
        self.valve_area_max_m2, self.step_frac = valve_area_max_m2, step_frac
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(absolute_action(actions, self._obs, self.valve_area_max_m2, self.step_frac))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs  # for finished envs this is already the next episode's first observation (valve closed)
        return obs, rewards, dones, infos
