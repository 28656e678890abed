"""The training env of ``impact-gym train``: the native vector env through ``NativeVecEnv`` (SB3 same-step
autoreset semantics), then ``VecMonitor`` (raw episode returns), the valve map if any (``VecValveMap``,
``VecIncrementalValve``), ``VecAbsorberFeatures`` and ``VecFrameStack``; ``train`` adds ``VecNormalize``
(observations only: the reward is already normalised by the scenario).
"""

from __future__ import annotations

from typing import Any

from impact_gym import ENV_ID

from .robust_prior import ROBUST_MAPS


def make_vec_env(n_envs: int, seed: int, frame_stack: int, vec: str = "native", valve_increment: float = 0.0,
                 feature_set: str = "basic", valve_action: str = "absolute", realism_mix: Any = None,
                 peak_reward: float = 0.0, **env_kwargs: Any):
    """The training vec env before normalisation: native (or DummyVecEnv) -> monitor -> features -> stack."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecMonitor

    from .features import AbsorberFeatures, VecAbsorberFeatures
    from .vec_adapter import NativeVecEnv

    if vec == "native":
        native = NativeVecEnv(n_envs, seed=seed, **env_kwargs)
        mixed = None
        if realism_mix is not None:  # domain randomisation over realism (agents/realism_mix.py)
            from .realism_mix import install_realism_mix

            mixed = install_realism_mix(native.venv, realism_mix)
        base = native.venv.unwrapped
        venv = VecMonitor(native)
        if peak_reward:  # a reward term on the peak force (agents/peak_reward.py); VecMonitor logs the env's
            from .peak_reward import VecPeakReward

            venv = VecPeakReward(venv, base.simulator, peak_reward)
        if valve_increment:
            from .actions import VecIncrementalValve

            venv = VecIncrementalValve(venv, base.valve_area_max, float(valve_increment))
        if valve_action in ROBUST_MAPS:  # the stateful robust prior (agents/robust_prior.py)
            from .robust_prior import RobustPriorVec

            venv = RobustPriorVec(venv, base.absorber, base.config.control_period_s,
                                  _profile_of(mixed, base.config.realism), bounded=ROBUST_MAPS[valve_action])
        elif valve_action != "absolute":
            from .actions import VecValveMap

            venv = VecValveMap(venv, base.absorber, valve_action, base.config.control_period_s)
        venv = VecAbsorberFeatures(venv, absorber=base.absorber, feature_set=feature_set,
                                   control_period_s=base.config.control_period_s)
    elif vec == "dummy":
        import gymnasium as gym
        from stable_baselines3.common.monitor import Monitor

        def make(i: int):
            return lambda: AbsorberFeatures(Monitor(gym.make(ENV_ID, **env_kwargs)), feature_set)

        venv = DummyVecEnv([make(i) for i in range(n_envs)])
        venv.seed(seed)
    else:
        raise ValueError(f"vec must be 'native' or 'dummy', got {vec!r}")
    if (realism_mix is not None or peak_reward) and vec != "native":
        raise ValueError("realism_mix and peak_reward need the native vector env (--vec native)")
    if frame_stack > 1:
        venv = VecFrameStack(venv, n_stack=frame_stack)
    return venv


def _profile_of(mixed: Any, realism: Any):
    """Sub-env ``i`` -> the realism profile of its current episode: the mix's component, or the env's own."""
    if mixed is None:
        return lambda i: realism
    params = dict(zip(mixed.mix.names, mixed.mix.params, strict=True))
    return lambda i: params[mixed.components[i]]
