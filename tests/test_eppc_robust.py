"""eppc-robust (and hpc-robust): EPPC's (HPC's) decisions on ideal sensors, per-sub-env estimators (vector =
single), parameter checks, a lab episode held near the ideal oracle, and the terminal margin."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import impact_gym
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.episode import run_episode
from impact_gym.baselines.eppc_robust import EPPCRobust, planned_stroke_end
from impact_gym.baselines.estimation import EstimatorParams
from impact_gym.baselines.oracle_reference import oracle_peak_force
from impact_gym.baselines.suites import random_suite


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


def test_terminal_margin_follows_the_estimators_uncertainty() -> None:
    """The planned stroke end is ``terminal_margin_sigmas`` displacement stds before the stop's face: a fraction of
    a micrometre on ideal sensors (EPPC's plan), about a millimetre on harsh ones; closer to the face than the
    margin allows, it is ``terminal_share`` of the stroke left (finite target, no early full opening)."""
    ends = {}
    for realism in ("ideal", "harsh"):
        env = gym.make(impact_gym.ENV_ID, realism=realism)
        ctrl = make_controller("eppc-robust", env)
        obs, _ = env.reset(seed=3, options={"scenario": "single-nominal"})
        for _ in range(100):  # 10 ms: mid-stroke
            action, _ = ctrl.predict(obs)
            obs, *_ = env.step(action)
        sigma_u = float(np.sqrt(ctrl._estimator_for(0).p[0, 0]))
        ends[realism] = (ctrl._memory[0]["planned_stroke_end"], sigma_u)
        face = env.unwrapped.absorber.stop_position_m
    assert face - ends["ideal"][0] < 1e-6
    end, sigma_u = ends["harsh"]
    assert 0.3e-3 < face - end < 3e-3
    assert face - end == pytest.approx(30.0 * sigma_u, rel=0.05)  # sigma_u one sample later: within 5 %
    assert planned_stroke_end(0.0915, face, 1e-3, 0.5) == pytest.approx(0.0915 + 0.25e-3)  # half the 0.5 mm left
    assert planned_stroke_end(0.05, face, 1e-3, 0.5) == pytest.approx(face - 1e-3)


def test_terminal_margin_keeps_the_end_stop_out_of_the_peak() -> None:
    """A harsh episode (development seed 500, scenario 6) where EPPC's plan on the estimate reaches the end stop
    with the object still moving (the stop's force 86 % of the peak): with the margin the peak is the gas force,
    under 40 % of it."""
    env = gym.make(impact_gym.ENV_ID, realism="harsh")
    entry = random_suite(7, seed=500)[6]
    peaks, stop_shares = [], []
    for sigmas in (0.0, 30.0):
        ctrl = make_controller("eppc-robust", env, terminal_margin_sigmas=sigmas, failsafe_until_s=0.0)
        obs, _ = env.reset(seed=entry.seed, options={"scenario": entry.scenario})
        forces = []
        while True:
            action, _ = ctrl.predict(obs)
            obs, _, term, trunc, info = env.step(action)
            forces.append((info["force_abs"], info["force_stop"]))
            if term or trunc:
                break
        f = np.array(forces)
        k = int(np.argmax(f[:, 0]))
        peaks.append(f[k, 0])
        stop_shares.append(f[k, 1] / f[k, 0])
    assert stop_shares[0] > 0.5
    assert stop_shares[1] < 0.05
    assert peaks[1] < 0.4 * peaks[0]


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [("terminal_margin_m", -1e-3, "in [0, stroke / 2) m"), ("terminal_margin_sigmas", float("nan"), "in [0, 1000]"),
     ("terminal_share", 0.0, "in (0, 1]"), ("terminal_share", True, "in (0, 1]")],
)
def test_bad_terminal_margin_names_the_field(field: str, value, words: str) -> None:
    env = gym.make(impact_gym.ENV_ID)
    with pytest.raises(ValueError, match=rf"{field} must be {re.escape(words)}"):
        EPPCRobust.from_env(env, **{field: value})
