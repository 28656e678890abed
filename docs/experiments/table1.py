"""The paper's Table 1, measured: each of its five columns (plus sensor noise and sensor delay) as a sweep.

Graczykowski and Faraj (2023), Table 1, compare control methods for fluid-based dampers by whether they cope
with an unknown excitation (M, v0), an unknown disturbance force, unknown fluid leakage, an actuator time delay
and an actuator fault. Here each of those is a *row*: one imperfection at a time on an otherwise ideal
absorber (ideal sensors, ideal valve, no leak), swept over the values the row names, on ``--episodes`` random
single impacts (masses 3-8 kg at 3-6 m/s, the default randomization without disturbances and without object
II; seeds ``SEED`` = 1 400 000 onwards, disjoint from the tracks and training). The *columns* are the
project's controllers: by default every non-privileged controller of the registry (new ones, such as
``eppc-robust``, are picked up), or ``--controllers``. A cell is the mean *track ratio* over the sweep and the
scenarios (peak force over the realism-aware reference ``oracle-realism`` on the same scenario and realism
draw, ``baselines.evaluate``; 1.0: as good as a controller that knows the true state, the valve and the leak),
with the bottom-outs in parentheses.

| row                        | sweep (each value on every scenario)                                            |
|----------------------------|----------------------------------------------------------------------------------|
| unknown excitation (M, v0) | none: ideal absorber, M and v0 unknown to the controller                        |
| unknown disturbance force  | spring, damper and constant force each at s F_ref, s = 0.2, 0.4 (+ friction 5 %) |
| unknown fluid leakage      | leak area 0.5, 1, 2 mm^2                                                         |
| actuator time delay        | valve dead time 1, 2 periods x valve lag 0.25, 0.5 ms                            |
| actuator fault             | stuck at t_f = 3, 10 ms; maximum opening cut to 50 % at t_f = 3, 10 ms           |
| sensor noise               | ``lab``'s noise (every channel) x 1, 2, 4                                        |
| sensor delay               | 1, 2, 3 control periods                                                          |

    python docs/experiments/table1.py                        # writes docs/table1.md (about 10-20 min, 2 cores)
    python docs/experiments/table1.py --fast --out /tmp/t1.md   # 2 scenarios, first sweep value of each row
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from impact_gym.baselines.benchmark_cli import registered_controllers
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.episode import make_env
from impact_gym.baselines.evaluate import evaluate
from impact_gym.baselines.suites import random_suite
from impact_gym.fileio import atomic_write
from impact_gym.realism import REALISM_PROFILES
from impact_gym.scenario import RandomizationSpec

SEED = 1_400_000
EPISODES = 12
OUT = Path(__file__).resolve().parent.parent / "table1.md"
#: Object I only, no disturbance: the base scenarios every row starts from.
BASE_SPEC = {"p_elastic": 0.0, "p_viscous": 0.0, "p_friction": 0.0, "p_external": 0.0, "p_second_impact": 0.0}


def rows() -> list[tuple[str, str, list[tuple[dict[str, Any], dict[str, Any]]]]]:
    """``(row, sweep, [(randomization overrides, realism dict), ...])`` in table order (module table)."""
    lab_noise = list(REALISM_PROFILES["lab"].noise_std)
    disturb = [({"p_elastic": 1.0, "stiffness_rel": (s, s), "p_viscous": 1.0, "damping_rel": (s, s),
                 "p_friction": 1.0, "friction_rel": (0.05, 0.05), "p_external": 1.0,
                 "external_force_rel": (s / 2, s / 2)}, {}) for s in (0.2, 0.4)]
    faults = [({}, {"p_valve_stuck": 1.0, "fault_time_s": tf}) for tf in (0.003, 0.010)]
    faults += [({}, {"p_valve_reduced": 1.0, "fault_time_s": tf, "fault_max_opening_frac": 0.5})
               for tf in (0.003, 0.010)]
    return [
        ("unknown excitation (M, v0)", "ideal absorber; M 3-8 kg, v0 3-6 m/s unknown", [({}, {})]),
        ("unknown disturbance force", "spring, damper at s F_ref, constant force s F_ref / 2, friction 5 %; "
         "s = 0.2, 0.4", disturb),
        ("unknown fluid leakage", "leak 0.5, 1, 2 mm^2", [({}, {"leak_area_m2": a * 1e-6}) for a in (0.5, 1.0, 2.0)]),
        ("actuator time delay", "valve dead time 1, 2 periods x lag 0.25, 0.5 ms",
         [({}, {"valve_dead_steps": k, "valve_tau_s": tau}) for k in (1, 2) for tau in (0.25e-3, 0.5e-3)]),
        ("actuator fault", "stuck at 3, 10 ms; max opening 50 % from 3, 10 ms", faults),
        ("sensor noise", "lab noise x 1, 2, 4", [({}, {"noise_std": lab_noise, "noise_scale": f}) for f in (1, 2, 4)]),
        ("sensor delay", "1, 2, 3 periods", [({}, {"sensor_delay_steps": k}) for k in (1, 2, 3)]),
    ]


def default_controllers() -> list[str]:
    """The non-privileged controllers of the registry (built once on a default env to ask them)."""
    env = make_env()
    try:
        return [c for c in registered_controllers() if not getattr(make_controller(c, env), "privileged", False)]
    finally:
        env.close()


def measure(controllers: list[str], episodes: int, fast: bool = False,
            progress: bool = False) -> list[dict[str, Any]]:
    """One dict per row: ``cells[controller] = (mean track ratio, bottom-outs, episodes)``."""
    out = []
    for row, sweep, cases in rows():
        cases = cases[:1] if fast else cases
        recs: list[dict[str, Any]] = []
        for spec, realism in cases:
            suite = random_suite(episodes, seed=SEED, spec=RandomizationSpec.from_any({**BASE_SPEC, **spec}))
            run = evaluate(controllers, suite, progress=progress, keep_traces=False,
                           env_kwargs={"realism": realism} if realism else None)
            recs += run.records
        cells = {}
        for c in controllers:
            mine = [r for r in recs if r["controller"] == c]
            ratios = np.array([r["track_peak_force_ratio"] for r in mine], dtype=float)
            cells[c] = (float(np.nanmean(ratios)) if np.isfinite(ratios).any() else math.nan,
                        sum(bool(r["bottomed_out"]) for r in mine), len(mine))
        out.append({"row": row, "sweep": sweep, "cells": cells})
    return out


def markdown(table: list[dict[str, Any]], controllers: list[str], command: str, wall_s: float,
             fast: bool = False) -> str:
    head = ["# Table 1, measured", "",
            f"Generated by `{command}` in {wall_s:.0f} s (`docs/experiments/table1.py`; do not edit by hand). "
            "Rows: the columns of Graczykowski and Faraj (2023), Table 1, plus sensor noise and delay, each alone "
            "on an otherwise ideal absorber, swept as the second column says. Cells: mean track ratio (peak force "
            "over the realism-aware reference `oracle-realism` on the same scenario and realism draw; 1.00 = as "
            "good as knowing the true state, valve and leak) over the sweep and the scenarios, bottom-outs in "
            f"parentheses; {table[0]['cells'][controllers[0]][2] if table else 0} episodes per cell in the first "
            "row." + (" Fast mode: only the first value of each sweep." if fast else ""), "",
            "| Table 1 column | sweep | " + " | ".join(controllers) + " |",
            "|---|---|" + "---:|" * len(controllers)]
    for r in table:
        cells = [f"{r['cells'][c][0]:.2f} ({r['cells'][c][1]})" for c in controllers]
        head.append(f"| {r['row']} | {r['sweep']} | " + " | ".join(cells) + " |")
    return "\n".join(head) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--controllers", default=None, help="comma-separated (default: every non-privileged one)")
    p.add_argument("--episodes", type=int, default=None, help=f"scenarios per sweep value (default {EPISODES})")
    p.add_argument("--fast", action="store_true", help="2 scenarios, the first sweep value of each row")
    p.add_argument("--out", default=str(OUT), help="markdown file to write (default docs/table1.md)")
    args = p.parse_args(argv)
    episodes = args.episodes or (2 if args.fast else EPISODES)
    if episodes < 1:
        p.error("--episodes must be >= 1")
    controllers = [c for c in args.controllers.split(",") if c] if args.controllers else default_controllers()
    t0 = time.perf_counter()
    table = measure(controllers, episodes, fast=args.fast)
    command = "python docs/experiments/table1.py" + (" --fast" if args.fast else "") + \
        (f" --episodes {args.episodes}" if args.episodes else "") + \
        (f" --controllers {args.controllers}" if args.controllers else "")
    md = markdown(table, controllers, command, time.perf_counter() - t0, fast=args.fast)
    with atomic_write(Path(args.out)) as fh:
        fh.write(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
