"""One episode as a picklable task: what to play (``EpisodeSpec``) and the worker side that plays it.

A spec names the controller (registry name or model path), the scenario (its dict, name, group), the
``env.reset`` seed and the env (control period [s], ``gym.make`` keyword arguments), so any process (this one,
a pool worker, a Ray worker on another machine) can play it with ``play(spec)`` and return the same
``EpisodeResult`` bit for bit: the episode depends on nothing but the spec (the scenario comes from the reset
options, the realism draws from the seed, and every controller is reset before each episode).

Each process keeps one env and one controller per (controller, env) pair it has met (``EpisodeRunner``), built
and warmed up (one untimed ``predict``, as the serial harness does) on first use, so a worker pays a
controller's start-up (numba compilation, model loading) once, not per episode.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from impact_gym.scenario import Scenario

from .episode import EpisodeResult, make_env, run_episode
from .journal import _json_default


@dataclass(frozen=True, eq=False)
class EpisodeSpec:
    """One episode to play: ``controller`` on ``scenario`` (a ``Scenario.to_dict``) with ``env.reset(seed)`` in
    ``make_env(control_period_s, **env_kwargs)``; ``keep_trace=False`` returns no trace (less to send back);
    ``trust_model``: a model file may hold pickled content (``make_controller``)."""

    controller: str
    scenario: dict[str, Any]
    scenario_name: str
    group: str
    seed: int
    control_period_s: float | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    keep_trace: bool = True
    trust_model: bool = False

    def env_key(self) -> str:
        """What decides the env and the controller built for this spec (the runner's cache key)."""
        return json.dumps([self.controller, self.control_period_s, self.env_kwargs, self.trust_model],
                          sort_keys=True, default=_json_default)


def _warm_up(env: Any, controller: Any, scenario: Scenario) -> None:
    """One untimed ``predict`` (compiles or loads the numba functions), then a clean controller."""
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    controller.predict(obs, state=None, episode_start=np.ones((1,), dtype=bool), deterministic=True)
    if hasattr(controller, "reset"):
        controller.reset()


class EpisodeRunner:
    """Plays specs, keeping one (env, controller) per ``EpisodeSpec.env_key``; ``close`` closes the envs. ``add``
    hands it a controller built already (the serial harness builds them up front, so a bad name fails before the
    first episode)."""

    def __init__(self) -> None:
        self._cache: dict[str, tuple[Any, Any]] = {}

    def add(self, spec: EpisodeSpec, env: Any, controller: Any) -> None:
        """Use ``controller`` in ``env`` for the specs of ``spec``'s env key (warmed up on ``spec``'s scenario)."""
        _warm_up(env, controller, Scenario.from_dict(spec.scenario))
        self._cache[spec.env_key()] = (env, controller)

    def _get(self, spec: EpisodeSpec) -> tuple[Any, Any]:
        key = spec.env_key()
        if key not in self._cache:
            from .controllers import make_controller

            env = make_env(spec.control_period_s, **spec.env_kwargs)
            try:
                controller = make_controller(spec.controller, env, trust_model=spec.trust_model)
            except BaseException:
                env.close()
                raise
            self.add(spec, env, controller)
        return self._cache[key]

    def play(self, spec: EpisodeSpec) -> EpisodeResult:
        env, controller = self._get(spec)
        res = run_episode(env, controller, Scenario.from_dict(spec.scenario), controller_name=spec.controller,
                          scenario_name=spec.scenario_name, group=spec.group, seed=spec.seed)
        return res if spec.keep_trace else EpisodeResult(res.record, {})

    def close(self) -> None:
        for env, _ in self._cache.values():
            env.close()
        self._cache.clear()


_RUNNER = EpisodeRunner()


def play(spec: EpisodeSpec) -> EpisodeResult:
    """``spec``'s episode in this process' runner (the function a pool or Ray worker is given)."""
    return _RUNNER.play(spec)


def check_controller(name: str) -> None:
    """The cheap part of ``make_controller``'s checks, for runs that build their controllers in workers only
    (``controllers.check_controller``). (A file that is there but does not load fails in the worker, with
    ``make_controller``'s message.)"""
    from .controllers import check_controller as check

    check(name)
