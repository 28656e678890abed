"""Train a stable-baselines3 agent on the optimal-path reward (``impact-gym train``).

Also ``python -m impact_gym.agents.train``.

Hyperparameters come from rl-zoo3-format YAML under ``agents/hyperparams/`` (top-level key the env id;
``n_envs``, ``n_timesteps``, ``policy``, ``policy_kwargs``, ``normalize``, ``frame_stack``, ``env_wrapper`` and
the algorithm's own arguments), so the same file also drives ``python -m rl_zoo3.train``.

The training env is the native vector env through ``NativeVecEnv`` (SB3 same-step autoreset semantics),
then ``VecMonitor`` (raw episode returns), the valve map if any (``VecValveMap``, ``VecIncrementalValve``),
``VecAbsorberFeatures``, ``VecFrameStack`` and ``VecNormalize``
(observations only: the reward is already normalised by the scenario). Every checkpoint writes the model,
the normalisation statistics (``vecnormalize.json``) and, for off-policy algorithms, the replay buffer
(``replay_buffer.npz``), each through a temporary file and a rename, so an interrupted run leaves no torn file
and ``--resume DIR`` continues where it stopped.

Files are data (``docs/security.md``): the YAML's ``policy_kwargs`` and ``normalize`` strings are parsed by
``impact_gym.agents.literal_kwargs`` (never evaluated), and ``--resume`` loads the model, statistics and buffer without
unpickling (pickled files of older runs only with ``--trust-model``).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from impact_gym import ENV_ID

from .literal_kwargs import parse_kwargs
from .normalization import JSON_NAME, save_stats
from .policy import ALGOS, AgentController, algo_class

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
OFF_POLICY = ("sac", "td3", "tqc")
ZOO_ONLY_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "frame_stack", "env_wrapper", "policy_kwargs",
                 "callback", "vec_env_wrapper", "normalize_kwargs", "noise_type", "noise_std", "valve_increment",
                 "valve_action", "realism_mix", "eval_realism", "init_from",
                 "peak_reward")
#: Constructor arguments a resumed model takes from the YAML rather than from its zip's pickled entries.
RESUMED_FROM_YAML = ("learning_rate", "clip_range", "clip_range_vf", "action_noise", "train_freq")


def load_hyperparams(algo: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """The env's section of an rl-zoo3 YAML file (``agents/hyperparams/<algo>.yml`` by default)."""
    import yaml

    path = Path(conf_file) if conf_file else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise FileNotFoundError(f"no hyperparameter file {path}")
    data = yaml.safe_load(path.read_text())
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


def make_vec_env(n_envs: int, seed: int, frame_stack: int, vec: str = "native", valve_increment: float = 0.0,
                 feature_set: str = "basic", valve_action: str = "absolute", realism_mix: Any = None,
                 peak_reward: float = 0.0, **env_kwargs: Any):
    """The training vec env before normalisation: native (or DummyVecEnv) -> monitor -> features -> stack."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecMonitor

    from .features import AbsorberFeatures, VecAbsorberFeatures
    from .vec_adapter import NativeVecEnv

    if vec == "native":
        native = NativeVecEnv(n_envs, seed=seed, **env_kwargs)
        if realism_mix is not None:  # domain randomisation over realism (agents/realism_mix.py)
            from .realism_mix import install_realism_mix

            install_realism_mix(native.venv, realism_mix)
        base = native.venv.unwrapped
        venv = VecMonitor(native)
        if peak_reward:  # a reward term on the peak force (agents/peak_reward.py); VecMonitor logs the env's
            from .peak_reward import VecPeakReward

            venv = VecPeakReward(venv, base.simulator, peak_reward)
        if valve_increment:
            from .actions import VecIncrementalValve

            venv = VecIncrementalValve(venv, base.valve_area_max, float(valve_increment))
        if valve_action != "absolute":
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


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def save_run(model: Any, venv: Any, out: Path, meta: dict[str, Any], replay: bool) -> None:
    """Model, normalisation, metadata (and replay buffer) into ``out``, each written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    # SB3 appends ".zip" unless the name ends with it, so the temporary name keeps the suffix.
    tmp_model = out / "model.tmp.zip"
    model.save(str(tmp_model))
    os.replace(tmp_model, out / "model.zip")
    _atomic_write(out / JSON_NAME, lambda p: save_stats(venv, p))
    if replay and getattr(model, "replay_buffer", None) is not None:
        from .replay_buffer import NPZ_NAME, save_buffer

        # np.savez appends ".npz" to a path without it: the temporary name keeps the suffix.
        tmp = out / "replay_buffer.tmp.npz"
        save_buffer(model.replay_buffer, tmp)
        os.replace(tmp, out / NPZ_NAME)
    meta = {**meta, "num_timesteps": int(model.num_timesteps)}
    _atomic_write(out / "agent.json", lambda p: p.write_text(json.dumps(meta, indent=2)))


