"""env.step throughput of two source trees in one run (A/B): e.g. main before a kernel change and after it.

    python benchmarks/bench_step_ab.py --before /work/main --after . [--seconds 3] [--repeats 5] [--num-envs 256]

Each measurement runs in a fresh interpreter of one tree (its ``.venv/bin/python``, whose editable install is that
tree's ``impact_gym``; else this interpreter with ``PYTHONPATH`` on the tree), with
``bench_env.time_single`` (one ``gym.make`` env, resets included, seeded constant-random valve) and
``bench_env.time_vector`` (the native vector env), and the fastest of 7 runs of the same 100 steps from the
same reset (``*_best``: the least disturbed by a loaded machine); before and after alternate (A B A B ...) so
both see the same machine load, and the medians and their ratio are reported. A warm-up run per tree fills
numba's cache first.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CHILD = """
import json, sys
sys.path.insert(0, {bench!r})
from bench_env import time_single, time_vector
import impact_gym
assert impact_gym.__file__.startswith({tree!r}), impact_gym.__file__
import time
import gymnasium as gym
import numpy as np
def best(make, steps, n):  # the fastest of 7 runs of the same steps from the same reset: least disturbed by load
    env = make()
    a = np.random.default_rng(0).uniform(-1, 1, size=(n, 1)).astype(np.float32)
    times = []
    for _ in range(7):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(a if n > 1 else a[0])
        times.append(time.perf_counter() - t0)
    return steps * n / min(times)
print(json.dumps({{"single": time_single(impact_gym.ENV_ID, {seconds}, 0, True),
                  "vector": time_vector(impact_gym.ENV_ID, {num_envs}, {seconds}, 0, True),
                  "single_best": best(lambda: gym.make(impact_gym.ENV_ID), 100, 1),
                  "vector_best": best(lambda: gym.make_vec(impact_gym.ENV_ID, num_envs={num_envs},
                                                           vectorization_mode="vector_entry_point"),
                                      100, {num_envs})}}))
"""


def measure(tree: Path, seconds: float, num_envs: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    venv_python = tree / ".venv" / "bin" / "python"
    python = str(venv_python) if venv_python.exists() else sys.executable
    code = CHILD.format(bench=str(HERE), tree=str(tree), seconds=seconds, num_envs=num_envs)
    out = subprocess.run([python, "-c", code], env=env, cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True)
    ap.add_argument("--after", type=Path, default=HERE.parent)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--num-envs", type=int, default=256)
    args = ap.parse_args()
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    for tree in trees.values():
        measure(tree, 0.3, args.num_envs)  # compile or load the numba cache
    runs: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
    load = os.getloadavg()[0]
    for _ in range(args.repeats):
        for name, tree in trees.items():
            runs[name].append(measure(tree, args.seconds, args.num_envs))
    report = {"command": " ".join(sys.argv), "load_average_before": load, "load_average_after": os.getloadavg()[0]}
    for kind in ("single", "vector", "single_best", "vector_best"):
        med = {name: statistics.median(r[kind] for r in runs[name]) for name in trees}
        ratio = med["after"] / med["before"]
        report[kind] = {**{f"{n}_steps_s": m for n, m in med.items()}, "after_over_before": ratio}
        width = "1 env" if kind.startswith("single") else f"{args.num_envs} envs"
        print(f"{kind:11s} ({width}): before {med['before']:,.0f}, "
              f"after {med['after']:,.0f} env-steps/s, after / before = {med['after'] / med['before']:.3f}")
    report["runs"] = runs
    print(json.dumps(report))


if __name__ == "__main__":
    main()
