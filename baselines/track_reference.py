"""The track reference: the realism-aware oracle's peak force on a scenario and realism draw, cached.

A record's ``track_peak_force_ratio`` is its peak force over ``oracle-realism``'s (``baselines.oracle_realism``)
on the same scenario, absorber, control period, time limit, realism profile and ``env.reset`` seed (the seed
fixes the realism draw: noise, biases, valve, fault, leak). Under the ideal profile the realism-aware oracle is
the oracle, so the track reference is the oracle's peak (``oracle_reference``) and the seed does not matter.
``_TRACK_PEAKS`` caches the peaks per ``track_key`` for the whole process, like the oracle's.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import gymnasium as gym

from impact_gym.scenario import Scenario, resolve_scenario

_TRACK_PEAKS: dict[str, float] = {}


def track_key(env: gym.Env, scenario: Scenario, seed: int | None) -> str:
    """Cache key of the track reference: the env's config, the scenario and (under realism) the reset seed."""
    cfg = env.unwrapped.config
    return json.dumps(
        [dataclasses.asdict(cfg.absorber), cfg.control_period_s, cfg.max_episode_time_s,
         dataclasses.asdict(cfg.realism), scenario.to_dict(), None if cfg.realism.is_ideal else seed],
        sort_keys=True,
    )


def track_reference_peak_force(scenario: str | dict[str, Any] | Scenario, env: gym.Env, seed: int | None) -> float:
    """``oracle-realism``'s peak force [N] on ``scenario`` in ``env`` (its realism) with reset ``seed``; cached.

    Under the ideal profile this is the oracle's peak (``oracle_peak_force``), computed (and cached) once.
    ``env`` is used for the run (it is reset): pass the env of the controller being scored, or one like it.
    """
    from .episode import run_episode
    from .oracle_realism import RealismOracle
    from .oracle_reference import oracle_peak_force

    sc = resolve_scenario(scenario)
    key = track_key(env, sc, seed)
    if key not in _TRACK_PEAKS:
        if env.unwrapped.config.realism.is_ideal:
            _TRACK_PEAKS[key] = oracle_peak_force(sc, env=env)
        else:
            res = run_episode(env, RealismOracle.from_env(env), sc, controller_name="oracle-realism", seed=seed)
            _TRACK_PEAKS[key] = res.record["peak_force"]
    return _TRACK_PEAKS[key]
