"""Bit identity of a change: a hash of every controller's traces and records, before it and after it.

    python benchmarks/bit_identity.py --before 478e4ce [--controllers eppc,hpc] [--presets paper4|all] [--seeds 2]

For each controller, one SHA-256 over the episodes of ``--presets`` (``paper4``: single-nominal, double-10.4ms,
double-10.4ms-contact-low, double-viscous; ``all``: every paper and bouncing preset) on the three realism tracks
(ideal, lab, harsh) and ``--seeds`` reset seeds: every trace field (float64 bytes) and the record without its
decision time. ``--before`` is a git revision: its tree is exported to a temporary folder (``baselines/`` and
``agents/`` linked in as ``impact_gym.baselines`` and ``impact_gym.agents``, as the package installs them) and
hashed in a child interpreter with it first on ``PYTHONPATH``; "after" is this checkout. A move that changes no
result prints the same hash on both sides for every controller.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CONTROLLERS = ("eppc", "eppc-robust", "eppc-contact", "eppc-optimal", "hpc", "hpc-analog", "passive", "oracle",
               "pretrained", "pretrained-ppo", "pretrained-robust")
PAPER4 = ("single-nominal", "double-10.4ms", "double-10.4ms-contact-low", "double-viscous")
TRACKS = ("ideal", "lab", "harsh")


def hashes(controllers: list[str], presets: str, seeds: int) -> dict[str, str]:
    """``{controller: hex digest}`` of this interpreter's ``impact_gym`` (module docstring)."""
    import gymnasium as gym
    import numpy as np

    import impact_gym
    from impact_gym.baselines.controllers import make_controller
    from impact_gym.baselines.episode import run_episode
    from impact_gym.scenario import BOUNCING_PRESETS, PRESETS

    names = list(PAPER4) if presets == "paper4" else sorted(PRESETS) + sorted(BOUNCING_PRESETS)
    out = {}
    for name in controllers:
        digest = hashlib.sha256()
        for track in TRACKS:
            env = gym.make(impact_gym.ENV_ID, realism=track)
            controller = make_controller(name, env)
            for preset in names:
                for seed in range(seeds):
                    result = run_episode(env, controller, preset, seed=seed)
                    for key in sorted(result.trace):
                        digest.update(key.encode())
                        digest.update(np.ascontiguousarray(result.trace[key], dtype=np.float64).tobytes())
                    record = {k: v for k, v in result.record.items() if k != "decision_time_s"}
                    digest.update(json.dumps(record, sort_keys=True, default=repr).encode())
            env.close()
        out[name] = digest.hexdigest()[:16]
    return out


def export(revision: str, into: Path) -> None:
    """``revision``'s tree under ``into``, with ``baselines/`` and ``agents/`` linked into ``impact_gym/``."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", revision], capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    for folder in ("baselines", "agents"):
        (into / "impact_gym" / folder).symlink_to(into / folder, target_is_directory=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="git revision before the change")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--presets", choices=("paper4", "all"), default="paper4")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    controllers = args.controllers.split(",")
    if args.child:
        import impact_gym

        if not impact_gym.__file__.startswith(os.environ["PYTHONPATH"]):
            raise SystemExit(f"the before tree's impact_gym was not imported: {impact_gym.__file__}")
        print(json.dumps(hashes(controllers, args.presets, args.seeds)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        export(args.before, Path(tmp))
        env = {**os.environ, "PYTHONPATH": tmp, "OMP_NUM_THREADS": "1"}
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--before", args.before,
               "--controllers", args.controllers, "--presets", args.presets, "--seeds", str(args.seeds)]
        child = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True, check=True)
        before = json.loads(child.stdout.strip().splitlines()[-1])
    after = hashes(controllers, args.presets, args.seeds)
    for name in controllers:
        same = "same" if before[name] == after[name] else "DIFFERENT"
        print(f"{name:22s} before {before[name]}  after {after[name]}  {same}")
    print(json.dumps({"command": " ".join(sys.argv), "before": before, "after": after,
                      "identical": before == after}))


if __name__ == "__main__":
    main()
