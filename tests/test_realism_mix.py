"""Domain randomisation over realism (agents/realism_mix.py): per-episode draws, determinism, equivalence with
the plain profiles, and training runs that record, restore and resume their mix."""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import impact_gym
from impact_gym.agents import realism_mix as rm
from impact_gym.agents.policy import AgentController
from impact_gym.agents.realism_mix import MixedRealismBatch, RealismMix, install_realism_mix, run_realism_mix
from impact_gym.agents.train import train
from impact_gym.agents.zoo_config import load_hyperparams

os.environ.setdefault("OMP_NUM_THREADS", "1")
MIX = {"ideal": 0.2, "lab": 0.4, "harsh": 0.4}


def _vec(n: int, realism=None, mix=None):
    venv = gym.make_vec(impact_gym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", realism=realism)
    batch = install_realism_mix(venv, RealismMix.from_spec(mix)) if mix is not None else None
    return venv, batch


def _rollout(venv, seed: int, steps: int = 60) -> np.ndarray:
    obs, _ = venv.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs, *_ = venv.step(rng.uniform(-1, 1, size=(venv.num_envs, 1)).astype(np.float32))
        out.append(obs)
    return np.stack(out)


@pytest.mark.parametrize("profile", ["lab", "harsh"])
def test_a_mix_of_one_profile_is_that_profile_bit_for_bit(profile: str) -> None:
    plain, _ = _vec(3, realism=profile)
    mixed, batch = _vec(3, mix={profile: 1.0})
    np.testing.assert_array_equal(_rollout(plain, seed=5), _rollout(mixed, seed=5))
    assert batch.components == [profile] * 3
    assert [d.to_dict() for d in batch.draws] == [d.to_dict() for d in plain.unwrapped.simulator.realism.draws]


def test_components_are_drawn_per_sub_env_per_episode_from_the_seed() -> None:
    venv, batch = _vec(64, mix=MIX)
    seen = []
    for episode in range(4):  # every reset draws again: the components change between episodes of a sub-env
        venv.reset(seed=100 + 64 * episode)
        seen.extend(batch.components)
    counts = Counter(seen)
    assert set(counts) == set(MIX)
    for name, w in MIX.items():  # 256 draws: 4 standard deviations of a binomial
        assert abs(counts[name] / 256 - w) < 4 * np.sqrt(w * (1 - w) / 256)
    # Same seed, same draws; sub-env i equals a one-env batch seeded seed + i (independent of the batch size).
    venv.reset(seed=7)
    first = list(batch.components)
    again, batch2 = _vec(64, mix=MIX)
    again.reset(seed=7)
    assert batch2.components == first
    for i in (0, 13, 63):
        one, b1 = _vec(1, mix=MIX)
        one.reset(seed=7 + i)
        assert b1.components == [first[i]]
        assert b1.draws[0].to_dict() == batch.draws[i].to_dict()
    # A row's quantisation is that of its component (harsh: 2.5e-5 m displacement steps, ideal none).
    for i, name in enumerate(batch.components):
        np.testing.assert_array_equal(batch.sensors.quant[i], RealismMix.from_spec({name: 1}).params[0].quantization)


def test_mix_spec_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match="realism_mix.lab.weight"):
        RealismMix.from_spec({"lab": -1})
    with pytest.raises(ValueError, match="realism_mix.wide: not a profile"):
        RealismMix.from_spec({"wide": 1.0})
    with pytest.raises(ValueError, match="realism_mix.harsh: realism.valve_tau_s"):
        RealismMix.from_spec({"harsh": {"weight": 1, "valve_tau_s": [0.2, 0.1]}})
    with pytest.raises(ValueError, match="must not all be 0"):
        RealismMix.from_spec({"lab": 0, "harsh": 0.0})
    with pytest.raises(ValueError, match="non-ideal env_kwargs.realism"):
        _vec(2, realism="lab", mix=MIX)
    wide = RealismMix.from_spec({"ideal": 1, "wide": {"weight": 3, "profile": "harsh", "valve_tau_s": [3e-4, 8e-4]}})
    assert wide.weights == (0.25, 0.75) and wide.params[1].valve_tau_s == (3e-4, 8e-4)
    assert wide.params[1].leak_area_m2 == (0.3e-6, 1.5e-6)  # the rest from the harsh profile


