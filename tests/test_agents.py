"""Agents: the SB3 vec-env adapter, short training runs of every algorithm, resume, rl-zoo3, evaluation."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from agent_cases import SHORT, short_conf

import impact_gym
from impact_gym.agents.policy import AgentController
from impact_gym.agents.train import train
from impact_gym.agents.vec_adapter import NativeVecEnv
from impact_gym.agents.zoo_config import HYPERPARAMS_DIR, load_hyperparams

os.environ.setdefault("OMP_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]



def _rollout(agent, scenario: str, seed: int = 0) -> tuple[list[float], dict]:
    env = gym.make(impact_gym.ENV_ID)
    obs, info = env.reset(seed=seed, options={"scenario": scenario})
    agent.reset()
    actions, start = [], True
    while True:
        action, _ = agent.predict(obs, episode_start=np.array([start]), deterministic=True)
        start = False
        actions.append(float(action[0]))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return actions, info


def test_native_adapter_matches_dummy_vec_env_semantics() -> None:
    """Same seeds and actions: the adapter's observations, rewards, dones and terminal observations equal
    DummyVecEnv's over single envs (SB3 same-step autoreset)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    n = 3
    native = NativeVecEnv(n, max_episode_time_s=0.004)  # short limit: exercises truncation too
    dummy = DummyVecEnv([lambda: gym.make(impact_gym.ENV_ID, max_episode_time_s=0.004) for _ in range(n)])
    native.seed(7)
    dummy.seed(7)
    obs_n, obs_d = native.reset(), dummy.reset()
    np.testing.assert_array_equal(obs_n, obs_d)
    rng = np.random.default_rng(0)
    dones_seen = 0
    for _ in range(120):
        act = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
        on, rn, dn, inf_n = native.step(act)
        od, rd, dd, inf_d = dummy.step(act)
        np.testing.assert_array_equal(on, od)
        np.testing.assert_allclose(rn, rd, rtol=1e-6)
        np.testing.assert_array_equal(dn, dd)
        for i in np.flatnonzero(dn):
            dones_seen += 1
            np.testing.assert_array_equal(inf_n[i]["terminal_observation"], inf_d[i]["terminal_observation"])
            assert inf_n[i]["TimeLimit.truncated"] == inf_d[i].get("TimeLimit.truncated", False)
            assert inf_n[i]["peak_force"] > 0.0
    assert dones_seen >= n  # every sub-env went through at least one autoreset


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc"])
def test_short_training_gives_a_loadable_agent(tmp_path: Path, algo: str) -> None:
    conf = short_conf(tmp_path, algo, **SHORT[algo])
    out = train(algo, 600 if algo != "ppo" else 1024, seed=1, out=tmp_path / "run", conf_file=conf,
                eval_freq=0, progress_bar=False, tensorboard=False)
    for name in ("model.zip", "vecnormalize.json", "agent.json"):
        assert (out / name).is_file()
    assert not list(out.glob("*.pkl"))  # a run of ours is data only
    meta = json.loads((out / "agent.json").read_text())
    assert meta["algo"] == algo and meta["num_timesteps"] >= 600
    agent = AgentController.load(out / "model.zip")
    actions, info = _rollout(agent, "single-nominal")
    assert all(-1.0 <= a <= 1.0 for a in actions)
    assert info["peak_force"] > 0.0 and "bottomed_out" in info


def test_resume_continues_the_step_count_and_replay_buffer(tmp_path: Path) -> None:
    conf = short_conf(tmp_path, "sac", **SHORT["sac"])
    first = train("sac", 400, seed=2, out=tmp_path / "a", conf_file=conf, eval_freq=0,
                  progress_bar=False, tensorboard=False)
    assert (first / "replay_buffer.npz").is_file() and not list(first.glob("*.pkl"))
    with np.load(first / "replay_buffer.npz", allow_pickle=False) as npz:
        n_before = int(npz["pos"])
        first_obs = npz["observations"][:n_before].copy()
    resumed = train("sac", 800, seed=2, out=tmp_path / "b", conf_file=conf, resume=first, eval_freq=0,
                    progress_bar=False, tensorboard=False)
    meta = json.loads((resumed / "agent.json").read_text())
    assert meta["num_timesteps"] == 800
    with np.load(resumed / "replay_buffer.npz", allow_pickle=False) as npz:
        assert int(npz["pos"]) > n_before  # the old transitions were kept and new ones added
        np.testing.assert_array_equal(npz["observations"][:n_before], first_obs)
    # The resumed run's normalisation continued from the first one's statistics (more observations counted).
    count = [json.loads((d / "vecnormalize.json").read_text())["obs_rms"]["count"] for d in (first, resumed)]
    assert count[1] > count[0]


