"""A reward term on the peak force, paid when the peak rises (``peak_reward: w`` in the YAML).

The env's reward is the tracking error of the optimal force path (``impact_gym.reward``); the benchmark scores
the peak force. A peak penalty paid once at the episode's end reaches the decisions that caused the peak
discounted by ``gamma^k`` over the remaining steps (0.99^300 = 0.05 for a 30 ms stroke at 0.1 ms), which a
residual policy starting at EPPC cannot learn from. Paid as the running peak rises instead,

    r_peak,t = -w (P_t - P_(t-1)) / F_ref,   P_t = max force of the episode so far, P_0 = 0,

it sums over an episode to ``-w P / F_ref`` (``F_ref = E_imp / d``, the scenario's ideal constant force of
``impact_gym.reward``), the peak force ratio's numerator on the reward's scale, and falls at the step where
the peak is made. Training-only: the env and the evaluation are unchanged (the harness scores the env's reward).

``VecPeakReward`` reads the running peak from the native env's kernel batch (``simulator.peak_force``, the
quantity ``info["peak_force"]`` reports: true state, not sensors), and the final one from the episode-end
infos of ``NativeVecEnv``, which resets a finished sub-env within the same step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from impact_gym.physics.params import P_FREF


class VecPeakReward(VecEnvWrapper):
    """Adds ``r_peak`` (module docstring) with weight ``weight`` to the rewards of a native-backed vec env."""

    def __init__(self, venv: Any, simulator: Any, weight: float) -> None:
        if not (isinstance(weight, (int, float)) and not isinstance(weight, bool) and 0.0 <= weight < np.inf):
            raise ValueError(f"peak_reward must be a finite number >= 0 (the weight w), got {weight!r}")
        super().__init__(venv)
        self.sim = simulator
        self.weight = float(weight)
        self._peak = np.zeros(self.num_envs)
        self._f_ref = np.ones(self.num_envs)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._peak = self.sim.peak_force.copy()
        self._f_ref = self.sim.prm[:, P_FREF].copy()
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        peak = self.sim.peak_force.copy()
        for i in np.flatnonzero(dones):  # reset already: the ended episode's peak is in its final info
            peak[i] = infos[i]["peak_force"]
        rise = np.maximum(peak - self._peak, 0.0)
        rewards = rewards - (self.weight * rise / self._f_ref).astype(np.float32)
        self._peak = np.where(dones, self.sim.peak_force, peak)
        self._f_ref = self.sim.prm[:, P_FREF].copy()  # the next step's episode (new for the finished ones)
        return obs, rewards, dones, infos
