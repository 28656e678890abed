"""The ``eppc-robust-residual`` map (agents/robust_prior.py): b = 0 is eppc-robust, training equals evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from vec_capture import Capture

import impact_gym
from impact_gym.agents.policy import AgentController
from impact_gym.agents.robust_prior import RobustPriorVec
from impact_gym.agents.vec_adapter import NativeVecEnv
from impact_gym.agents.zoo_config import load_hyperparams

META = {"valve_action": "eppc-robust-residual", "features": "eppc-robust", "frame_stack": 2}
#: eppc-robust as the prior is built: without the fail-safe opening bound, which eppc-robust has on harsh since
#: after the shipped checkpoint was trained (``agents/robust_prior.py``).
PRIOR_KWARGS = {"failsafe_until_s": 0.0}


class Const:
    """A policy returning a fixed output for every row."""

    observation_space = None

    def __init__(self, value: float = 0.0) -> None:
        self.value = value

    def predict(self, x, deterministic=True):
        return np.full((len(x), 1), self.value, dtype=np.float32), None


BOUNDED = {**META, "valve_action": "eppc-robust-bounded-residual"}


@pytest.mark.parametrize("realism", ["lab", "harsh"])
@pytest.mark.parametrize("bounded", [False, True])
def test_at_zero_the_agent_is_eppc_robust_in_the_harness(realism: str, bounded: bool) -> None:
    """A policy that outputs 0 is scored by the harness exactly as ``eppc-robust`` built for the same env: without
    its fail-safe bound for the ``eppc-robust-residual`` map, as the harness builds it (the bound on harsh) for
    the bounded map."""
    from impact_gym.baselines.controllers import make_controller
    from impact_gym.baselines.episode import run_episode

    env = gym.make(impact_gym.ENV_ID, realism=realism)
    agent = AgentController(Const(), dict(BOUNDED if bounded else META))
    agent.set_realism(env.unwrapped.config.realism)
    robust = make_controller("eppc-robust", env, **({} if bounded else PRIOR_KWARGS))
    for name, seed in (("single-nominal", 3), ("double-10.4ms", 4)):
        ours = run_episode(env, agent, name, seed=seed).record
        theirs = run_episode(env, robust, name, seed=seed).record
        assert ours["peak_force"] == theirs["peak_force"] > 500.0
        assert ours["valve_travel"] == theirs["valve_travel"] and ours["return"] == theirs["return"]


def test_at_zero_a_batched_track_is_eppc_robust_per_episode() -> None:
    """The batched track evaluation of the 0 policy gives eppc-robust's harness peak on every episode (one prior
    per sub-env, each restarted with its episode)."""
    from impact_gym.agents.track_eval import evaluate_batched
    from impact_gym.baselines.controllers import make_controller
    from impact_gym.baselines.episode import run_episode
    from impact_gym.baselines.tracks import get_track

    track = get_track("harsh")
    suite = track.suite(3)
    records = evaluate_batched(AgentController(Const(), dict(META)), suite, realism=track.realism)
    env = gym.make(impact_gym.ENV_ID, realism=track.realism)
    robust = make_controller("eppc-robust", env, **PRIOR_KWARGS)
    for rec, e in zip(records, suite, strict=True):
        theirs = run_episode(env, robust, e.scenario, seed=e.seed).record
        assert rec["peak_force"] == pytest.approx(theirs["peak_force"], rel=1e-12)
        assert rec["bottomed_out"] == theirs["bottomed_out"]


@pytest.mark.parametrize("bounded", [False, True])
def test_the_bounded_map_keeps_the_correction_under_the_fail_safe_bound(bounded: bool) -> None:
    """A policy always asking to open (``b = 1``) with the valve stuck at 12 ms: the bounded map holds it under
    the fail-safe bound until then (refreshed for the corrected command: the prior's own, closed, would not call
    for it), so the valve sticks where it still stops the object; without the bound the valve sticks fully open
    and the object hits the end stop."""
    from impact_gym.action import action_to_area

    realism = {"profile": "ideal", "p_valve_stuck": 1.0, "fault_time_s": (0.012, 0.012)}
    env = gym.make(impact_gym.ENV_ID, realism=realism)
    a_max = env.unwrapped.absorber.valve_area_max_m2
    agent = AgentController(Const(1.0), dict(BOUNDED if bounded else META))
    agent.set_realism(env.unwrapped.config.realism)
    obs, _ = env.reset(seed=3, options={"scenario": "single-nominal"})
    sent, start = [], True
    for _ in range(2000):
        action, _ = agent.predict(obs, episode_start=np.array([start]))
        start = False
        sent.append(float(action_to_area(float(action[0]), a_max)))
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    sent = np.array(sent)
    if bounded:
        assert (sent[:100] < 0.5 * a_max).sum() >= 10 and not info["bottomed_out"]
    else:
        np.testing.assert_allclose(sent, a_max, rtol=1e-6)
        assert info["bottomed_out"]


@pytest.mark.parametrize("bounded", [False, True])
def test_training_and_evaluation_send_the_same_actions_under_a_mix(bounded: bool) -> None:
    """``RobustPriorVec`` (training) and ``AgentController`` (evaluation) send the same env actions for the same
    policy outputs, through episode ends, with either map (the bounded one inside harsh's stuck-valve window
    throughout: 4 ms episodes); the command sent (not the prior's) is what the estimator records."""
    from impact_gym.agents.realism_mix import RealismMix, install_realism_mix


    n = 3
    native = NativeVecEnv(n, seed=5, max_episode_time_s=0.004)
    mixed = install_realism_mix(native.venv, RealismMix.from_spec({"harsh": 1.0}))
    base = native.venv.unwrapped
    capture = Capture(native)
    mapped = RobustPriorVec(capture, base.absorber, base.config.control_period_s,
                            lambda i: mixed.mix.params[0], bounded=bounded)
    obs = mapped.reset()
    assert obs.shape == (n, 10)
    agent = AgentController(Const(), dict(BOUNDED if bounded else META))
    agent.set_realism("harsh")
    rng = np.random.default_rng(1)
    starts, resets = np.ones(n, dtype=bool), 0
    for _ in range(80):
        b = rng.uniform(-0.3, 0.3, size=(n, 1)).astype(np.float32)
        agent.model.predict = lambda x, deterministic=True, b=b: (b, None)
        expected, _ = agent.predict(obs[:, :9], episode_start=starts)
        obs, _, dones, _ = mapped.step(b)
        np.testing.assert_array_equal(capture.sent, expected)
        starts, resets = dones, resets + int(dones.sum())
    assert resets >= n
    # b = -1 closes the valve; the estimator's history holds the closed command, not the prior's.
    prior = mapped.prior
    mapped.step(-np.ones((n, 1), dtype=np.float32))
    for i in range(n):
        est = prior._rows[i]._estimator_for(i)
        assert est.cmd[(int(est.s[1]) - 1) % est.cmd.shape[0]] == 0.0


def test_feature_set_and_map_go_together(tmp_path: Path) -> None:
    from impact_gym.agents.features import absorber_features
    from impact_gym.agents.train import train

    with pytest.raises(ValueError, match="'eppc-robust' needs the 9 channels and the prior's command"):
        absorber_features(np.zeros((2, 9), dtype=np.float32), feature_set="eppc-robust")
    hp = load_hyperparams("ppo")
    hp.update({"n_envs": 2, "n_steps": 64, "batch_size": 64, "valve_action": "eppc-robust-residual"})
    conf = tmp_path / "bad.yml"
    conf.write_text(yaml.safe_dump({impact_gym.ENV_ID: hp}))
    with pytest.raises(ValueError, match="go together"):
        train("ppo", 128, seed=0, out=tmp_path / "bad", conf_file=conf, eval_freq=0, progress_bar=False,
              tensorboard=False)


def test_a_short_run_restores_and_is_scored_by_the_harness(tmp_path: Path) -> None:
    """A short training run of the robust residual under a realism mix restores its map, features, mix and
    statistics, and the harness scores it (loaded by path as the CLI does) on the harsh track's realism."""
    from impact_gym.agents.train import train
    from impact_gym.baselines.controllers import make_controller
    from impact_gym.baselines.episode import run_episode

    conf = Path(__file__).resolve().parent.parent / "agents/hyperparams/experiments/ppo_robust_residual.yml"
    hp = load_hyperparams("ppo", conf)
    hp.update({"n_envs": 4, "n_steps": 64, "batch_size": 128, "n_epochs": 1})
    small = tmp_path / "small.yml"
    small.write_text(yaml.safe_dump({impact_gym.ENV_ID: hp}))
    run = train("ppo", 256, seed=1, out=tmp_path / "run", conf_file=small, eval_freq=0, progress_bar=False,
                tensorboard=False)
    meta = json.loads((run / "agent.json").read_text())
    assert meta["valve_action"] == "eppc-robust-residual" and meta["features"] == "eppc-robust"
    assert meta["realism_mix"] == hp["realism_mix"] and meta["hyperparams"]["peak_reward"] > 0
    env = gym.make(impact_gym.ENV_ID, realism="harsh")
    agent = make_controller(str(run), env)
    assert agent.realism == env.unwrapped.config.realism and agent.obs_rms.mean.shape == (hp["frame_stack"] * 16,)
    rec = run_episode(env, agent, "single-nominal", seed=2).record
    assert np.isfinite(rec["peak_force"]) and rec["n_steps"] > 10
    # The learning curve starts at the prior: step 0 of the run is the policy at b = 0, i.e. eppc-robust.
    from impact_gym.agents.seed_eval import PRIOR, load_policy, policies_of

    assert policies_of(run)[0] == (0, PRIOR)
    prior = load_policy(run, PRIOR)
    prior.set_realism("harsh")
    theirs = run_episode(env, make_controller("eppc-robust", env, **PRIOR_KWARGS), "single-nominal", seed=2).record
    assert run_episode(env, prior, "single-nominal", seed=2).record["peak_force"] == theirs["peak_force"]