def test_resuming_a_finished_run_with_evaluation_evaluates_it(tmp_path: Path) -> None:
    """Nothing left to train: no learn() call sets up SB3's logger, and the final evaluation must still run."""
    conf = short_conf(tmp_path, "sac", **SHORT["sac"])
    first = train("sac", 300, seed=3, out=tmp_path / "a", conf_file=conf, eval_freq=0,
                  progress_bar=False, tensorboard=False)
    again = train("sac", 300, seed=3, out=tmp_path / "b", conf_file=conf, resume=first, eval_freq=150,
                  eval_episodes=1, progress_bar=False, tensorboard=False)
    done = json.loads((first / "agent.json").read_text())["num_timesteps"]
    curve = json.loads((again / "learning_curve.json").read_text())
    assert [c["timesteps"] for c in curve] == [done] and curve[0]["mean_peak_force_ratio"] > 0.0


def test_resuming_in_place_accumulates_the_training_wall_time(tmp_path: Path) -> None:
    """``--out DIR --resume DIR``: the checkpoints of the resumed run overwrite DIR/agent.json, and the wall time
    must still be the first run's plus the second's."""
    import time

    conf = short_conf(tmp_path, "ppo", **SHORT["ppo"])
    run = train("ppo", 1536, seed=4, out=tmp_path / "run", conf_file=conf, eval_freq=0, progress_bar=False,
                tensorboard=False)
    first = json.loads((run / "agent.json").read_text())["train_wall_time_s"]
    t0 = time.time()
    train("ppo", 2048, seed=4, out=run, conf_file=conf, resume=run, eval_freq=0, checkpoint_freq=256,
          progress_bar=False, tensorboard=False)
    second_call_s = time.time() - t0
    meta = json.loads((run / "agent.json").read_text())
    assert meta["num_timesteps"] == 2048
    assert first < meta["train_wall_time_s"] <= first + second_call_s


def test_agent_evaluation_is_deterministic(tmp_path: Path) -> None:
    conf = short_conf(tmp_path, "ppo", **SHORT["ppo"])
    out = train("ppo", 512, seed=3, out=tmp_path / "run", conf_file=conf, eval_freq=0,
                progress_bar=False, tensorboard=False)
    agent = AgentController.load(out)
    a1, i1 = _rollout(agent, "double-10.4ms")
    a2, i2 = _rollout(agent, "double-10.4ms")
    assert a1 == a2 and i1["peak_force"] == i2["peak_force"]


def test_missing_or_incompatible_model_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no model file"):
        AgentController.load(tmp_path / "nothing.zip")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a loadable SB3 model"):
        AgentController.load(bad)


