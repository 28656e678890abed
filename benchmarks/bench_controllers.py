"""Decision time of the scripted controllers against the env step, measured in the same run.

    python benchmarks/bench_controllers.py [--repeats 5] [--controllers eppc,hpc,...] [--realism lab] [--out FILE]

For each controller (default: eppc, eppc-contact, eppc-optimal, hpc, hpc-analog, passive, oracle) full episodes
of every paper preset (``impact_gym.baselines.suites.paper_suite``, each with its suite seed) are played in the
single-env
loop of the harness (``gym.make`` env, ``predict(obs, state, episode_start, deterministic=True)`` then
``env.step``). Every
``predict`` call and every ``env.step`` call is timed on its own (``time.perf_counter_ns``), so a controller's
decision time and the env step time come from the same episodes under the same machine load. Before timing,
each controller plays two untimed episodes (``single-nominal`` and ``double-10.4ms``: numba compilation or
cache load, first-call costs); then ``--repeats`` passes over the presets, the controllers interleaved within
each pass so they share the load.

Reported per controller: mean decision time [us] (the figure the target is about), median, 99th percentile and
maximum; the mean ``env.step`` time of its episodes and the ratio decision / step. Target: EPPC under 50 us per
decision on average, what a 10 kHz valve loop (the env's 1e-4 s control period) leaves for the decision with
room for sensing and actuation. The other controllers are measured against the same figure for information.

The machine is shared (2 cores, other engineers' jobs): the JSON records the load average before and after;
read the figures as upper bounds on an idle core.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

from machine import machine_info  # benchmarks/machine.py, beside this script

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from impact_gym.baselines.controllers import make_controller  # noqa: E402
from impact_gym.baselines.episode import make_env  # noqa: E402
from impact_gym.baselines.suites import paper_suite  # noqa: E402
from impact_gym.fileio import atomic_write  # noqa: E402

CONTROLLERS: tuple[str, ...] = ("eppc", "eppc-contact", "eppc-optimal", "hpc", "hpc-analog", "passive", "oracle")
TARGET_CONTROLLER = "eppc"
TARGET_DECISION_S = 50e-6
WARM_UP_SCENARIOS: tuple[str, ...] = ("single-nominal", "double-10.4ms")


def play(env: gym.Env, controller, scenario, seed: int) -> tuple[list[int], list[int]]:
    """One episode in the harness's loop; the wall times [ns] of every ``predict`` and every ``env.step``."""
    if hasattr(controller, "reset"):
        controller.reset()
    obs, _ = env.reset(seed=seed, options={"scenario": scenario})
    episode_start = np.ones((1,), dtype=bool)
    not_start = np.zeros((1,), dtype=bool)
    state = None
    decide: list[int] = []
    step: list[int] = []
    clock = time.perf_counter_ns
    shape = env.action_space.shape
    while True:
        t0 = clock()
        action, state = controller.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        t1 = clock()
        action = np.asarray(action, dtype=np.float32).reshape(shape)
        t2 = clock()
        obs, _, terminated, truncated, _ = env.step(action)
        t3 = clock()
        decide.append(t1 - t0)
        step.append(t3 - t2)
        episode_start = not_start
        if terminated or truncated:
            return decide, step


