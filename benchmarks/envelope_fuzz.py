"""Fuzz the validated envelope: seeded scenarios inside it (bounds included) and outside it.

    python benchmarks/envelope_fuzz.py [--inside 2000] [--outside 3000] [--seed0 0] [--out results/envelope_fuzz.json]

Inside: ``tests/envelope_fuzz.case(seed)`` for ``seed0 .. seed0 + inside - 1`` (scenario, valve signal, control
period 10 us to 10 ms), one episode each with the kernel's guard on, checked independently
(``run_checked``: finiteness, positive gas masses and temperatures, mass conservation, the energy balance from
``info``). Counted: guard trips (``PhysicsGuardError``), failed checks, and the energy residual against the
energy in play (``E_imp + |F_ext| L``), the gas's internal energy and the guard's tolerance, and what the
kernel's accuracy-driven refinement did (steps integrated again, sub-steps it cost).
Outside: ``draw_outside`` (one field just or far outside its range): every one must be refused at the
boundary, naming its field. Figures go to ``docs/envelope.md``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))  # the draws and the episode check

from envelope_fuzz import case, draw_outside, run_checked  # noqa: E402

from impact_gym.config import EnvConfig  # noqa: E402
from impact_gym.guard_errors import PhysicsGuardError  # noqa: E402


def inside(seeds: range) -> dict:
    trips, failed, rows = [], [], []
    for seed in seeds:
        scenario, signal, dt, max_time = case(seed)
        try:
            ep = run_checked(scenario, signal, dt, max_time, seed)
        except PhysicsGuardError as err:
            trips.append({"seed": seed, "error": str(err)[:300]})
            continue
        except AssertionError as err:
            failed.append({"seed": seed, "error": str(err)[:300]})
            continue
        rows.append((seed, ep.worst_in_play, ep.worst_gas, ep.worst_tolerance, ep.steps, ep.max_substeps,
                     ep.refined_steps, ep.unrefined_substeps, ep.integrated_substeps))
    arr = np.array([r[1:] for r in rows])
    worst = max(rows, key=lambda r: r[3])
    return {
        "episodes": len(seeds), "guard_trips": trips, "failed_checks": failed,
        "steps": int(arr[:, 3].sum()), "max_substeps": int(arr[:, 4].max()),
        "residual_in_play": {"median": float(np.median(arr[:, 0])), "p99": float(np.quantile(arr[:, 0], 0.99)),
                             "max": float(arr[:, 0].max()), "above_1e-4": int((arr[:, 0] > 1e-4).sum())},
        "residual_gas": {"max": float(arr[:, 1].max())},
        "residual_over_tolerance": {"max": float(arr[:, 2].max()), "seed": worst[0], "scenario": case(worst[0])[0]},
        "above_1e-4_seeds": [r[0] for r in rows if r[1] > 1e-4],
        # The accuracy-driven refinement (kernel.step_one): steps integrated again, and what it cost in sub-steps
        # (discarded integrations included) against the count the steps started with.
        "refinement": {"refined_steps": int(arr[:, 5].sum()), "episodes_refined": int((arr[:, 5] > 0).sum()),
                       "substep_cost_ratio": float(arr[:, 7].sum() / arr[:, 6].sum()),
                       "worst_episode_cost_ratio": float((arr[:, 7] / arr[:, 6]).max())},
    }


def outside(n: int, seed: int) -> dict:
    config = EnvConfig.build()
    rng = np.random.default_rng(seed)
    accepted, wrong_field = [], []
    for _ in range(n):
        scenario, field = draw_outside(rng)
        try:
            config.check_scenario(scenario)
        except ValueError as err:
            if not re.match(rf"scenario\.{field} must be in \[", str(err)):
                wrong_field.append({"scenario": scenario, "field": field, "error": str(err)})
            continue
        accepted.append(scenario)
    return {"draws": n, "accepted": accepted, "refused_naming_another_field": wrong_field}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inside", type=int, default=2000)
    ap.add_argument("--outside", type=int, default=3000)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "envelope_fuzz.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    report = {"command": " ".join(sys.argv), "inside": inside(range(args.seed0, args.seed0 + args.inside)),
              "outside": outside(args.outside, args.seed0)}
    report["seconds"] = round(time.perf_counter() - t0, 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    ins, outs = report["inside"], report["outside"]
    print(f"inside: {ins['episodes']} episodes, {ins['steps']} steps, {len(ins['guard_trips'])} guard trips, "
          f"{len(ins['failed_checks'])} failed checks; energy residual / energy in play: median "
          f"{ins['residual_in_play']['median']:.2g}, p99 {ins['residual_in_play']['p99']:.2g}, max "
          f"{ins['residual_in_play']['max']:.2g} ({ins['residual_in_play']['above_1e-4']} above 1e-4); / gas energy: "
          f"max {ins['residual_gas']['max']:.2g}; / guard tolerance: max {ins['residual_over_tolerance']['max']:.2g}")
    ref = ins["refinement"]
    print(f"refinement: {ref['refined_steps']} steps of {ref['episodes_refined']} episodes integrated again; sub-steps "
          f"integrated / unrefined: {ref['substep_cost_ratio']:.4f} overall, {ref['worst_episode_cost_ratio']:.2f} in "
          "the worst episode")
    print(f"outside: {outs['draws']} draws, {len(outs['accepted'])} accepted, "
          f"{len(outs['refused_naming_another_field'])} refused naming another field; {report['seconds']} s")


if __name__ == "__main__":
    main()
