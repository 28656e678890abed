"""The reference of the peak-force ratio: the oracle's peak force on a scenario, on the ideal absorber, cached.

A controller's ``peak_force_ratio`` is its peak force over the privileged oracle's on the same scenario, absorber,
control period and time limit (1.0: the realisable optimum, facts.md). ``_ORACLE_PEAKS`` caches the oracle's peaks
per ``oracle_key`` (everything of the env's config that can change it, and the scenario) for the whole process.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import gymnasium as gym

import impact_gym
from impact_gym.scenario import Scenario, resolve_scenario

from .episode import make_env, run_episode

_ORACLE_PEAKS: dict[str, float] = {}


def oracle_key(env: gym.Env, scenario: Scenario) -> str:
    """Cache key of the oracle's peak: everything of the env's config that can change it, and the scenario."""
    cfg = env.unwrapped.config
    return json.dumps(
        [dataclasses.asdict(cfg.absorber), cfg.control_period_s, cfg.max_episode_time_s,
         dataclasses.asdict(cfg.realism), scenario.to_dict()],
        sort_keys=True,
    )


def ideal_env_like(env: gym.Env) -> gym.Env:
    """A new env with ``env``'s settings (absorber, control period, time limit, ...) but no realism."""
    cfg = env.unwrapped.config
    return gym.make(impact_gym.ENV_ID, absorber=cfg.absorber, control_period_s=cfg.control_period_s,
                    max_episode_time_s=cfg.max_episode_time_s, randomization=cfg.randomization, reward=cfg.reward,
                    scenario=cfg.scenario)


def oracle_peak_force(scenario: str | dict[str, Any] | Scenario, control_period_s: float | None = None,
                      env: gym.Env | None = None) -> float:
    """The oracle's peak force [N] on ``scenario``: the reference of ``peak_force_ratio``.

    Computed on the ideal absorber with ``env``'s settings (a realism env is not used: an ideal copy,
    ``ideal_env_like``, is), or on a default env with ``control_period_s`` when no env is given. Cached per
    absorber, control period, time limit and scenario.
    """
    from .oracle import Oracle

    sc = resolve_scenario(scenario)
    if env is None:
        ref, own = make_env(control_period_s), True
    elif env.unwrapped.config.realism.is_ideal:
        ref, own = env, False
    else:
        ref, own = ideal_env_like(env), True
    try:
        key = oracle_key(ref, sc)
        if key not in _ORACLE_PEAKS:
            res = run_episode(ref, Oracle.from_env(ref), sc, controller_name="oracle")
            _ORACLE_PEAKS[key] = res.record["peak_force"]
        return _ORACLE_PEAKS[key]
    finally:
        if own:
            ref.close()
