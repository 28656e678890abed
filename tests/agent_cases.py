"""Shared cases of the agent tests (``test_agents.py``, ``test_agent_valve_maps.py``): short training configs."""

from __future__ import annotations

from pathlib import Path

import yaml

import impact_gym
from impact_gym.agents.zoo_config import load_hyperparams


def short_conf(tmp_path: Path, algo: str, **overrides) -> Path:
    hp = load_hyperparams(algo)
    hp.update(overrides)
    path = tmp_path / f"{algo}.yml"
    path.write_text(yaml.safe_dump({impact_gym.ENV_ID: hp}))
    return path


SHORT = {
    "ppo": {"n_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 2},
    "sac": {"n_envs": 2, "learning_starts": 200, "batch_size": 64, "buffer_size": 5000},
    "td3": {"n_envs": 2, "learning_starts": 200, "batch_size": 64, "buffer_size": 5000},
    "tqc": {"n_envs": 2, "learning_starts": 200, "batch_size": 64, "buffer_size": 5000},
}
