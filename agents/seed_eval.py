"""Every checkpoint of a training run on the held-out tracks: the data of the seed statistics.

    python -m impact_gym.agents.seed_eval RUN_DIR [RUN_DIR ...] [--tracks ideal,lab,harsh] [--episodes 100]

For each run directory (``impact-gym train ... --keep-checkpoints``) it plays the final policy and every
``checkpoints/step_<N>`` on each track's held-out suite (``impact_gym.baselines.tracks``) in one vector env
(``agents/track_eval.py``) and writes ``RUN_DIR/track_eval.json``::

    {"run": ..., "seed": ..., "tracks": {"lab": {"<steps>": [record, ...], ...}, ...}}

with the records of ``evaluate_batched`` (seed, peak force [N], return, bottom-out). Ratios are formed later
against the references of the same seeds (``agents/seed_report.py``), so this file holds measurements only.
A run whose ``agent.json`` names an ``init_from`` parent also gets the parent at step 0 (the start of the
fine-tuning curve); a residual run of the ``eppc-robust-residual`` map without a parent gets its prior there
(the policy at ``b = 0``: ``eppc-robust`` itself, ``agents/robust_prior.py``).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from .policy import AgentController
from .robust_prior import ROBUST_MAPS
from .track_eval import evaluate_batched

TRACK_NAMES = ("ideal", "lab", "harsh")


#: ``policies_of``'s step-0 entry of a residual run without a parent: its prior, the policy at b = 0.
PRIOR = "prior"


def policies_of(run: Path) -> list[tuple[int, Path | str]]:
    """``(env steps, directory)`` of the run's kept checkpoints, its final policy and its parent or prior (step 0)."""
    meta = json.loads((run / "agent.json").read_text())
    out: dict[int, Path | str] = {int(meta["num_timesteps"]): run}
    for ck in sorted((run / "checkpoints").glob("step_*")):
        out.setdefault(int(ck.name.removeprefix("step_")), ck)
    parent = (meta.get("init_from") or {}).get("path")
    if parent:
        from .warm_start import resolve_init_from

        out.setdefault(0, resolve_init_from(parent))
    elif meta.get("valve_action") in ROBUST_MAPS:
        out.setdefault(0, PRIOR)
    return sorted(out.items())


class ZeroPolicy:
    """A policy whose every output is 0 (the residual map then sends its prior's command)."""

    def predict(self, x, deterministic=True):
        import numpy as np

        return np.zeros((len(x), 1), dtype=np.float32), None


def load_policy(run: Path, path: Path | str) -> AgentController:
    if path == PRIOR:
        return AgentController(ZeroPolicy(), json.loads((run / "agent.json").read_text()))
    return AgentController.load(path)


def evaluate_run(run: Path, tracks: tuple[str, ...] = TRACK_NAMES, episodes: int | None = None) -> dict[str, Any]:
    from impact_gym.baselines.tracks import get_track

    run = Path(run)
    meta = json.loads((run / "agent.json").read_text())
    result: dict[str, Any] = {"run": str(run), "seed": meta.get("seed"), "tracks": {t: {} for t in tracks}}
    for steps, path in policies_of(run):
        agent = load_policy(run, path)
        for name in tracks:
            track = get_track(name)
            result["tracks"][name][str(steps)] = evaluate_batched(agent, track.suite(episodes),
                                                                  realism=track.realism)
    tmp = run / "track_eval.json.tmp"
    tmp.write_text(json.dumps(result))
    os.replace(tmp, run / "track_eval.json")
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m impact_gym.agents.seed_eval", description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--tracks", default=",".join(TRACK_NAMES))
    parser.add_argument("--episodes", type=int, default=None, help="a prefix of each suite (default: all 100)")
    args = parser.parse_args(argv)
    for run in args.runs:
        evaluate_run(run, tuple(args.tracks.split(",")), args.episodes)
        print(f"wrote {run / 'track_eval.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
