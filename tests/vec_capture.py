"""A pass-through SB3 vec-env wrapper that keeps the last actions sent to the env below it (the valve-map tests)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper


class Capture(VecEnvWrapper):
    """``sent``: the actions of the last ``step_async``, as the env received them."""

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions):
        self.sent = np.array(actions, copy=True)
        self.venv.step_async(actions)

    def step_wait(self):
        return self.venv.step_wait()
