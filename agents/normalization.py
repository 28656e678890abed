"""Observation-normalisation statistics as data: ``vecnormalize.json`` instead of SB3's pickled ``VecNormalize``.

SB3 saves ``VecNormalize`` with pickle (``vecnormalize.pkl``), which runs code when loaded. The project's runs
store the same statistics in JSON (``FORMAT``): the settings (``norm_obs``, ``norm_reward``, ``clip_obs``,
``clip_reward``, ``gamma``, ``epsilon``) and the running mean, variance and count of the observations and
returns. Python's JSON writes a float as its shortest round-trip repr, so the float64 statistics come back
bit for bit. A ``vecnormalize.pkl`` (a third-party run, or one written before this format) is loaded only with
trust (``impact_gym.agents.trust``).
"""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from .trust import refuse_pickle, warn_trusted

JSON_NAME = "vecnormalize.json"
PICKLE_NAME = "vecnormalize.pkl"
FORMAT = "impact-gym/vecnormalize/1"
_SETTINGS = {"norm_obs": bool, "norm_reward": bool, "clip_obs": float, "clip_reward": float, "gamma": float,
             "epsilon": float}


def _rms_to_dict(rms: Any) -> dict[str, Any]:
    mean = np.asarray(rms.mean, dtype=np.float64)
    return {"shape": list(mean.shape), "mean": mean.tolist(),
            "var": np.asarray(rms.var, dtype=np.float64).tolist(), "count": float(rms.count)}


def stats_dict(vecnorm: Any) -> dict[str, Any]:
    """The JSON document of a ``VecNormalize`` (settings and running statistics)."""
    if isinstance(vecnorm.obs_rms, dict):
        raise ValueError("vecnormalize.json: dict observation spaces are not supported")
    out: dict[str, Any] = {"format": FORMAT}
    out.update({k: kind(getattr(vecnorm, k)) for k, kind in _SETTINGS.items()})
    out["obs_rms"] = _rms_to_dict(vecnorm.obs_rms)
    out["ret_rms"] = _rms_to_dict(vecnorm.ret_rms)
    return out


def save_stats(vecnorm: Any, path: str | Path) -> None:
    Path(path).write_text(json.dumps(stats_dict(vecnorm), indent=1))


def _rms_from_dict(d: Any, where: str):
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected an object with shape, mean, var and count")
    try:
        shape = tuple(int(s) for s in d["shape"])
        mean = np.array(d["mean"], dtype=np.float64).reshape(shape)
        var = np.array(d["var"], dtype=np.float64).reshape(shape)
        count = float(d["count"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{where}: expected shape, mean, var and count of matching shapes ({exc})") from None
    if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all()):
        raise ValueError(f"{where}: mean must be finite and var finite and >= 0")
    if not (math.isfinite(count) and count > 0):
        raise ValueError(f"{where}.count must be finite and > 0, got {count}")
    rms = RunningMeanStd(shape=shape)
    rms.mean, rms.var, rms.count = mean, var, count
    return rms


def read_stats(path: str | Path) -> dict[str, Any]:
    """A ``vecnormalize.json``, checked: settings of the right types, finite statistics."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable normalisation file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"{path}: not a normalisation file (expected \"format\": {FORMAT!r})")
    out: dict[str, Any] = {}
    for key, kind in _SETTINGS.items():
        value = doc.get(key)
        ok = isinstance(value, bool) if kind is bool else (isinstance(value, (int, float))
                                                           and not isinstance(value, bool) and math.isfinite(value))
        if not ok:
            raise ValueError(f"{path}: {key} must be a {'boolean' if kind is bool else 'finite number'}, got {value!r}")
        out[key] = kind(value)
    for key in ("clip_obs", "epsilon"):
        if out[key] <= 0:
            raise ValueError(f"{path}: {key} must be > 0, got {out[key]}")
    out["obs_rms"] = _rms_from_dict(doc.get("obs_rms"), f"{path}: obs_rms")
    out["ret_rms"] = _rms_from_dict(doc.get("ret_rms"), f"{path}: ret_rms")
    return out


def _pickled(path: Path, trust_model: bool) -> Any:
    if not trust_model:
        raise refuse_pickle(path, "a VecNormalize file")
    warn_trusted(path, "the VecNormalize file")
    with path.open("rb") as fh:
        return pickle.load(fh)  # noqa: S301 - the user trusts this file (--trust-model)


def load_stats(run_dir: str | Path, trust_model: bool = False) -> dict[str, Any] | None:
    """The statistics beside a model: ``vecnormalize.json``, else (with trust) ``vecnormalize.pkl``; ``None``
    when there is neither."""
    run_dir = Path(run_dir)
    if (run_dir / JSON_NAME).is_file():
        return read_stats(run_dir / JSON_NAME)
    if (run_dir / PICKLE_NAME).is_file():
        vecnorm = _pickled(run_dir / PICKLE_NAME, trust_model)
        return {**{k: getattr(vecnorm, k) for k in _SETTINGS}, "obs_rms": vecnorm.obs_rms,
                "ret_rms": vecnorm.ret_rms}
    return None


def wrap(venv: Any, run_dir: str | Path, trust_model: bool = False):
    """``venv`` in a ``VecNormalize`` with the statistics saved in ``run_dir`` (resuming a run)."""
    from stable_baselines3.common.vec_env import VecNormalize

    stats = load_stats(run_dir, trust_model)
    if stats is None:
        raise FileNotFoundError(f"{run_dir}: no {JSON_NAME} (or {PICKLE_NAME}) to resume from")
    vecnorm = VecNormalize(venv, **{k: stats[k] for k in _SETTINGS})
    vecnorm.obs_rms, vecnorm.ret_rms = stats["obs_rms"], stats["ret_rms"]
    return vecnorm
