"""The checks of ``impact-gym train``'s input, each a one-line ``ValueError`` naming the option or key and what
is accepted (the CLI prints it and exits with status 2), made before anything is trained or overwritten."""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Any

#: Files whose presence makes a directory a run (``impact_gym.agents.checkpoints``).
RUN_FILES = ("model.zip", "agent.json")


def check_counts(**counts: int | None) -> None:
    """``--timesteps``, ``--n-envs``, ``--eval-episodes`` must be >= 1; ``--eval-freq``, ``--checkpoint-freq`` >= 0
    (``None``: the YAML's value)."""
    for name, value in counts.items():
        if value is None:
            continue
        low = 0 if name.endswith("freq") else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"--{name.replace('_', '-')} must be an integer >= {low}, got {value!r}")


def check_run_dirs(algo: str, out: Path, resume: Path | None, force: bool) -> None:
    """``--resume DIR`` must be a run of the same algorithm; an ``--out`` that holds a run is refused unless it is
    the run being resumed or ``--force`` is given."""
    if resume is not None:
        if not resume.is_dir():
            raise ValueError(f"--resume {resume}: no such run directory")
        if not (resume / "model.zip").is_file():
            raise ValueError(f"--resume {resume}: not a run directory (no model.zip)")
        meta_path = resume / "agent.json"
        if meta_path.is_file():
            try:
                trained = json.loads(meta_path.read_text()).get("algo")
            except (json.JSONDecodeError, UnicodeDecodeError, AttributeError) as exc:
                raise ValueError(f"--resume {resume}: agent.json is not a JSON object ({exc})") from exc
            if trained is not None and str(trained).lower() != algo:
                raise ValueError(f"--resume {resume}: the run was trained with --algo {trained}, not {algo} "
                                 f"(resume it with --algo {trained})")
    held = [f for f in RUN_FILES if (out / f).exists()]
    same = resume is not None and out.resolve() == resume.resolve()
    if held and not same and not force:
        raise ValueError(f"--out {out} holds a run already ({', '.join(held)}): continue it with --resume {out}, "
                         "or pass --force to train a new one over it")


def check_algo_kwargs(cls: Any, algo: str, kwargs: dict[str, Any], source: str) -> None:
    """Every hyperparameter the YAML gives the algorithm must be an argument of its constructor (a typo would be a
    ``TypeError`` deep inside SB3)."""
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    accepted = sorted(k for k in params if k not in ("self", "policy", "env"))
    unknown = sorted(set(kwargs) - set(accepted))
    if unknown:
        raise ValueError(f"{source}: unknown hyperparameter(s) {unknown} for {algo}; accepted: {accepted} and "
                         "rl-zoo3's n_envs, n_timesteps, policy, policy_kwargs, normalize, frame_stack, env_wrapper")