def stats_us(ns: list[int]) -> dict[str, float]:
    a = np.asarray(ns, dtype=float) * 1e-3
    return {"mean_us": float(a.mean()), "median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)),
            "max_us": float(a.max()), "n": int(a.size)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="passes over the paper presets (default 5)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated controller names")
    parser.add_argument("--out", type=Path, default=Path("results/bench_controllers.json"), help="JSON output path")
    parser.add_argument("--realism", default="ideal",
                        help="realism profile of the envs (default ideal; lab and harsh add the sensor delay and "
                             "the valve dead time the estimator of eppc-robust predicts through)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    if not names or args.repeats < 1:
        parser.error("give at least one controller and --repeats >= 1")


    suite = paper_suite()
    by_name = {e.name: e for e in suite}
    load_before = os.getloadavg()
    t_start = time.perf_counter()
    envs = {n: make_env(realism=args.realism) for n in names}
    ctrls = {n: make_controller(n, envs[n]) for n in names}
    for n in names:  # warm-up: untimed
        for w in WARM_UP_SCENARIOS:
            play(envs[n], ctrls[n], by_name[w].scenario, by_name[w].seed)
    control_period_s = float(envs[names[0]].unwrapped.control_period_s)
    print(f"controller decision-time benchmark: {len(suite)} paper presets x {args.repeats} passes, realism "
          f"{args.realism}, "
          f"{os.cpu_count()} cores, load average {load_before[0]:.2f} (shared machine), control period "
          f"{control_period_s * 1e6:.0f} us")

    decide: dict[str, list[int]] = {n: [] for n in names}
    step: dict[str, list[int]] = {n: [] for n in names}
    per_pass: dict[str, list[float]] = {n: [] for n in names}
    for r in range(args.repeats):
        for n in names:
            d_pass: list[int] = []
            for e in suite:
                d, s = play(envs[n], ctrls[n], e.scenario, e.seed)
                d_pass += d
                step[n] += s
            decide[n] += d_pass
            per_pass[n].append(float(np.mean(d_pass)) * 1e-3)
        print(f"  pass {r + 1}/{args.repeats}: mean decision [us] "
              + ", ".join(f"{n} {per_pass[n][-1]:.1f}" for n in names))
    for env in envs.values():
        env.close()
    load_after = os.getloadavg()
    all_steps = [t for n in names for t in step[n]]
    step_all = stats_us(all_steps)

    rows = []
    for n in names:
        d, s = stats_us(decide[n]), stats_us(step[n])
        rows.append({"controller": n, "decision": d, "env_step": s, "ratio_to_env_step": d["mean_us"] / s["mean_us"],
                     "mean_decision_per_pass_us": per_pass[n],
                     "under_target": d["mean_us"] * 1e-6 < TARGET_DECISION_S})
    print()
    print(f"| {'controller':<13} | {'decisions':>9} | {'mean [us]':>9} | {'median':>8} | {'p99':>8} | {'max':>9} | "
          f"{'env.step mean [us]':>18} | {'decision / step':>15} | {'< 50 us':>7} |")
    print(f"|{'-' * 15}|{'-' * 11}|{'-' * 11}|{'-' * 10}|{'-' * 10}|{'-' * 11}|{'-' * 20}|{'-' * 17}|{'-' * 9}|")
    for row in rows:
        d, s = row["decision"], row["env_step"]
        flag = "yes" if row["under_target"] else "NO"
        print(f"| {row['controller']:<13} | {d['n']:>9,} | {d['mean_us']:>9.1f} | {d['median_us']:>8.1f} | "
              f"{d['p99_us']:>8.1f} | {d['max_us']:>9.0f} | {s['mean_us']:>18.1f} | "
              f"{row['ratio_to_env_step']:>14.2f}x | {flag:>7} |")
    print()
    target_row = next((row for row in rows if row["controller"] == TARGET_CONTROLLER), None)
    if target_row is not None:
        m = target_row["decision"]["mean_us"]
        print(f"Target: {TARGET_CONTROLLER} under {TARGET_DECISION_S * 1e6:.0f} us per decision (a 10 kHz valve loop): "
              f"{m:.1f} us mean, {'met' if target_row['under_target'] else 'NOT met'} "
              f"({m / (control_period_s * 1e6):.0%} of the {control_period_s * 1e6:.0f} us control period).")
    print(f"env.step over all episodes: {step_all['mean_us']:.1f} us mean, {step_all['median_us']:.1f} us median.")
    print(f"Load average {load_before[0]:.2f} before, {load_after[0]:.2f} after on {os.cpu_count()} cores: the machine "
          "is shared, so the figures are noisy upper bounds (the ratios to env.step, measured in the same "
          "episodes, are the steadier numbers).")

    result = {
        "controllers": rows,
        "env_step_all": step_all,
        "target": {"controller": TARGET_CONTROLLER, "mean_decision_s_below": TARGET_DECISION_S,
                   "met": None if target_row is None else target_row["under_target"],
                   "meaning": "EPPC under 50 us per decision (a 10 kHz valve loop)"},
        "scenarios": [e.name for e in suite],
        "realism": args.realism,
        "repeats": args.repeats,
        "warm_up": list(WARM_UP_SCENARIOS),
        "control_period_s": control_period_s,
        "wall_time_s": time.perf_counter() - t_start,
        "machine": machine_info(load_before, load_after),
        "summary_median_of_pass_means_us": {n: statistics.median(per_pass[n]) for n in names},
    }
    with atomic_write(args.out) as fh:
        fh.write(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
