"""Observation preprocessing of the agents: derived features computed from the observation alone.

The agent sees exactly what the scripted controllers see (the 9 sensor channels). An MLP finds products and
quotients of inputs hard to learn, so the preprocessing appends what a control engineer computes from the
same measurements (no privileged information):

| feature                    | definition (SI from ``decode_observation``)                     | scale    |
|----------------------------|------------------------------------------------------------------|----------|
| pneumatic force            | F_p = A (p_bottom - p_top)                                       | 1 kN     |
| equivalent mass            | M_eq = -F_p / a (Eq. 36), 0 where a >= 0, limited to [0, 50 kg]  | 10 kg    |
| optimal deceleration       | v+^2 / (2 max(d - u, 1 mm))                                      | 1e3 m/s^2|
| estimated target force     | M_eq v+^2 / (2 (d - u)) (Eq. 37)                                 | 1 kN     |
| relative force error       | (F_p - target) / max(target, 100 N), limited to [-10, 10]        | 1        |

One function, ``absorber_features``, serves training (``AbsorberFeatures`` for single envs and rl-zoo3's
``env_wrapper``, ``VecAbsorberFeatures`` for the native vector env) and evaluation (``agents.policy``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from impact_gym.observation import N_OBS, OBS_SCALES
from impact_gym.physics.params import AbsorberParams

N_FEATURES = 5
MASS_LIMIT_KG = 50.0


def absorber_features(obs: np.ndarray, absorber: AbsorberParams | None = None) -> np.ndarray:
    """Observations ``(..., 9)`` to ``(..., 9 + 5)`` float32: the raw channels then the derived features."""
    absorber = absorber or AbsorberParams()
    raw = np.asarray(obs, dtype=np.float32)
    si = raw.astype(np.float64) * OBS_SCALES
    u, v, acc = si[..., 0], si[..., 1], si[..., 2]
    f_p = absorber.piston_area_m2 * (si[..., 4] - si[..., 3])
    with np.errstate(divide="ignore", invalid="ignore"):
        m_eq = np.where(acc < -1e-6, -f_p / np.where(acc < -1e-6, acc, -1.0), 0.0)
    m_eq = np.clip(m_eq, 0.0, MASS_LIMIT_KG)
    vp = np.maximum(v, 0.0)
    decel_opt = vp * vp / (2.0 * np.maximum(absorber.stroke_m - u, 1e-3))
    target = m_eq * decel_opt
    rel_err = np.clip((f_p - target) / np.maximum(target, 100.0), -10.0, 10.0)
    extra = np.stack([f_p / 1e3, m_eq / 10.0, decel_opt / 1e3, target / 1e3, rel_err], axis=-1)
    return np.concatenate([raw, extra.astype(np.float32)], axis=-1)


def _feature_space() -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(N_OBS + N_FEATURES,), dtype=np.float32)


class AbsorberFeatures(gym.ObservationWrapper):
    """Single-env wrapper appending ``absorber_features`` (usable as rl-zoo3's ``env_wrapper``)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = _feature_space()
        self._absorber = env.unwrapped.absorber

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return absorber_features(observation, self._absorber)


class VecAbsorberFeatures(VecEnvWrapper):
    """SB3 vec-env wrapper appending ``absorber_features`` to every observation (terminal ones included)."""

    def __init__(self, venv, absorber: AbsorberParams | None = None) -> None:
        super().__init__(venv, observation_space=_feature_space())
        self._absorber = absorber or AbsorberParams()

    def reset(self) -> np.ndarray:
        return absorber_features(self.venv.reset(), self._absorber)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = absorber_features(info["terminal_observation"], self._absorber)
        return absorber_features(obs, self._absorber), rewards, dones, infos
