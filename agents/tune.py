"""Hyperparameter search through rl-zoo3's Optuna support: ``impact-gym tune``.

    impact-gym tune --algo ppo --storage sqlite:///ppo_study.db --study-name ppo-1 --trials 20 --timesteps 200000

runs ``python -m rl_zoo3.train --optimize-hyperparameters`` on the env with the project's rl-zoo3 file
(``--conf-file``; default ``agents/hyperparams/<algo>.yml``) and an Optuna storage URL: a SQLite file for one
machine, a database server (``postgresql://user:password@host/db``, ``mysql+pymysql://...``) for many. Every
machine runs the same command with the same ``--storage`` and ``--study-name``; Optuna hands each trial to one
of them, and ``--trials`` counts the trials of each machine (``--max-total-trials``: of the whole study). The
objective is rl-zoo3's: the mean return of ``--eval-episodes`` evaluation episodes after each of
``--n-evaluations`` evaluations (the pruner stops poor trials early). Afterwards the best trial's parameters are
printed from the storage; rl-zoo3 writes its report (a CSV of the trials) under ``--log-folder``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path
from typing import Any

from impact_gym import ENV_ID

from .algos import ALGOS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--conf-file", default=None, help="rl-zoo3 YAML (default agents/hyperparams/<algo>.yml)")
    p.add_argument("--storage", required=True, metavar="URL",
                   help="Optuna storage: sqlite:///FILE.db (one machine) or a database URL (many machines)")
    p.add_argument("--study-name", required=True, help="study name (the same on every machine of one search)")
    p.add_argument("--trials", type=int, default=10, help="trials run by this command (default 10)")
    p.add_argument("--max-total-trials", type=int, default=None, help="trials of the whole study, all machines")
    p.add_argument("--timesteps", type=int, required=True, help="env steps of every trial")
    p.add_argument("--n-evaluations", type=int, default=2, help="evaluations per trial (pruning points)")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--sampler", choices=("random", "tpe", "auto"), default="tpe")
    p.add_argument("--pruner", choices=("halving", "median", "none"), default="median")
    p.add_argument("--n-jobs", type=int, default=1, help="trials in parallel in this process (threads)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-folder", default="logs/tune", help="rl-zoo3's log folder (default logs/tune)")


def check_storage(url: str) -> str:
    """An Optuna/SQLAlchemy storage URL (``dialect://...``); ``ValueError`` naming the field otherwise."""
    if not isinstance(url, str) or "://" not in url or url.startswith("://"):
        raise ValueError(f"--storage must be a database URL such as sqlite:///study.db or "
                         f"postgresql://user:password@host/db, got {url!r}")
    return url


def zoo_command(args: argparse.Namespace) -> list[str]:
    """The ``python -m rl_zoo3.train`` command line of ``args``."""
    for name in ("trials", "timesteps", "n_evaluations", "eval_episodes", "n_jobs"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be an integer >= 1, got {getattr(args, name)}")
    from .literal_kwargs import check_zoo_section
    from .zoo_config import HYPERPARAMS_DIR, load_hyperparams

    conf = Path(args.conf_file) if args.conf_file else HYPERPARAMS_DIR / f"{args.algo}.yml"
    if not conf.is_file():
        raise ValueError(f"--conf-file: no such file {conf}")
    if conf.suffix not in (".yml", ".yaml"):  # rl-zoo3 runs a .py config and imports a module name
        raise ValueError(f"--conf-file {conf}: expected a YAML file (.yml), which rl-zoo3 reads as data")
    # rl-zoo3 evaluates some strings of the file and imports the classes it names: only literals and the
    # project's stack (docs/security.md).
    check_zoo_section(load_hyperparams(args.algo, conf), f"--conf-file {conf}")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", args.algo, "--env", ENV_ID, "--gym-packages",
           "impact_gym", "--conf-file", str(conf), "--optimize-hyperparameters", "--storage",
           check_storage(args.storage), "--study-name", args.study_name, "--n-trials", str(args.trials),
           "--n-timesteps", str(args.timesteps), "--n-evaluations", str(args.n_evaluations), "--eval-episodes",
           str(args.eval_episodes), "--sampler", args.sampler, "--pruner", args.pruner, "--n-jobs",
           str(args.n_jobs), "--seed", str(args.seed), "--log-folder", args.log_folder, "--no-optim-plots",
           "--vec-env", "dummy"]
    if args.max_total_trials is not None:
        cmd += ["--max-total-trials", str(args.max_total_trials)]
    return cmd


def best_trial(storage: str, study_name: str) -> dict[str, Any]:
    """``{"number", "value", "params", "n_complete"}`` of the study's best trial (from the storage)."""
    import optuna

    study = optuna.load_study(study_name=study_name, storage=storage)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        raise ValueError(f"study {study_name!r} in {storage} has no complete trial")
    best = study.best_trial
    return {"number": best.number, "value": best.value, "params": best.params, "n_complete": len(done)}


def run_tune(args: argparse.Namespace) -> int:
    cmd = zoo_command(args)
    print("running:", " ".join(cmd[1:]), flush=True)
    status = subprocess.run(cmd, check=False).returncode
    if status != 0:
        raise ValueError(f"rl-zoo3 stopped with exit status {status} (its messages are above)")
    best = best_trial(args.storage, args.study_name)
    print(f"best of {best['n_complete']} complete trials: trial {best['number']}, mean return {best['value']:.4g}, "
          f"parameters {best['params']}")
    return 0
