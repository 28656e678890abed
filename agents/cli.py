"""The ``impact-gym train`` subcommand: arguments only, so the CLI starts without importing torch."""

from __future__ import annotations

import argparse
from typing import Any

from .algos import ALGOS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the YAML's n_timesteps)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run directory (model.zip, vecnormalize.json, agent.json, tb/)")
    p.add_argument("--conf-file", default=None, help="rl-zoo3 YAML (default agents/hyperparams/<algo>.yml)")
    p.add_argument("--resume", default=None, help="continue the run saved in this directory")
    p.add_argument("--force", action="store_true", help="train into an --out that holds another run (overwriting it)")
    p.add_argument("--device", default="cpu", help="torch device: cpu (default), cuda, cuda:N or auto")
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


def add_sweep_parser(subparsers: Any) -> None:
    """Register ``sweep`` (``impact_gym.agents.sweep``) on the ``impact-gym`` CLI."""
    p = subparsers.add_parser(
        "sweep", help="train a grid of configurations x seeds (process pool or Ray), IQM and 95 %% CI over seeds",
        description="Multi-seed training sweep: every configuration of the sweep file's grid trained once per "
                    "seed, scored on the held-out suite per realism track, aggregated over seeds (IQM, 95-percent "
                    "bootstrap CI) with learning curves. Runs already finished in --out are reused.")
    p.add_argument("--config", required=True, metavar="FILE.yml", help="sweep file (impact_gym.agents.sweep_config)")
    p.add_argument("--seeds", default="0-4", help="seeds of every configuration: 0-9, 0,3,7, 0-4,10 (default 0-4)")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep directory (runs/, sweep.json, summary.md)")
    from impact_gym.baselines.parallel import add_backend_arguments

    add_backend_arguments(p)
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_run_sweep)


def _run_sweep(args: argparse.Namespace) -> int:
    from impact_gym.baselines.parallel import backend_kwargs

    from .sweep import run_sweep
    from .sweep_config import load_sweep_config, parse_seeds

    cfg = load_sweep_config(args.config)
    summary = run_sweep(cfg, parse_seeds(args.seeds), args.out, progress=not args.no_progress,
                        **backend_kwargs(args))
    from .sweep import summary_markdown

    print(summary_markdown(summary["aggregate"]))
    print(f"wrote {args.out}/sweep.json, {args.out}/summary.md ({summary['meta']['reused_runs']} of "
          f"{len(summary['runs'])} runs reused from an earlier sweep)")
    return 0


def add_tune_parser(subparsers: Any) -> None:
    """Register ``tune`` (rl-zoo3's Optuna search, ``impact_gym.agents.tune``) on the ``impact-gym`` CLI."""
    from .tune import add_arguments as add_tune_arguments

    p = subparsers.add_parser(
        "tune", help="hyperparameter search with rl-zoo3's Optuna support (shared storage URL: many machines)",
        description="Hyperparameter search through rl-zoo3 (python -m rl_zoo3.train -optimize) with an Optuna "
                    "storage: a SQLite file on one machine, a database server URL for many (run the same "
                    "command on every machine).")
    add_tune_arguments(p)
    p.set_defaults(func=_run_tune)


def _run_tune(args: argparse.Namespace) -> int:
    from .tune import run_tune

    return run_tune(args)


def main(argv: list[str] | None = None) -> int:
    """``python -m impact_gym.agents``: the ``train`` subcommand alone."""
    parser = argparse.ArgumentParser(prog="python -m impact_gym.agents",
                                     description="Train a stable-baselines3 agent (PPO, SAC, TD3, TQC) on the env.")
    add_arguments(parser)
    return _run(parser.parse_args(argv))
