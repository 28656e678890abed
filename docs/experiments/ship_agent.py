"""Ship a trained run as one of the packaged agents (``agents/pretrained*``): its model, statistics, config, record.

    python docs/experiments/ship_agent.py RUN_DIR agents/pretrained_robust --name pretrained-robust \
        --conf agents/hyperparams/experiments/ppo_robust_residual.yml --command "..." --selected-by "..."

Copies ``model.zip`` and ``vecnormalize.json`` (data only: ``agents/sb3_zip.py`` loads the zip without
unpickling), the YAML beside them, and ``agent.json`` with the agent's ``name``, the command that reproduces
it and the selection rule; refuses a run with pickled files (the shipped agents load through the safe loader).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def ship(run: Path, dest: Path, name: str, conf: Path, command: str, selected_by: str) -> Path:
    if list(run.glob("*.pkl")):
        raise SystemExit(f"{run}: holds pickled files; ship only runs of impact-gym train (data-only files)")
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.glob("*.yml"):
        old.unlink()
    for f in ("model.zip", "vecnormalize.json"):
        shutil.copy2(run / f, dest / f)
    shutil.copy2(conf, dest / conf.name)
    meta = json.loads((run / "agent.json").read_text())
    meta.update({"name": name, "command": command, "selected_by": selected_by})
    (dest / "agent.json").write_text(json.dumps(meta, indent=2) + "\n")
    return dest


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("dest", type=Path)
    p.add_argument("--name", required=True)
    p.add_argument("--conf", required=True, type=Path)
    p.add_argument("--command", required=True)
    p.add_argument("--selected-by", required=True)
    a = p.parse_args()
    print(ship(a.run, a.dest, a.name, a.conf, a.command, a.selected_by))


if __name__ == "__main__":
    main()
