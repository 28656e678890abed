"""Throughput of ImpactGym/PneumaticAbsorber-v1 against Gymnasium's CartPole-v1, measured in the same run.

    python benchmarks/bench_env.py [--seconds 3] [--repeats 3] [--num-envs 1024] [--out results/bench_env.json]

Four measurements, each repeated ``--repeats`` times, interleaved (ours, CartPole, ours, CartPole, ...) so that
both see the same machine load, and summarised by the median:

- single env through ``gym.make`` (with its default wrappers), steps/s including resets;
- native vector env of ``--num-envs`` through ``gym.make_vec(..., vectorization_mode="vector_entry_point")``,
  env-steps/s (steps/s times num_envs), NEXT_STEP autoresets included.

Actions are "random-ish constant": drawn once from a seeded RNG (a valve opening per env, a push direction per
env for CartPole) and held, so the policy costs nothing and the scenario mix is realistic (default
randomization, wide-open valves that bottom out included). Targets: single >= 0.25x CartPole, vector of 1024
>= 300 000 env-steps/s.

Speed is only half of it: the same compiled kernel passes the accuracy tests of ``tests/test_physics.py``
(peak force within 0.5 % of ``solve_ivp`` at rtol 1e-9, measured 1e-6 to 4e-6 on the paper's scenarios); the
script re-checks the closed-valve nominal case against the analytic adiabatic solution and reports it.

The machine is shared (2 cores, other engineers' jobs): the JSON records the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from machine import machine_info  # benchmarks/machine.py, beside this script

import impact_gym  # registers the env

TARGET_SINGLE_RATIO = 0.25
TARGET_VECTOR_STEPS_S = 300_000


def time_single(env_id: str, seconds: float, seed: int, continuous: bool) -> float:
    """Steps/s of one ``gym.make`` env over ``seconds``, resets included."""
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)

    def draw():
        if continuous:
            return np.array([rng.uniform(-1.0, 1.0)], dtype=np.float32)
        return int(rng.integers(2))

    env.reset(seed=seed)
    action = draw()
    steps = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(200):  # check the clock every 200 steps
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
                action = draw()
        steps += 200
        now = time.perf_counter()
        if now >= deadline:
            break
    env.close()
    return steps / (now - t0)


def time_vector(env_id: str, num_envs: int, seconds: float, seed: int, continuous: bool) -> float:
    """Env-steps/s of a native vector env (``vector_entry_point``) over ``seconds``."""
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(seed)
    if continuous:
        actions = rng.uniform(-1.0, 1.0, size=(num_envs, 1)).astype(np.float32)
    else:
        actions = rng.integers(2, size=num_envs)
    envs.reset(seed=seed)
    steps = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(10):
            envs.step(actions)
        steps += 10
        now = time.perf_counter()
        if now >= deadline:
            break
    envs.close()
    return steps * num_envs / (now - t0)


def closed_valve_accuracy() -> dict[str, float]:
    """Closed valve, 5 kg at 5 m/s: the env's peak force vs the analytic adiabatic stop (Eqs. 20-21)."""
    from scipy.optimize import brentq

    ab = impact_gym.AbsorberParams()
    a = math.pi * ab.piston_diameter_m**2 / 4.0
    k, p0, v10, v20 = ab.kappa, ab.pressure0_pa, ab.top_volume0_m3, ab.bottom_volume0_m3

    def e_gas(u: float) -> float:
        v1, v2 = v10 + a * u, v20 - a * u
        return (p0 * (v10 / v1) ** k * v1 + p0 * (v20 / v2) ** k * v2) / (k - 1.0)

    u_s = brentq(lambda u: e_gas(u) - e_gas(0.0) - 62.5, 0.0, 0.09, xtol=1e-15)
    analytic = a * (p0 * (v20 / (v20 - a * u_s)) ** k - p0 * (v10 / (v10 + a * u_s)) ** k)
    env = gym.make(impact_gym.ENV_ID)
    env.reset(seed=0, options={"scenario": "single-nominal"})
    while True:
        _, _, terminated, truncated, info = env.step(np.array([-1.0], dtype=np.float32))
        if terminated or truncated:
            break
    return {"peak_force_env_n": info["peak_force"], "peak_force_analytic_n": analytic,
            "relative_error": info["peak_force"] / analytic - 1.0}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of each measurement [s]")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of each measurement (median reported)")
    parser.add_argument("--num-envs", type=int, default=1024, help="width of the vector envs")
    parser.add_argument("--out", type=Path, default=Path("results/bench_env.json"), help="JSON output path")
    args = parser.parse_args(argv)

    import numba

    load_before = os.getloadavg()
    # Warm up: JIT compilation / numba cache load, first-call costs.
    time_single(impact_gym.ENV_ID, 0.3, 0, True)
    time_vector(impact_gym.ENV_ID, args.num_envs, 0.5, 0, True)
    time_single("CartPole-v1", 0.2, 0, False)
    time_vector("CartPole-v1", args.num_envs, 0.2, 0, False)
    print(f"impact-gym benchmark: {args.repeats} x {args.seconds:g} s per measurement, {os.cpu_count()} cores, "
          f"numba threads {numba.get_num_threads()} ({numba.threading_layer()} layer), "
          f"load average {load_before[0]:.2f} (shared machine)")

    threads = numba.get_num_threads()
    runs: dict[str, list[float]] = {"ours_single": [], "cartpole_single": [], "ours_vector": [], "cartpole_vector": [],
                                    "ours_vector_1thread": []}
    for r in range(args.repeats):
        runs["ours_single"].append(time_single(impact_gym.ENV_ID, args.seconds, r, True))
        runs["cartpole_single"].append(time_single("CartPole-v1", args.seconds, r, False))
        runs["ours_vector"].append(time_vector(impact_gym.ENV_ID, args.num_envs, args.seconds, r, True))
        runs["cartpole_vector"].append(time_vector("CartPole-v1", args.num_envs, args.seconds, r, False))
        # The parallel kernel on one numba thread: what the vector env gives when the other core is busy
        # (with the OpenMP layer, threads spin-wait for a descheduled peer on an oversubscribed machine).
        numba.set_num_threads(1)
        runs["ours_vector_1thread"].append(time_vector(impact_gym.ENV_ID, args.num_envs, args.seconds, r, True))
        numba.set_num_threads(threads)
        print(f"  repeat {r + 1}/{args.repeats}: " + ", ".join(f"{k} {v[-1]:,.0f}" for k, v in runs.items()))
    med = {k: statistics.median(v) for k, v in runs.items()}
    load_after = os.getloadavg()
    accuracy = closed_valve_accuracy()

    single_ratio = med["ours_single"] / med["cartpole_single"]
    vector_ratio = med["ours_vector"] / med["cartpole_vector"]
    rows = [
        ("single env (gym.make), steps/s", med["ours_single"], med["cartpole_single"], single_ratio,
         f">= {TARGET_SINGLE_RATIO:g}x CartPole", single_ratio >= TARGET_SINGLE_RATIO),
        (f"vector env ({args.num_envs}), env-steps/s", med["ours_vector"], med["cartpole_vector"], vector_ratio,
         f">= {TARGET_VECTOR_STEPS_S:,} env-steps/s", med["ours_vector"] >= TARGET_VECTOR_STEPS_S),
        ("  same, 1 numba thread (informative)", med["ours_vector_1thread"], med["cartpole_vector"],
         med["ours_vector_1thread"] / med["cartpole_vector"], "-", None),
    ]
    print()
    print(f"| {'measurement':<36} | {'impact-gym':>12} | {'CartPole-v1':>12} | {'ratio':>7} | {'target':<26} | met |")
    print(f"|{'-' * 38}|{'-' * 14}|{'-' * 14}|{'-' * 9}|{'-' * 28}|-----|")
    for name, ours, cart, ratio, target, ok in rows:
        met = ("yes" if ok else "NO") if target != "-" else "-"
        print(f"| {name:<36} | {ours:>12,.0f} | {cart:>12,.0f} | {ratio:>6.3f}x | {target:<26} | {met:<3} |")
    print()
    print(f"Accuracy of the same kernel: closed-valve nominal peak force {accuracy['peak_force_env_n']:.2f} N vs "
          f"analytic {accuracy['peak_force_analytic_n']:.2f} N ({accuracy['relative_error']:+.1e}); "
          "tests/test_physics.py holds it to 0.5 % of solve_ivp (rtol 1e-9) on open, varying-valve and "
          "double-impact scenarios.")
    print(f"Load average {load_before[0]:.2f} before, {load_after[0]:.2f} after: the cores are shared, "
          "so the figures are noisy (CartPole is measured alongside to keep the ratios fair).")

    result = {
        "env_id": impact_gym.ENV_ID,
        "seconds_per_measurement": args.seconds,
        "repeats": args.repeats,
        "num_envs": args.num_envs,
        "runs": runs,
        "median": med,
        "single_ratio_vs_cartpole": single_ratio,
        "vector_ratio_vs_cartpole": vector_ratio,
        "targets": {"single_ratio_vs_cartpole": TARGET_SINGLE_RATIO, "vector_env_steps_s": TARGET_VECTOR_STEPS_S},
        "targets_met": {"single": rows[0][5], "vector": rows[1][5]},
        "accuracy_closed_valve": accuracy,
        "machine": machine_info(load_before, load_after, numba_threads=threads,
                                numba_threading_layer=numba.threading_layer()),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
