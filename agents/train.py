"""Train a stable-baselines3 agent on the optimal-path reward (``impact-gym train``).

Also ``python -m impact_gym.agents`` (``impact_gym.agents.cli.main``). The loop: the hyperparameters of an rl-zoo3 YAML
(``impact_gym.agents.zoo_config``), the training env (``impact_gym.agents.training_env``) with ``VecNormalize``
(observations only), a new model or one resumed from a run directory, ``learn`` with the checkpoint and suite
evaluation callbacks (``impact_gym.agents.callbacks``), and the final checkpoint (``impact_gym.agents.checkpoints``:
model, ``vecnormalize.json``, ``agent.json`` and, off-policy, ``replay_buffer.npz``, each written atomically, so
an interrupted run leaves no torn file and ``--resume DIR`` continues where it stopped).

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

from impact_gym import ENV_ID

from .algos import ALGOS, algo_class
from .checkpoints import save_checkpoint
from .literal_kwargs import parse_kwargs
from .policy import AgentController
from .robust_prior import ROBUST_MAPS
from .train_checks import check_algo_kwargs, check_counts, check_run_dirs
from .training_env import make_vec_env
from .zoo_config import algo_kwargs_from, feature_set_of, load_hyperparams, normalize_kwargs

OFF_POLICY = ("sac", "td3", "tqc")
#: Constructor arguments a resumed model takes from the YAML rather than from its zip's pickled entries.
RESUMED_FROM_YAML = ("learning_rate", "clip_range", "clip_range_vf", "action_noise", "train_freq")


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
    force: bool = False,
    device: str = "cpu",
) -> Path:
    """Train (or resume) and save into ``out``; returns the run directory.

    ``trust_model``: resuming, also load the pickled files of an older run (``vecnormalize.pkl``,
    ``replay_buffer.pkl``, zip entries only unpickling reads); only for files the user trusts. ``force``: train
    into an ``out`` that holds another run (refused otherwise, ``train_checks``). ``device``: torch's (``cpu``,
    ``cuda``, ``auto``). Ctrl-C saves a checkpoint that ``resume`` continues, then re-raises."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecNormalize

    from . import normalization
    from .callbacks import CheckpointRunCallback, SuiteEvalCallback

    algo = algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"--algo must be one of {list(ALGOS)}, got {algo!r}")
    out = Path(out)
    check_counts(timesteps=timesteps, n_envs=n_envs, eval_freq=eval_freq, eval_episodes=eval_episodes,
                 checkpoint_freq=checkpoint_freq)
    check_run_dirs(algo, out, None if resume is None else Path(resume), force)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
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
    if (valve_action in ROBUST_MAPS) != (feature_set == "eppc-robust"):
        raise ValueError(f"valve_action {sorted(ROBUST_MAPS)} and feature_set 'eppc-robust' go together (the map "
                         f"hands the prior's command to the features), got {valve_action!r} with {feature_set!r}")
    from .realism_mix import run_realism_mix

    realism_mix = run_realism_mix(hp, resume)
    venv = make_vec_env(n_envs, seed, frame_stack, vec=vec, valve_increment=valve_increment,
                        feature_set=feature_set, valve_action=valve_action, realism_mix=realism_mix,
                        peak_reward=hp.get("peak_reward", 0.0), **env_kwargs)
    algo_kwargs = algo_kwargs_from(hp)
    cls = algo_class(algo)
    check_algo_kwargs(cls, algo, algo_kwargs, str(conf_file or f"agents/hyperparams/{algo}.yml"))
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
                           device=device, tensorboard_log=tb)
        if algo in OFF_POLICY:
            load_buffer(model, rdir, trust_model=trust_model)
        remaining = max(total - model.num_timesteps, 0)
        reset_num_timesteps = False
    else:
        venv = VecNormalize(venv, gamma=float(hp.get("gamma", 0.99)), **norm_kwargs)
        model = cls(hp.get("policy", "MlpPolicy"), venv, seed=seed, device=device, verbose=verbose,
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
    start = int(model.num_timesteps)
    callback = CallbackList(callbacks)
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=callback, progress_bar=progress_bar,
                        reset_num_timesteps=reset_num_timesteps, tb_log_name=algo)
        else:  # nothing left to train: the final evaluation still needs the callbacks' model and a logger
            from stable_baselines3.common.logger import Logger

            model.set_logger(Logger(folder=None, output_formats=[]))  # learn() would have set one up
            callback.init_callback(model)
    except KeyboardInterrupt:
        meta["train_wall_time_s"] = time.time() - t0 + previous_wall_time_s
        save_checkpoint(model, venv, out, {**meta, "interrupted": True}, replay=algo in OFF_POLICY)
        print(f"impact-gym: training interrupted after {model.num_timesteps} steps: checkpoint saved in {out}; "
              f"continue with --resume {out}", file=sys.stderr)
        raise
    meta["train_wall_time_s"] = time.time() - t0 + previous_wall_time_s
    _say_if_more_than_asked(model, algo, start + remaining, n_envs, hp)
    save_checkpoint(model, venv, out, meta, replay=algo in OFF_POLICY)
    if eval_freq > 0:
        callbacks[-1].evaluate_now(model)
    venv.close()
    return out


def _say_if_more_than_asked(model: Any, algo: str, asked: int, n_envs: int, hp: dict[str, Any]) -> None:
    """SB3 trains whole rollouts (on-policy: ``n_steps x n_envs`` env steps) or whole vector steps (``n_envs``):
    say so when that is more than ``--timesteps`` asked for."""
    done = int(model.num_timesteps)
    if done <= asked:
        return
    unit = (f"whole rollouts of n_steps x n_envs = {int(hp.get('n_steps', 2048))} x {n_envs}" if algo == "ppo"
            else f"whole vector steps of n_envs = {n_envs}")
    print(f"impact-gym: note: trained {done} steps, {done - asked} more than the {asked} asked for: {algo} trains "
          f"{unit} env steps", file=sys.stderr)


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
                tensorboard=not args.no_tensorboard, trust_model=args.trust_model, force=args.force,
                device=args.device)
    agent = AgentController.load(out)
    print(f"saved {agent.meta['algo']} agent after {agent.model.num_timesteps} steps to {out}")
    return 0
