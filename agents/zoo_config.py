"""rl-zoo3 hyperparameter files: the env's section of a YAML and the SB3 arguments it gives.

Hyperparameters come from rl-zoo3-format YAML under ``agents/hyperparams/`` (top-level key the env id;
``n_envs``, ``n_timesteps``, ``policy``, ``policy_kwargs``, ``normalize``, ``frame_stack``, ``env_wrapper`` and
the algorithm's own arguments), so the same file also drives ``python -m rl_zoo3.train``. The YAML's
``policy_kwargs`` and ``normalize`` strings are parsed by ``impact_gym.agents.literal_kwargs`` (never evaluated).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from impact_gym import ENV_ID

from .literal_kwargs import parse_kwargs

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
ZOO_ONLY_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "frame_stack", "env_wrapper", "policy_kwargs",
                 "callback", "vec_env_wrapper", "normalize_kwargs", "noise_type", "noise_std", "valve_increment",
                 "valve_action", "realism_mix", "eval_realism", "init_from",
                 "peak_reward")


def load_hyperparams(algo: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """The env's section of an rl-zoo3 YAML file (``agents/hyperparams/<algo>.yml`` by default)."""
    import yaml

    path = Path(conf_file) if conf_file else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise FileNotFoundError(f"no hyperparameter file {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        raise ValueError(f"{path}: not valid YAML{where}: {getattr(exc, 'problem', None) or exc}") from exc
    if not isinstance(data, dict) or ENV_ID not in data:
        raise ValueError(f"{path}: expected a top-level key {ENV_ID!r} (rl-zoo3 format)")
    return dict(data[ENV_ID])


NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")


def normalize_kwargs(spec: Any) -> dict[str, Any]:
    """VecNormalize arguments from rl-zoo3's ``normalize`` (a bool, or a dict or dict-string of arguments);
    ours default to observations only."""
    kwargs = {"norm_obs": bool(spec), "norm_reward": False}
    if isinstance(spec, (str, dict)):
        given = parse_kwargs(spec, "normalize")
        unknown = sorted(set(given) - set(NORMALIZE_KEYS))
        if unknown:
            raise ValueError(f"normalize: unknown keys {unknown}; accepted: {list(NORMALIZE_KEYS)}")
        kwargs.update(given)
    return kwargs


def algo_kwargs_from(hp: dict[str, Any]) -> dict[str, Any]:
    """The algorithm's constructor arguments from an rl-zoo3 section: its own keys, with rl-zoo3's
    ``lin_<value>`` schedules and ``noise_type``/``noise_std`` action noise turned into SB3 objects."""
    kwargs = {k: v for k, v in hp.items() if k not in ZOO_ONLY_KEYS and k != "env_kwargs"}
    for key in ("learning_rate", "clip_range"):
        if isinstance(kwargs.get(key), str) and kwargs[key].startswith("lin_"):
            start = float(kwargs[key][4:])
            kwargs[key] = lambda progress, s=start: progress * s
    if hp.get("noise_type") == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), float(hp.get("noise_std", 0.1)) * np.ones(1))
    return kwargs


def feature_set_of(hp: dict[str, Any]) -> str:
    """The ``feature_set`` of ``AbsorberFeatures`` in rl-zoo3's ``env_wrapper`` entry ("basic" by default).

    rl-zoo3 takes a class path, or a list of class paths and ``{class path: kwargs}`` dicts.
    """
    from .features import check_feature_set

    spec = hp.get("env_wrapper")
    entries = spec if isinstance(spec, list) else [spec]
    for entry in entries:
        if isinstance(entry, dict):
            for path, kwargs in entry.items():
                if str(path).endswith("AbsorberFeatures") and kwargs:
                    return check_feature_set(str(kwargs.get("feature_set", "basic")))
    return "basic"