def train(
    algo: str,
    timesteps: int | None,
    seed: int,
    out: str | Path,
    conf_file: str | Path | None = None,
    resume: str | Path | None = None,
    n_envs: int | None = None,
    eval_freq: int = 50_000,
    eval_episodes: int = 20,
    checkpoint_freq: int = 100_000,
    vec: str = "native",
    keep_checkpoints: bool = False,
    progress_bar: bool = True,
    tensorboard: bool = True,
    verbose: int = 0,
    trust_model: bool = False,
) -> Path:
    """Train (or resume) and save into ``out``; returns the run directory.

    ``trust_model``: resuming, also load the pickled files of an older run (``vecnormalize.pkl``,
    ``replay_buffer.pkl``, zip entries only unpickling reads); only for files the user trusts."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecNormalize

    from . import normalization
    from .callbacks import CheckpointRunCallback, SuiteEvalCallback

    algo = algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"--algo must be one of {list(ALGOS)}, got {algo!r}")
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    out = Path(out)
    hp = load_hyperparams(algo, conf_file)
    n_envs = int(n_envs or hp.get("n_envs", 1))
    total = int(timesteps if timesteps is not None else float(hp.get("n_timesteps", 100_000)))
    frame_stack = int(hp.get("frame_stack", 1))
    env_kwargs = dict(hp.get("env_kwargs", {}) or {})
    norm_kwargs = normalize_kwargs(hp.get("normalize", True))
    policy_kwargs = parse_kwargs(hp.get("policy_kwargs"), "policy_kwargs")
    valve_increment = float(hp.get("valve_increment", 0.0))
    if valve_increment and vec != "native":
        raise ValueError("valve_increment (incremental valve actions) needs the native vector env (--vec native)")
    from .actions import check_valve_action

    valve_action = check_valve_action(str(hp.get("valve_action", "absolute")))
    if valve_action != "absolute" and (vec != "native" or valve_increment):
        raise ValueError(f"valve_action {valve_action!r} needs the native vector env (--vec native) and no "
                         "valve_increment")
    feature_set = feature_set_of(hp)
    from .realism_mix import run_realism_mix

    realism_mix = run_realism_mix(hp, resume)
    venv = make_vec_env(n_envs, seed, frame_stack, vec=vec, valve_increment=valve_increment,
                        feature_set=feature_set, valve_action=valve_action, realism_mix=realism_mix,
                        peak_reward=hp.get("peak_reward", 0.0), **env_kwargs)
    algo_kwargs = algo_kwargs_from(hp)
    cls = algo_class(algo)
    tb = str(out / "tb") if tensorboard else None
    # Read before training: resuming in place (--out == --resume), the checkpoints overwrite DIR/agent.json.
    previous_wall_time_s = _previous_wall_time(resume)
    if resume is not None:
        rdir = Path(resume)
        from .replay_buffer import load_buffer
        from .sb3_zip import load_model

        venv = normalization.wrap(venv, rdir, trust_model=trust_model)
        # The schedules, noise and training frequency are the YAML's (the zip's pickled ones are not read).
        overrides = {k: v for k, v in algo_kwargs.items() if k in RESUMED_FROM_YAML}
        model = load_model(cls, rdir / "model.zip", trust_model=trust_model, overrides=overrides, env=venv,
                           device="cpu", tensorboard_log=tb)
        if algo in OFF_POLICY:
            load_buffer(model, rdir, trust_model=trust_model)
        remaining = max(total - model.num_timesteps, 0)
        reset_num_timesteps = False
    else:
        venv = VecNormalize(venv, gamma=float(hp.get("gamma", 0.99)), **norm_kwargs)
        model = cls(hp.get("policy", "MlpPolicy"), venv, seed=seed, device="cpu", verbose=verbose,
                    tensorboard_log=tb, policy_kwargs=policy_kwargs, **algo_kwargs)
        remaining = total
        reset_num_timesteps = True
    meta = {
        "name": f"agent-{algo}",
        "algo": algo,
        "env_id": ENV_ID,
        "env_kwargs": env_kwargs,
        "frame_stack": frame_stack,
        "features": feature_set,
        "valve_increment": valve_increment,
        "valve_action": valve_action,
        "seed": seed,
        "n_envs": n_envs,
        "total_timesteps": total,
        "realism_mix": realism_mix.spec if realism_mix is not None else None,
        "hyperparams": {k: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v))
                        for k, v in hp.items()},
        "command": " ".join(shlex.quote(a) for a in sys.argv),
    }
    if resume is None and hp.get("init_from"):  # fine-tuning a trained agent (agents/warm_start.py)
        from .warm_start import warm_start

        meta["init_from"] = {"path": str(hp["init_from"]),
                             "num_timesteps": warm_start(model, venv, hp["init_from"], meta,
                                                           trust_model=trust_model).get("num_timesteps")}
    callbacks = [CheckpointRunCallback(out, meta, every=checkpoint_freq, replay=algo in OFF_POLICY,
                                       keep=keep_checkpoints)]
    if eval_freq > 0:
        # eval_realism: the track the best checkpoint is picked on (a realism profile name or dict).
        eval_kwargs = {**env_kwargs, **({"realism": hp["eval_realism"]} if "eval_realism" in hp else {})}
        callbacks.append(SuiteEvalCallback(out, meta, every=eval_freq, episodes=eval_episodes,
                                           env_kwargs=eval_kwargs))
    t0 = time.time()
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), progress_bar=progress_bar,
                    reset_num_timesteps=reset_num_timesteps, tb_log_name=algo)
    meta["train_wall_time_s"] = time.time() - t0 + previous_wall_time_s
    save_run(model, venv, out, meta, replay=algo in OFF_POLICY)
    if eval_freq > 0:
        callbacks[-1].evaluate_now(model)
    venv.close()
    return out


def _previous_wall_time(resume: str | Path | None) -> float:
    """Training wall time [s] of the run being resumed (0 for a new run)."""
    if resume is None:
        return 0.0
    meta = Path(resume) / "agent.json"
    return float(json.loads(meta.read_text()).get("train_wall_time_s", 0.0)) if meta.is_file() else 0.0


def run_from_args(args: argparse.Namespace) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    out = train(args.algo, args.timesteps, args.seed, args.out, conf_file=args.conf_file, resume=args.resume,
                n_envs=args.n_envs, eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
                checkpoint_freq=args.checkpoint_freq, vec=args.vec,
                keep_checkpoints=args.keep_checkpoints, progress_bar=not args.no_progress,
                tensorboard=not args.no_tensorboard, trust_model=args.trust_model)
    agent = AgentController.load(out)
    print(f"saved {agent.meta['algo']} agent after {agent.model.num_timesteps} steps to {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from .cli import add_arguments

    parser = argparse.ArgumentParser(prog="python -m impact_gym.agents.train", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
