"""eppc-robust (and hpc-robust): EPPC's (HPC's) decisions on ideal sensors, per-sub-env estimators (vector =
single), parameter checks, and a lab episode held near the ideal oracle."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import impact_gym
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.episode import run_episode
from impact_gym.baselines.eppc_robust import EPPCRobust
from impact_gym.baselines.estimation import EstimatorParams
from impact_gym.baselines.oracle_reference import oracle_peak_force


@pytest.mark.parametrize("scenario", ["single-nominal", "single-viscous", "double-10.4ms", "double-6.8ms"])
def test_on_ideal_sensors_it_is_eppc(scenario: str) -> None:
    """No realism: the estimate is the measurement, the peak force within 0.5 % of EPPC's."""
    env = gym.make(impact_gym.ENV_ID)
    peaks = [run_episode(env, make_controller(name, env), scenario).record["peak_force"]
             for name in ("eppc", "eppc-robust")]
    assert peaks[1] == pytest.approx(peaks[0], rel=5e-3)


@pytest.mark.parametrize("scenario", ["single-nominal", "double-10.4ms"])
def test_hpc_robust_on_ideal_sensors_is_hpc_analog(scenario: str) -> None:
    env = gym.make(impact_gym.ENV_ID)
    # The force while it is held (env -v1: HPC reaches the end stop at the end, and the stop's spike there
    # magnifies any difference in the approach: 1352 against 1359 N on single-nominal).
    face = env.unwrapped.absorber.stop_position_m
    peaks = []
    for name in ("hpc-analog", "hpc-robust"):
        trace = run_episode(env, make_controller(name, env), scenario).trace
        peaks.append(float(trace["force_abs"][trace["displacement"] < face - 1e-3].max()))
    assert peaks[1] == pytest.approx(peaks[0], rel=5e-3)


def test_lab_episode_near_the_oracle() -> None:
    """lab sensors and valve on the nominal impact: within 8 % of the ideal oracle (EPPC: about 1.3 here)."""
    env = gym.make(impact_gym.ENV_ID, realism="lab")
    rec = run_episode(env, make_controller("eppc-robust", env), "single-nominal", seed=2,
                      oracle_peak_force=oracle_peak_force("single-nominal")).record
    assert not rec["bottomed_out"]
    assert rec["peak_force_ratio"] <= 1.08, rec["peak_force_ratio"]


def test_vector_env_matches_single_envs() -> None:
    """One controller on a 3-env lab vector env acts as one controller per single env seeded seed + i."""
    seed = 11
    vec = gym.make_vec(impact_gym.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", realism="lab")
    singles = [gym.make(impact_gym.ENV_ID, realism="lab") for _ in range(3)]
    ctrl = make_controller("eppc-robust", singles[0])
    own = [make_controller("eppc-robust", env) for env in singles]
    obs, _ = vec.reset(seed=seed)
    sobs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    for step in range(120):
        actions, _ = ctrl.predict(obs, episode_start=np.full(3, step == 0))
        for i, env in enumerate(singles):
            a, _ = own[i].predict(sobs[i], episode_start=np.array([step == 0]))
            np.testing.assert_array_equal(actions[i], a.reshape(-1))
            sobs[i], *_ = env.step(a)
        obs, _, term, trunc, _ = vec.step(actions)
        if (term | trunc).any():
            break
    vec.close()


def test_a_new_episode_restarts_the_estimator() -> None:
    """Two episodes without ``episode_start``: the second plays as with a fresh controller (the clock restarts)."""
    env = gym.make(impact_gym.ENV_ID, realism="lab")

    def areas(ctrl: EPPCRobust) -> list[float]:
        obs, _ = env.reset(seed=5, options={"scenario": "single-nominal"})
        out = []
        while True:
            a, _ = ctrl.predict(obs)
            out.append(float(a[0]))
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                return out

    used = EPPCRobust.from_env(env)
    areas(used)
    assert areas(used) == areas(EPPCRobust.from_env(env))


def test_bad_parameters_name_the_field() -> None:
    env = gym.make(impact_gym.ENV_ID)
    with pytest.raises(ValueError, match="compensate_valve must be true or false"):
        EPPCRobust.from_env(env, compensate_valve="yes")
    with pytest.raises(ValueError, match="estimator must be an EstimatorParams"):
        EPPCRobust.from_env(env, estimator={"noise_std_a": 1.0})
    with pytest.raises(ValueError, match="horizon_steps must be in"):
        EPPCRobust.from_env(env, horizon_steps=0.5)
    with pytest.raises(ValueError, match=r"EstimatorParams\.bias_a must be >= 0"):
        EPPCRobust.from_env(env, estimator=EstimatorParams(bias_a=-1.0))
