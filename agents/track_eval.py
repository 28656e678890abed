"""A trained agent on a held-out track suite, every episode of the suite at once in one native vector env.

The harness (``impact_gym.baselines.episode.run_episode``) plays one episode at a time with a single env; a
policy network is cheaper per decision on a batch, and the seed statistics need every seed (and checkpoint)
of every configuration on every track. Sub-env ``i`` of the vector env reset with seed ``s_i`` and scenario
``x_i`` is the single env reset with ``seed=s_i, options={"scenario": x_i}`` bit for bit
(``impact_gym.vector_env``), so episode ``i`` here is the harness's episode of suite entry ``i``: the same
scenario and realism draw; the openings, return and peak force agree to the float32 rounding of the network
on a batch instead of one row (relative 1e-5 in ``tests/test_track_eval.py``). The agent's
frame stack and valve map see the batch as they saw the training batch.

Records carry the harness's keys for what the statistics use: ``seed``, ``scenario_name``, ``group``,
``return``, ``peak_force`` [N], ``bottomed_out``, ``residual_energy`` [J], ``n_steps``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from impact_gym import ENV_ID


def evaluate_batched(agent: Any, suite: Sequence[Any], realism: Any = None, max_steps: int = 100_000,
                     **env_kwargs: Any) -> list[dict[str, Any]]:
    """Play ``agent`` (an ``AgentController``) on every ``SuiteEntry`` of ``suite`` under ``realism``."""
    n = len(suite)
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", realism=realism, **env_kwargs)
    try:
        obs, _ = venv.reset(seed=[int(e.seed) for e in suite], options={"scenarios": [e.scenario for e in suite]})
        agent.set_realism(venv.unwrapped.config.realism)
        agent.reset()
        active = np.ones(n, dtype=bool)
        start = np.ones(n, dtype=bool)
        ret = np.zeros(n)
        steps = np.zeros(n, dtype=np.int64)
        final: dict[str, np.ndarray] = {k: np.zeros(n) for k in ("peak_force", "bottomed_out", "residual_energy")}
        for _ in range(max_steps):
            action, _ = agent.predict(obs, episode_start=start, deterministic=True)
            start[:] = False
            obs, reward, terminated, truncated, info = venv.step(np.asarray(action, dtype=np.float32).reshape(n, 1))
            ret[active] += reward[active]
            steps[active] += 1
            done = (terminated | truncated) & active
            if done.any():  # the end-of-episode infos come only with a step that ends some episode
                for key, values in final.items():
                    values[done] = np.asarray(info[key], dtype=np.float64)[done]
            active &= ~done
            if not active.any():
                break
        else:
            raise RuntimeError(f"evaluate_batched: {int(active.sum())} episodes still running after {max_steps} steps")
    finally:
        venv.close()
    return [{"seed": int(e.seed), "scenario_name": e.name, "group": e.group, "return": float(ret[i]),
             "peak_force": float(final["peak_force"][i]), "bottomed_out": bool(final["bottomed_out"][i]),
             "residual_energy": float(final["residual_energy"][i]), "n_steps": int(steps[i])}
            for i, e in enumerate(suite)]