def test_rl_zoo3_entry_point_trains_on_our_yaml(tmp_path: Path) -> None:
    conf = short_conf(tmp_path, "sac", **SHORT["sac"])
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", impact_gym.ENV_ID,
           "--gym-packages", "impact_gym", "--conf-file", str(conf), "-n", "400", "-f", str(tmp_path / "zoo"),
           "--eval-freq", "-1", "--seed", "0"]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list((tmp_path / "zoo").rglob("*.zip")), "rl-zoo3 saved no model"
    # The round trip: the harness scores the run directory rl-zoo3 wrote (its config.yml gives the features
    # and frame stack; its vecnormalize.pkl is a pickle, so only with trust), and rl_zoo3.enjoy replays it.
    from impact_gym.baselines.controllers import make_controller
    from impact_gym.baselines.episode import make_env, run_episode

    run_dir = next((tmp_path / "zoo" / "sac").iterdir())
    env = make_env()
    with pytest.raises(ValueError, match="trust"):
        make_controller(str(run_dir), env)
    agent = make_controller(str(run_dir), env, trust_model=True)
    hp = load_hyperparams("sac")
    assert agent.frame_stack == int(hp.get("frame_stack", 1)) and agent.feature_set == "basic"
    assert agent.obs_rms is not None
    rec = run_episode(env, agent, "single-nominal").record
    assert rec["peak_force"] > 0.0
    enjoy = [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "sac", "--env", impact_gym.ENV_ID, "--gym-packages",
             "impact_gym", "-f", str(tmp_path / "zoo"), "-n", "50", "--no-render", "--deterministic"]
    proc = subprocess.run(enjoy, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_shipped_yaml_files_are_rl_zoo3_format() -> None:
    for algo in ("ppo", "sac", "td3", "tqc"):
        data = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
        assert list(data) == [impact_gym.ENV_ID]
        assert {"n_envs", "n_timesteps", "policy", "normalize", "policy_kwargs"} <= set(data[impact_gym.ENV_ID])


def test_suite_eval_callback_logs_agent_and_eppc_scores(tmp_path: Path) -> None:
    conf = short_conf(tmp_path, "ppo", **SHORT["ppo"])
    out = train("ppo", 1024, seed=4, out=tmp_path / "run", conf_file=conf, eval_freq=512, eval_episodes=3,
                progress_bar=False, tensorboard=False)
    curve = json.loads((out / "learning_curve.json").read_text())
    assert [c["timesteps"] for c in curve] == sorted(c["timesteps"] for c in curve) and len(curve) >= 2
    last = curve[-1]
    assert last["timesteps"] == 1024
    # EPPC on the same fixed suite: near the oracle (ratio >= ~1), the untrained agent far worse or equal.
    assert 0.95 < last["eppc_mean_peak_force_ratio"] < 1.2
    assert last["eppc_bottomed_out"] == 0.0
    assert np.isfinite(last["mean_return"])
    # EPPC's logged score is EPPC's on the documented fixed suite (the harness' random suite of EVAL_SUITE_SEED)
    from impact_gym.agents.callbacks import EVAL_SUITE_SEED
    from impact_gym.baselines.evaluate import evaluate
    from impact_gym.baselines.suites import random_suite

    run = evaluate(["eppc"], random_suite(3, seed=EVAL_SUITE_SEED), progress=False, keep_traces=False)
    assert last["eppc_mean_return"] == pytest.approx(np.mean([r["return"] for r in run.records]), rel=1e-12)
    assert last["eppc_mean_peak_force_ratio"] == pytest.approx(
        np.mean([r["peak_force_ratio"] for r in run.records]), rel=1e-12)
    assert (out / "best" / "model.zip").is_file()


def test_impact_gym_train_subcommand_end_to_end(tmp_path: Path) -> None:
    from impact_gym.baselines.cli import main

    conf = short_conf(tmp_path, "ppo", **SHORT["ppo"])
    status = main(["train", "--algo", "ppo", "--timesteps", "512", "--seed", "5", "--out", str(tmp_path / "run"),
                   "--conf-file", str(conf), "--eval-freq", "0", "--no-progress", "--no-tensorboard"])
    assert status == 0
    assert AgentController.load(tmp_path / "run").model.num_timesteps >= 512
    # and the harness' eval subcommand scores it like any controller
    status = main(["eval", "--controller", str(tmp_path / "run" / "model.zip"), "--scenarios",
                   str(_scenario_file(tmp_path)), "--out", str(tmp_path / "eval.json")])
    assert status == 0
    records = json.loads((tmp_path / "eval.json").read_text())["records"]
    assert len(records) == 1 and records[0]["peak_force"] > 0.0


def _scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "scenarios.json"
    path.write_text(json.dumps([{"mass": 5.0, "velocity": 5.0, "damping": 40.0}]))
    return path
