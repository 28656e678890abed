"""The compiled kernel of two source trees in one process (A/B): e.g. main before a move of the physics and after it.

    python benchmarks/bench_kernel_ab.py --before /work/main [--num-envs 256] [--repeats 15] [--steps 60]

``--before``'s ``impact_gym/physics`` folder is copied into a temporary package and imported beside this tree's
``impact_gym.physics`` (the physics imports only itself, so the copy runs as it is). Both kernels step the same
rows (a vector env's after a seeded reset: randomized scenarios) with the same random valve openings, serial
(``step_batch``) and parallel (``step_batch_parallel``), alternating before and after; the median time ratio
after / before is reported with the fastest-run ratio, and whether the final states and output rows are
bit-identical. Unlike ``bench_step_ab.py`` (whole env steps in fresh interpreters) both sides see the same
process and the same moment's load, so a shared machine still resolves a few per cent.
"""

from __future__ import annotations

import argparse
import importlib
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np

import impact_gym
from impact_gym.physics import kernel as after_kernel


def load_kernel(tree: Path, into: Path) -> ModuleType:
    """``tree``'s ``physics/kernel.py`` imported as ``physics_before.kernel`` from a copy under ``into``."""
    shutil.copytree(tree / "impact_gym" / "physics", into / "physics_before")
    sys.path.insert(0, str(into))
    return importlib.import_module("physics_before.kernel")


def timed(kernel: ModuleType, fn: str, state0: np.ndarray, prm: np.ndarray, areas: np.ndarray,
          dt: float) -> tuple[float, np.ndarray, np.ndarray]:
    state = state0.copy()
    out = np.zeros((state.shape[0], kernel.N_OUT))
    step = getattr(kernel, fn)
    t0 = time.perf_counter()
    for area in areas:
        step(state, prm, area, dt, out)
    return time.perf_counter() - t0, state, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True, help="source tree of the reference kernel")
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args()
    envs = gym.make_vec(impact_gym.ENV_ID, num_envs=args.num_envs, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    sim = envs.unwrapped.simulator
    state0, prm, dt = sim.state.copy(), sim.prm.copy(), sim.dt
    areas = np.random.default_rng(0).uniform(0.0, sim.absorber.valve_area_max_m2, size=(args.steps, args.num_envs))
    report: dict[str, object] = {"command": " ".join(sys.argv)}
    with tempfile.TemporaryDirectory() as tmp:
        before_kernel = load_kernel(args.before.resolve(), Path(tmp))
        for fn in ("step_batch", "step_batch_parallel"):
            for k in (before_kernel, after_kernel):  # compile or load the numba cache
                timed(k, fn, state0, prm, areas, dt)
            times: dict[str, list[float]] = {"before": [], "after": []}
            for _ in range(args.repeats):
                tb, sb, ob = timed(before_kernel, fn, state0, prm, areas, dt)
                ta, sa, oa = timed(after_kernel, fn, state0, prm, areas, dt)
                times["before"].append(tb)
                times["after"].append(ta)
            same = bool(np.array_equal(sb.view(np.uint64), sa.view(np.uint64))
                        and np.array_equal(ob.view(np.uint64), oa.view(np.uint64)))
            ratio = statistics.median(times["after"]) / statistics.median(times["before"])
            fastest = min(times["after"]) / min(times["before"])
            report[fn] = {"after_over_before": ratio, "fastest_after_over_before": fastest, "bit_identical": same}
            print(f"{fn:20s} ({args.num_envs} envs, {args.steps} steps): time after / before = {ratio:.3f} "
                  f"(fastest runs {fastest:.3f}); states and outputs bit-identical: {same}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
