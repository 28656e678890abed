"""Agents' valve maps and model features (``impact_gym.agents.actions``, ``features``): incremental, hold, rate and
EPPC-residual actions do what their docs say, the hold opening holds the force, and training and evaluation apply
the same map."""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from agent_cases import SHORT, short_conf
from vec_capture import Capture

import impact_gym
from impact_gym.agents.policy import AgentController
from impact_gym.agents.train import train
from impact_gym.agents.vec_adapter import NativeVecEnv
from impact_gym.agents.zoo_config import HYPERPARAMS_DIR, load_hyperparams

os.environ.setdefault("OMP_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]



def test_incremental_valve_agent_moves_the_valve_by_bounded_steps(tmp_path: Path) -> None:
    """With ``valve_increment`` the policy's action moves the opening by at most that fraction of A_max per step,
    in training (the vec wrapper) and at evaluation (AgentController), which replays the same rule."""
    from impact_gym.agents.actions import absolute_action

    obs = np.zeros((2, 9), dtype=np.float32)
    obs[:, 7] = 1.0  # 10 mm^2 open last step
    acts = absolute_action(np.array([[1.0], [-1.0]]), obs, 30e-6, 0.2)
    np.testing.assert_allclose((acts[:, 0] + 1.0) / 2.0 * 30e-6, [10e-6 + 6e-6, 10e-6 - 6e-6], rtol=1e-6)

    conf = short_conf(tmp_path, "ppo", **SHORT["ppo"], valve_increment=0.1)
    out = train("ppo", 512, seed=6, out=tmp_path / "run", conf_file=conf, eval_freq=0, progress_bar=False,
                tensorboard=False)
    agent = AgentController.load(out)
    assert agent.valve_increment == 0.1
    env = gym.make(impact_gym.ENV_ID)
    obs, info = env.reset(seed=0, options={"scenario": "single-nominal"})
    agent.reset()
    prev, start, steps = 0.0, True, 0
    while True:
        action, _ = agent.predict(obs, episode_start=np.array([start]))
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        assert abs(info["valve_area"] - prev) <= 0.1 * 30e-6 * (1 + 1e-5)
        prev, steps = info["valve_area"], steps + 1
        if terminated or truncated:
            break
    assert steps > 10


def _eppc_hold_states(n_steps: int = 150) -> tuple[gym.Env, list[np.ndarray], list[float]]:
    """Observations of EPPC's run on the nominal case and the opening it applied after each of them."""
    from impact_gym.baselines.controllers import make_controller

    env = gym.make(impact_gym.ENV_ID)
    ctl = make_controller("eppc", env)
    obs, _ = env.reset(seed=0, options={"scenario": "single-nominal"})
    observations, areas = [], []
    for _ in range(n_steps):
        action, _ = ctl.predict(obs)
        observations.append(obs)
        obs, _, _, _, info = env.step(action)
        areas.append(info["valve_area"])
    return env, observations, areas


def test_model_features_hold_opening_is_what_holds_the_force() -> None:
    """The "model" feature set's hold opening equals EPPC's applied opening in its hold phase (EPPC holds the
    force constant there), and applying it for one step from a held state keeps the pneumatic force."""
    from impact_gym.agents.features import FEATURE_SETS, absorber_features, feature_width, hold_area
    from impact_gym.observation import OBS_SCALES

    env, observations, areas = _eppc_hold_states()
    absorber = env.unwrapped.absorber
    x = absorber_features(np.array(observations), absorber, "model")
    assert x.shape == (len(observations), feature_width("model")) == (len(observations), 9 + FEATURE_SETS["model"])
    np.testing.assert_array_equal(x[:, :14], absorber_features(np.array(observations), absorber))  # basic prefix
    assert x[0, -1] == 1.0  # first contact: equal pressures, no flow can hold the force, A_hold = A_max
    rebound = np.array(observations[100:101])
    rebound[0, 1] = -rebound[0, 1]  # the same state moving out of the absorber: nothing to hold
    assert absorber_features(rebound, absorber, "model")[0, -1] == -1.0
    hold = hold_area(np.array(observations, dtype=np.float64) * OBS_SCALES, absorber)
    held = slice(100, 150)  # 10-15 ms: EPPC holds 809 N (the closed phase ends at 8.6 ms)
    np.testing.assert_allclose(hold[held], np.array(areas)[held], rtol=0.01)
    # One step of the hold opening from a held state: the force moves far less than with the valve closed.
    env.reset(seed=0, options={"scenario": "single-nominal"})
    sim = env.unwrapped.simulator
    for area in areas[:120]:
        env.step(np.array([2.0 * area / absorber.valve_area_max_m2 - 1.0], dtype=np.float32))
    state = sim.state.copy()
    changes = {}
    for name, area in (("hold", float(hold[120])), ("closed", 0.0)):
        sim.state[:] = state
        f0 = None
        for _ in range(5):
            _, _, _, _, info = env.step(np.array([2.0 * area / absorber.valve_area_max_m2 - 1.0], dtype=np.float32))
            f0 = info["force_pneumatic"] if f0 is None else f0
        changes[name] = abs(info["force_pneumatic"] - f0) / f0
    assert changes["hold"] < 0.01 < changes["closed"]


def test_hold_relative_actions_scale_the_hold_opening(tmp_path: Path) -> None:
    """``valve_action: hold``: b <= 0 closes, b = 1/2 applies the hold opening, b = 1 opens fully, in
    training (the vec wrapper) and at evaluation (AgentController), which replays the same rule."""
    from impact_gym.agents.actions import hold_relative_action
    from impact_gym.agents.features import hold_area
    from impact_gym.observation import OBS_SCALES

    env, observations, _ = _eppc_hold_states(130)
    absorber = env.unwrapped.absorber
    obs = np.array(observations[110:113])
    hold = hold_area(obs.astype(np.float64) * OBS_SCALES, absorber)
    assert np.all(hold > 5e-6)
    a_max = absorber.valve_area_max_m2
    for b, expected in ((-1.0, 0.0 * hold), (0.0, 0.0 * hold), (0.25, 0.5 * hold), (0.5, hold),
                        (0.75, 0.5 * (hold + a_max)), (1.0, a_max + 0.0 * hold)):
        act = hold_relative_action(np.full((3, 1), b), obs, absorber)
        np.testing.assert_allclose((act[:, 0] + 1.0) / 2.0 * a_max, expected, rtol=1e-5, atol=1e-12)
    grid = hold_relative_action(np.linspace(-1, 1, 201)[:, None], np.repeat(obs[:1], 201, axis=0), absorber)
    assert np.all(np.diff(grid[:, 0]) >= 0.0)  # monotone in b
    with pytest.raises(ValueError, match="valve_action must be one of"):
        train("ppo", 256, seed=0, out=tmp_path / "bad",
              conf_file=short_conf(tmp_path, "ppo", **SHORT["ppo"], valve_action="relative"), eval_freq=0,
              progress_bar=False, tensorboard=False)

    conf = short_conf(tmp_path, "ppo", **SHORT["ppo"], valve_action="hold",
                       env_wrapper=[{"impact_gym.agents.features.AbsorberFeatures": {"feature_set": "model"}}])
    out = train("ppo", 512, seed=6, out=tmp_path / "run", conf_file=conf, eval_freq=0, progress_bar=False,
                tensorboard=False)
    agent = AgentController.load(out)
    assert (agent.valve_action, agent.feature_set) == ("hold", "model")
    assert agent.model.observation_space.shape == (2 * 15,)  # frame stack 2 of 9 + 6
    raw_outputs = []
    policy_predict = agent.model.predict

    def recording_predict(x, **kw):
        out = policy_predict(x, **kw)
        raw_outputs.append(np.clip(np.asarray(out[0], dtype=np.float64).reshape(-1, 1), -1.0, 1.0))
        return out

    agent.model.predict = recording_predict
    env = gym.make(impact_gym.ENV_ID)
    obs, info = env.reset(seed=0, options={"scenario": "single-nominal"})
    agent.reset()
    start, steps = True, 0
    while True:
        action, _ = agent.predict(obs, episode_start=np.array([start]))
        np.testing.assert_array_equal(action, hold_relative_action(raw_outputs[-1], obs[None], absorber)[0])
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    assert steps > 10


def test_feature_set_comes_from_the_rl_zoo_env_wrapper_entry() -> None:
    from impact_gym.agents.zoo_config import feature_set_of

    assert feature_set_of({}) == "basic"
    assert feature_set_of({"env_wrapper": "impact_gym.agents.features.AbsorberFeatures"}) == "basic"
    wrapper = "impact_gym.agents.features.AbsorberFeatures"
    assert feature_set_of({"env_wrapper": [{wrapper: {"feature_set": "model"}}]}) == "model"
    with pytest.raises(ValueError, match="feature_set must be one of"):
        feature_set_of({"env_wrapper": [{"impact_gym.agents.features.AbsorberFeatures": {"feature_set": "fancy"}}]})


@pytest.mark.parametrize("path", sorted((HYPERPARAMS_DIR / "experiments").glob("*.yml")), ids=lambda p: p.stem)
def test_experiment_configs_parse(path: Path) -> None:
    """The README's experiment configs load, and their feature set and valve action are known ones."""
    from impact_gym.agents.actions import check_valve_action
    from impact_gym.agents.zoo_config import algo_kwargs_from, feature_set_of

    hp = load_hyperparams(path.stem.split("_")[0], path)
    assert feature_set_of(hp) in ("model", "eppc", "eppc-robust")
    check_valve_action(str(hp.get("valve_action", "absolute")))  # raises for an unknown map
    assert "valve_action" not in algo_kwargs_from(hp)  # ours, not the algorithm's


def test_rate_actions_set_the_force_rate_on_the_force_scale() -> None:
    """``valve_action: rate``: from a held state of EPPC's nominal run, b = 1/2 holds the pneumatic force,
    b = 0.4 raises it at 0.2 F_s / tau and b = 0.6 lowers it at that rate (over a 10 us step);
    b = -1 closes the valve; the map is monotone in b."""
    from impact_gym.agents.actions import RATE_TIME_S, rate_action
    from impact_gym.agents.features import absorber_features

    _, _, areas = _eppc_hold_states(130)
    # A 10 us control period: the rate is the instantaneous one (the gas relaxes the force towards the held
    # level within a fraction of a millisecond, so over 0.1 ms the change is already a third smaller).
    env = gym.make(impact_gym.ENV_ID, control_period_s=1e-5)
    absorber = env.unwrapped.absorber
    sim = env.unwrapped.simulator
    a_max = absorber.valve_area_max_m2
    obs, info = env.reset(seed=0, options={"scenario": "single-nominal"})
    for k in range(1200):
        obs, _, _, _, info = env.step(np.array([2.0 * areas[k // 10] / a_max - 1.0], dtype=np.float32))
    state = sim.state.copy()
    np.testing.assert_array_equal(rate_action(np.array([[-1.0]]), obs[None], absorber), [[-1.0]])
    grid = rate_action(np.linspace(-1, 1, 201)[:, None], np.repeat(obs[None], 201, axis=0), absorber)
    assert np.all(np.diff(grid[:, 0]) >= 0.0)
    feats = absorber_features(obs[None], absorber)[0]
    f0 = info["force_pneumatic"]
    f_s = max(feats[9], feats[12]) * 1e3  # F_p and the target F* [N]
    unit = 0.2 * f_s / RATE_TIME_S * env.unwrapped.control_period_s  # [N] over one step at b = 0.4
    assert unit < 0.5 * 1.36e5 * env.unwrapped.control_period_s  # well below the closed rate (1.36e5 N/s here)
    for b, sign in ((0.5, 0.0), (0.4, 1.0), (0.6, -1.0)):
        sim.state[:] = state
        _, _, _, _, after = env.step(rate_action(np.array([[b]]), obs[None], absorber)[0])
        assert abs(after["force_pneumatic"] - f0 - sign * unit) < 0.1 * unit


def test_eppc_residual_at_zero_is_eppc_and_spans_the_valve() -> None:
    """``valve_action: eppc-residual``: with b = 0 the agent's env actions are EPPC's own, step by step through a
    double impact (so the residual's base is exactly the baseline it corrects); the ``eppc`` feature set's last
    column is the same action; b = -1 closes and b = 1 opens from any state; the map is monotone in b."""
    from impact_gym.agents.actions import eppc_residual_action
    from impact_gym.agents.features import absorber_features
    from impact_gym.baselines.eppc import EPPC

    env = gym.make(impact_gym.ENV_ID)
    absorber = env.unwrapped.absorber
    eppc = EPPC.from_env(env)
    obs, _ = env.reset(seed=0, options={"scenario": "double-6.8ms"})
    steps, tracked = 0, 0
    while True:
        expected, _ = eppc.predict(obs)
        np.testing.assert_array_equal(eppc_residual_action(np.zeros((1, 1)), obs[None], absorber)[0], expected)
        np.testing.assert_allclose(absorber_features(obs[None], absorber, "eppc")[0, -1], expected[0], atol=1e-6)
        tracked += int(-1.0 < expected[0] < 1.0)
        obs, _, terminated, truncated, _ = env.step(expected)
        steps += 1
        if terminated or truncated:
            break
    assert steps > 100 and tracked > 50  # long enough, and mostly in EPPC's tracking phase (partial openings)
    batch = np.repeat(obs[None], 201, axis=0)
    grid = eppc_residual_action(np.linspace(-1, 1, 201)[:, None], batch, absorber)
    assert grid[0, 0] == -1.0 and grid[-1, 0] == 1.0 and np.all(np.diff(grid[:, 0]) >= 0.0)


def test_eppc_residual_training_run_loads_with_its_map_and_features(tmp_path: Path) -> None:
    """A short ``eppc-residual`` run on a non-default control period: the saved agent restores the map, the
    ``eppc`` features (frame stack 2 of 9 + 7) and the period; its first policy stays near EPPC (SB3's policy
    head starts near 0), so on the nominal case it is within 10 % of EPPC's peak force."""
    from impact_gym.baselines.episode import run_episode
    from impact_gym.baselines.eppc import EPPC

    conf = short_conf(tmp_path, "ppo", **SHORT["ppo"], valve_action="eppc-residual",
                       env_kwargs={"control_period_s": 2e-4},
                       env_wrapper=[{"impact_gym.agents.features.AbsorberFeatures": {"feature_set": "eppc"}}])
    out = train("ppo", 512, seed=3, out=tmp_path / "run", conf_file=conf, eval_freq=0, progress_bar=False,
                tensorboard=False)
    agent = AgentController.load(out)
    assert (agent.valve_action, agent.feature_set, agent.control_period_s) == ("eppc-residual", "eppc", 2e-4)
    assert agent.model.observation_space.shape == (2 * 16,)
    env = gym.make(impact_gym.ENV_ID, control_period_s=2e-4)
    ours = run_episode(env, agent, "single-nominal").record["peak_force"]
    theirs = run_episode(env, EPPC.from_env(env), "single-nominal").record["peak_force"]
    assert abs(ours / theirs - 1.0) < 0.1


def test_eppc_residual_agent_at_zero_scores_as_eppc() -> None:
    """A residual agent whose policy outputs 0 is scored by the harness exactly as EPPC (same peak force)."""
    from impact_gym.baselines.episode import run_episode
    from impact_gym.baselines.eppc import EPPC

    class Zero:
        observation_space = None

        def predict(self, x, deterministic=True):
            return np.zeros((len(x), 1), dtype=np.float32), None

    agent = AgentController(Zero(), {"valve_action": "eppc-residual", "features": "eppc", "frame_stack": 2})
    env = gym.make(impact_gym.ENV_ID)
    eppc = EPPC.from_env(env)
    for name in ("single-nominal", "bouncing-10.4ms-contact-high"):
        ours, theirs = run_episode(env, agent, name).record, run_episode(env, eppc, name).record
        assert ours["peak_force"] == theirs["peak_force"] > 500.0
        assert ours["valve_travel"] == theirs["valve_travel"]


@pytest.mark.parametrize("valve_action", ["hold", "rate", "eppc-residual"])
def test_valve_maps_are_the_same_in_training_and_evaluation(valve_action: str) -> None:
    """The env actions that ``VecValveMap`` sends during training equal those ``AgentController`` sends at
    evaluation for the same policy outputs, through episode ends (short episodes: the map must use the next
    episode's first observation after an autoreset)."""
    from impact_gym.agents.actions import VecValveMap


    n, period = 3, 2e-4  # not the default period: the EPPC prior of the residual map must plan for this one
    native = NativeVecEnv(n, seed=5, max_episode_time_s=0.003, control_period_s=period)
    absorber = native.venv.unwrapped.absorber
    capture = Capture(native)
    mapped = VecValveMap(capture, absorber, valve_action, period)
    obs = mapped.reset()

    class Stub:  # the policy: returns the outputs this test chose
        observation_space = None
        outputs = np.zeros((n, 1), dtype=np.float32)

        def predict(self, x, deterministic=True):
            return self.outputs, None

    agent = AgentController(Stub(), {"valve_action": valve_action, "features": "model", "frame_stack": 2,
                                     "env_kwargs": {"control_period_s": period}})
    assert agent.control_period_s == period
    rng = np.random.default_rng(1)
    starts, resets = np.ones(n, dtype=bool), 0
    for _ in range(80):
        b = rng.uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32)
        agent.model.outputs = b
        expected, _ = agent.predict(obs, episode_start=starts)
        obs, _, dones, _ = mapped.step(b)
        np.testing.assert_array_equal(capture.sent, expected)
        starts, resets = dones, resets + int(dones.sum())
    assert resets >= n  # every env went through an episode end
