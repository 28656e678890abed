"""The ``impact-gym train`` subcommand: arguments only, so the CLI starts without importing torch."""

from __future__ import annotations

import argparse
from typing import Any

ALGOS = ("ppo", "sac", "td3", "tqc")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the YAML's n_timesteps)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run directory (model.zip, vecnormalize.json, agent.json, tb/)")
    p.add_argument("--conf-file", default=None, help="rl-zoo3 YAML (default agents/hyperparams/<algo>.yml)")
    p.add_argument("--resume", default=None, help="continue the run saved in this directory")
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--eval-freq", type=int, default=50_000, help="env steps between suite evaluations (0: none)")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--checkpoint-freq", type=int, default=100_000)
    p.add_argument("--vec", choices=("native", "dummy"), default="native")
    p.add_argument("--keep-checkpoints", action="store_true", help="keep every checkpoint in DIR/checkpoints/")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-tensorboard", action="store_true")
    p.add_argument("--trust-model", action="store_true",
                   help="with --resume: also load pickled files of the run (vecnormalize.pkl, replay_buffer.pkl); "
                        "a pickle can run any code, use only for files you trust (docs/security.md)")


def _run(args: argparse.Namespace) -> int:
    from .train import run_from_args  # torch and SB3 load here, not at CLI start-up

    return run_from_args(args)


def add_train_parser(subparsers: Any) -> None:
    """Register ``train`` on the ``impact-gym`` CLI (``impact_gym.baselines.cli.PLUGIN_PARSERS``)."""
    p = subparsers.add_parser("train", help="train a stable-baselines3 agent on the optimal-path reward",
                              description="Train a stable-baselines3 agent (PPO, SAC, TD3, TQC) on the env.")
    add_arguments(p)
    p.set_defaults(func=_run)
