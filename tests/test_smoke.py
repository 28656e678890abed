"""Smoke checks that the package registers and runs an episode end to end."""

import gymnasium as gym
import numpy as np

import impact_gym


def test_closed_valve_nominal_matches_analytic_stop() -> None:
    # facts.md: closed valve, 5 kg at 5 m/s: stops at 70.7 mm after 20.7 ms with a 2642 N peak.
    env = gym.make(impact_gym.ENV_ID)
    env.reset(seed=0, options={"scenario": "single-nominal"})
    while True:
        _, _, terminated, truncated, info = env.step(np.array([-1.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and not info["bottomed_out"]
    assert abs(info["max_displacement"] - 0.0707) < 0.5e-3
    assert abs(info["peak_force"] - 2642.0) / 2642.0 < 0.005
    assert abs(info["time"] - 0.0207) < 0.3e-3  # the step after the stop is played (env -v1)
