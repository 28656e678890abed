"""Test helper: a vector env and single envs seeded ``seed + i``, stepped side by side with the same actions."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

import impact_gym


def make_vec(num_envs: int, **kwargs):
    return gym.make_vec(impact_gym.ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def compare_vector_with_singles(
    num_envs: int,
    n_steps: int,
    seed: int,
    rows: Sequence[int] | None = None,
    action_range: tuple[float, float] = (-1.0, -0.2),
    info_keys: Sequence[str] = ("displacement", "force_abs", "pressure_bottom", "equivalent_mass", "reward_tracking"),
    **kwargs,
) -> int:
    """Assert sub-env ``i`` (for ``i`` in ``rows``, default all) equals a single env reset with ``seed + i``,
    bit for bit, through autoresets; returns the number of episodes those rows ended.

    NEXT_STEP: after sub-env i ends, the next vector step returns the single env's ``reset()`` observation,
    reward 0 and no flags, and ignores the action. End-of-episode infos come with their ``_key`` masks.
    """
    envs = make_vec(num_envs, **kwargs)
    rows = list(range(num_envs)) if rows is None else list(rows)
    singles = {i: gym.make(impact_gym.ENV_ID, **kwargs) for i in rows}
    obs, info = envs.reset(seed=seed)
    for i, env in singles.items():
        o, inf = env.reset(seed=seed + i)
        assert o.tobytes() == obs[i].tobytes()
        assert inf["velocity"] == info["velocity"][i]
    rng = np.random.default_rng(seed + 1000)
    done = np.zeros(num_envs, dtype=bool)
    ended = 0
    for _ in range(n_steps):
        actions = rng.uniform(*action_range, size=(num_envs, 1)).astype(np.float32)
        obs, rew, term, trunc, info = envs.step(actions)
        for i, env in singles.items():
            if done[i]:
                o, inf = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, inf = env.step(actions[i])
            assert o.tobytes() == obs[i].tobytes(), i
            assert np.float64(r).tobytes() == rew[i].tobytes(), i
            assert (te, tr) == (bool(term[i]), bool(trunc[i])), i
            for key in info_keys:
                assert inf[key] == info[key][i], key
            if te or tr:
                assert info["_peak_force"][i] and info["peak_force"][i] == inf["peak_force"]
                assert info["valve_travel"][i] == inf["valve_travel"]
            elif "_peak_force" in info:
                assert not info["_peak_force"][i] and info["peak_force"][i] == 0.0
        done = term | trunc
        ended += int(done[rows].sum())
    return ended
