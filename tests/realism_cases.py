"""Shared cases of the realism tests (``test_realism.py``, ``test_realism_valve.py``): the env, actions, rollouts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import impact_gym
from impact_gym.physics.params import AbsorberParams

DT = 1e-4
A_MAX = AbsorberParams().valve_area_max_m2
NOMINAL = {"scenario": "single-nominal"}
# Observation channel -> the true value in info.
TRUE_KEYS = {"displacement_m": "displacement", "velocity_m_s": "velocity", "acceleration_m_s2": "acceleration",
             "pressure_top_pa": "pressure_top", "pressure_bottom_pa": "pressure_bottom",
             "valve_area_m2": "valve_area", "time_s": "time"}
ZERO9 = (0.0,) * 9


def make(**kwargs) -> gym.Env:
    return gym.make(impact_gym.ENV_ID, **kwargs)


def act(a: float) -> np.ndarray:
    return np.array([a], dtype=np.float32)


def area_of(a: float) -> float:
    return (float(np.float32(a)) + 1.0) * 0.5 * A_MAX


def rollout(env, seed, n_steps, action_seed=0, low=-1.0, high=-0.2, options=None):
    """(obs, reward, terminated, truncated, info) per step from reset, resetting (no seed) at episode ends."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed, options=options)
    steps = [(obs, 0.0, False, False, info)]
    for _ in range(n_steps):
        obs, r, te, tr, info = env.step(act(rng.uniform(low, high)))
        steps.append((obs, r, te, tr, info))
        if te or tr:
            obs, info = env.reset(options=options)
            steps.append((obs, 0.0, False, False, info))
    return steps


def episode(env, actions, seed=0, options=NOMINAL):
    """One episode with ``actions[k]`` at step k (the last one held): reset info + per-step (obs, info)."""
    obs0, info0 = env.reset(seed=seed, options=options)
    obs, infos = [obs0], [info0]
    for k in range(2000):
        o, _, te, tr, info = env.step(act(actions[min(k, len(actions) - 1)]))
        obs.append(o)
        infos.append(info)
        if te or tr:
            break
    return np.array(obs), infos
