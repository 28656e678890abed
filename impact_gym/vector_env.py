"""The native vector env of ``ImpactGym/PneumaticAbsorber-v1``: many absorbers, one compiled kernel call a step.

``gym.make_vec("ImpactGym/PneumaticAbsorber-v1", num_envs=n, vectorization_mode="vector_entry_point")``.
Same arguments as the single env (including ``realism``), plus ``parallel`` (``None``: the multi-core kernel
from 64 sub-envs on; ``True``/``False`` force it; results are bit-identical either way). Sub-env ``i`` reset
with ``seed=s`` draws its scenarios (and its realism) from ``np_random`` seeded with ``s + i``, exactly like
``SyncVectorEnv`` over single envs, so sub-env ``i`` equals a single env reset with ``seed=s + i``, step for
step and bit for bit.
Autoreset is Gymnasium's ``NEXT_STEP`` mode: the step after an episode ends resets that sub-env (its action
is ignored, reward 0).

``reset(options={"scenario": s})`` gives every sub-env scenario ``s``; ``{"scenarios": [s_0, ..., s_n-1]}`` one
each; ``{"reset_mask": mask}`` resets only the masked sub-envs (refused while a sub-env left out has never been
reset: it would have no episode to step). ``step`` takes actions of shape ``(num_envs, 1)`` or ``(num_envs,)``
only, and checks every row before the kernel advances any sub-env; a sub-env the kernel cannot integrate
raises with the batch left as it was before that step (``AbsorberBatch.step``). ``info`` holds the single env's physical
quantities and reward components as arrays of ``num_envs`` (not the scenario dicts: they are the
``scenarios`` option, or ``env.simulator.scenarios``); the end-of-episode ones (``peak_force`` ...) come with a
boolean mask ``_peak_force`` etc.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .absorber_batch import AbsorberBatch
from .action import action_to_area
from .config import DEFAULT_CONTROL_PERIOD_S, DEFAULT_MAX_EPISODE_TIME_S, EnvConfig
from .env import validate_actions
from .env_facts import AbsorberEnvFacts
from .observation import observation_space
from .scenario import Scenario

PARALLEL_MIN_ENVS = 64  # below this, threading overhead outweighs the gain of the parallel kernel


class PneumaticAbsorberVectorEnv(AbsorberEnvFacts, VectorEnv):
    """``num_envs`` pneumatic absorbers; see ``PneumaticAbsorberEnv`` for spaces, reward and episode end."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        absorber: Any = None,
        control_period_s: float = DEFAULT_CONTROL_PERIOD_S,
        max_episode_time_s: float = DEFAULT_MAX_EPISODE_TIME_S,
        randomization: Any = None,
        reward: Any = None,
        scenario: Any = None,
        realism: Any = None,
        parallel: bool | None = None,
    ) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use the single env with render_mode='rgb_array'")
        self.config = EnvConfig.build(absorber, control_period_s, max_episode_time_s, randomization, reward, scenario,
                                      realism)
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.single_observation_space = observation_space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._sim = AbsorberBatch(self.num_envs, self.config.absorber, self.config.control_period_s,
                                  self.config.max_episode_time_s, self.config.reward,
                                  parallel=self._use_parallel(parallel), realism=self.config.realism)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._loaded = np.zeros(self.num_envs, dtype=np.bool_)  # sub-envs that have an episode
        self._started = False

    def _use_parallel(self, parallel: bool | None) -> bool:
        # Results are bit-identical either way; only the speed differs (on a machine whose cores are busy with
        # other work, the serial kernel can be the faster one).
        if parallel is None:
            return self.num_envs >= PARALLEL_MIN_ENVS
        if not isinstance(parallel, bool):
            raise ValueError(f"parallel must be True, False or None (auto: from {PARALLEL_MIN_ENVS} envs), "
                             f"got {parallel!r}")
        return parallel

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario", "scenarios", "reset_mask"})
        if unknown:
            raise ValueError(
                f"reset options: unknown key(s) {unknown}; accepted keys are ['reset_mask', 'scenario', 'scenarios']"
            )
        mask = options.get("reset_mask")
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask)
        if mask.dtype != bool:  # 0.5 or 2 would be read as True
            raise ValueError(f"reset_mask must be booleans of shape ({self.num_envs},), got dtype {mask.dtype}")
        if mask.shape != (self.num_envs,):
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
        never = np.flatnonzero(~mask & ~self._loaded)
        if never.size:
            raise ValueError(f"reset_mask leaves sub-env(s) {never[:10].tolist()} out, and they have never been "
                             "reset (no episode to step): reset every sub-env first (no reset_mask)")
        scenarios = self._scenarios_from(options)  # every check before any sub-env changes
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer)) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {seed!r}")
            for i in np.flatnonzero(mask):
                if seeds[i] is not None:
                    self._rngs[i] = seeding.np_random(int(seeds[i]))[0]
        for i in np.flatnonzero(mask):
            self._load(i, scenarios[i] if scenarios is not None else None)
        self._autoreset[mask] = False
        self._loaded |= mask
        self._started = True
        return self._sim.obs.copy(), self._infos(final=np.zeros(self.num_envs, dtype=bool))

    def _scenarios_from(self, options: dict[str, Any]) -> list[Scenario] | None:
        if options.get("scenarios") is not None:
            specs = list(options["scenarios"])
            if len(specs) != self.num_envs:
                raise ValueError(f"options['scenarios'] must list {self.num_envs} scenarios, got {len(specs)}")
            return [self.config.check_scenario(s) for s in specs]
        if options.get("scenario") is not None:
            return [self.config.check_scenario(options["scenario"])] * self.num_envs
        return None

    def _load(self, i: int, scenario: Scenario | None) -> None:
        if scenario is None:
            cfg = self.config
            scenario = cfg.scenario or cfg.randomization.sample(self._rngs[i], cfg.absorber.stroke_m,
                                                                cfg.max_episode_time_s)
        self._sim.begin_episode(i, scenario, self._rngs[i])

    def step(self, actions: np.ndarray):
        if not self._started:
            raise RuntimeError("step() called before reset()")
        a = validate_actions(actions, self.num_envs, vector=True)
        sim = self._sim
        sim.step(action_to_area(a, self.valve_area_max))
        rewards = sim.reward.copy()
        flags = sim.flags.copy()
        restarted = np.flatnonzero(self._autoreset)
        for i in restarted:  # NEXT_STEP autoreset: this step starts a new episode instead
            self._load(i, None)
            rewards[i] = 0.0
            flags[i] = False
        terminated, truncated = flags[:, 0], flags[:, 1]
        done = terminated | truncated
        infos = self._infos(final=done)
        self._autoreset = done
        return sim.obs.copy(), rewards, terminated, truncated, infos

    def _infos(self, final: np.ndarray) -> dict[str, Any]:
        infos: dict[str, Any] = self._sim.info_arrays()
        if final.any():
            for key, value in self._sim.final_info_arrays().items():
                infos[key] = np.where(final, value, 0.0)
                infos[f"_{key}"] = final.copy()
        return infos
