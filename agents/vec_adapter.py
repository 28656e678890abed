"""Stable-baselines3 ``VecEnv`` over the native Gymnasium vector env (one kernel call per step for all envs).

SB3 expects *same-step* autoreset: when sub-env ``i`` ends, ``step_wait`` returns the first observation of the
next episode and puts the last one in ``infos[i]["terminal_observation"]``, with
``infos[i]["TimeLimit.truncated"]`` true when the episode was cut by the time limit rather than terminated.
The native env autoresets on the *next* step, so the adapter resets finished sub-envs itself right away
(``reset(options={"reset_mask": done})``), which also clears the native env's pending autoreset.

Infos are kept small on purpose (building a 20-key dict per env per step would cost more than the physics):
every step carries nothing but the SB3 keys; at an episode's end it adds ``peak_force``, ``bottomed_out``,
``residual_energy`` and ``impact_energy``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

from impact_gym import ENV_ID

FINAL_KEYS = ("peak_force", "residual_energy", "impact_energy")


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` backed by ``PneumaticAbsorberVectorEnv`` (``env_kwargs`` as for ``gym.make``)."""

    def __init__(self, num_envs: int, seed: int | None = None, **env_kwargs: Any) -> None:
        self.venv = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        self.render_mode = None
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._next_seed = seed
        self._actions = np.zeros((num_envs, 1), dtype=np.float32)

    def reset(self) -> VecEnvObs:
        seed = self._next_seed
        self._next_seed = None
        if any(s is not None for s in self._seeds):
            seed = [s for s in self._seeds]
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, 1)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            idx = np.flatnonzero(done)
            for i in idx:
                infos[i] = {
                    "terminal_observation": obs[i].copy(),
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "bottomed_out": bool(info["bottomed_out"][i]),
                    **{k: float(info[k][i]) for k in FINAL_KEYS},
                }
            obs, _ = self.venv.reset(options={"reset_mask": done})
        return obs, rewards.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    # The attribute API SB3 uses (VecNormalize, EvalCallback, env_is_wrapped): one native env serves all indices.
    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        value = None if attr_name == "render_mode" else getattr(self.venv.unwrapped, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv.unwrapped, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        result = getattr(self.venv.unwrapped, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