def _mix_conf(tmp_path: Path, name: str = "mix.yml", **extra) -> Path:
    hp = load_hyperparams("ppo")
    hp.update({"n_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 2, "frame_stack": 2,
               "realism_mix": MIX, "eval_realism": "lab", **extra})
    path = tmp_path / name
    path.write_text(yaml.safe_dump({impact_gym.ENV_ID: hp}))
    return path


def test_training_under_the_mix_restores_and_is_evaluated_by_the_harness(tmp_path: Path, monkeypatch) -> None:
    from impact_gym.baselines.evaluate import evaluate
    from impact_gym.baselines.suites import random_suite

    installed = []
    real_install = rm.install_realism_mix
    monkeypatch.setattr(rm, "install_realism_mix", lambda venv, mix: installed.append(mix) or real_install(venv, mix))
    conf = _mix_conf(tmp_path)
    run = train("ppo", 1024, seed=3, out=tmp_path / "run", conf_file=conf, eval_freq=512, eval_episodes=2,
                progress_bar=False, tensorboard=False)
    assert [m.spec for m in installed] == [MIX]
    meta = json.loads((run / "agent.json").read_text())
    assert meta["realism_mix"] == MIX and meta["num_timesteps"] == 1024
    assert json.loads((run / "best" / "agent.json").read_text())["realism_mix"] == MIX
    agent = AgentController.load(run)
    assert agent.meta["realism_mix"] == MIX and agent.frame_stack == 2 and agent.obs_rms is not None
    records = evaluate([str(run)], random_suite(2, seed=11), progress=False, keep_traces=False,
                       env_kwargs={"realism": "harsh"}).records
    assert len(records) == 2 and all(np.isfinite(r["peak_force_ratio"]) and r["n_steps"] > 0 for r in records)

    # Resumed with a YAML that no longer names a mix: the run keeps training under the one it recorded.
    plain = _mix_conf(tmp_path, "plain.yml")
    data = yaml.safe_load(plain.read_text())
    del data[impact_gym.ENV_ID]["realism_mix"]
    plain.write_text(yaml.safe_dump(data))
    train("ppo", 1536, seed=3, out=run, conf_file=plain, resume=run, eval_freq=0, progress_bar=False,
          tensorboard=False)
    assert [m.spec for m in installed] == [MIX, MIX]
    meta = json.loads((run / "agent.json").read_text())
    assert meta["realism_mix"] == MIX and meta["num_timesteps"] == 1536
    # ... and refuses a YAML that names another one.
    other = _mix_conf(tmp_path, "other.yml", realism_mix={"harsh": 1.0})
    with pytest.raises(ValueError, match="trained with"):
        run_realism_mix(load_hyperparams("ppo", other), run)


def test_a_fine_tuning_run_starts_from_its_parent(tmp_path: Path) -> None:
    conf = _mix_conf(tmp_path)
    parent = train("ppo", 512, seed=1, out=tmp_path / "parent", conf_file=conf, eval_freq=0, progress_bar=False,
                   tensorboard=False)
    child_conf = _mix_conf(tmp_path, "child.yml", init_from=str(parent), learning_rate=0.0)
    child = train("ppo", 512, seed=2, out=tmp_path / "child", conf_file=child_conf, eval_freq=0,
                  progress_bar=False, tensorboard=False)
    a, b = AgentController.load(parent), AgentController.load(child)
    # learning rate 0: the weights are the parent's; the observation statistics continued from the parent's
    for (ka, va), (kb, vb) in zip(a.model.policy.state_dict().items(), b.model.policy.state_dict().items(),
                                  strict=True):
        assert ka == kb and np.array_equal(va.numpy(), vb.numpy())
    assert b.obs_rms.count > a.obs_rms.count
    assert json.loads((child / "agent.json").read_text())["init_from"]["num_timesteps"] == 512
    bad = _mix_conf(tmp_path, "bad.yml", init_from=str(parent), frame_stack=3)
    with pytest.raises(ValueError, match="frame_stack"):
        train("ppo", 256, seed=2, out=tmp_path / "bad", conf_file=bad, eval_freq=0, progress_bar=False,
              tensorboard=False)


def test_the_mix_batch_is_a_realism_batch() -> None:
    venv, batch = _vec(2, mix=MIX)
    assert isinstance(batch, MixedRealismBatch) and venv.unwrapped.simulator.realism is batch
