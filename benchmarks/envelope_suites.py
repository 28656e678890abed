"""Does the kernel's accuracy-driven refinement ever act on the benchmark suites? (It must not: their results
stay bit-identical.)

    python benchmarks/envelope_suites.py [--controllers eppc,passive,...] [--tracks ideal,lab,harsh]

Plays every controller (default: all of ``bit_identity.CONTROLLERS``) on the paper presets, the bouncing presets,
the held-out suite (100 draws, seed 5000), the demo's random suite (50 draws, seed 0) and
``docs/scenarios/bouncing_random.json`` on each track, and compares every env step's sub-step count with the count
it started with (``kernel.unrefined_substeps``): a step with more was refined. Also the largest energy residual
over the accuracy target (``P_EACC``). Figures go to ``docs/envelope.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
from bit_identity import CONTROLLERS, TRACKS

import impact_gym
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.episode import run_episode
from impact_gym.baselines.suites import SuiteEntry, file_suite, paper_suite, random_suite
from impact_gym.physics import kernel as K
from impact_gym.physics.params import P_EACC
from impact_gym.scenario import BOUNCING_PRESETS

REPO = Path(__file__).resolve().parent.parent


def suites() -> list[SuiteEntry]:
    entries = paper_suite() + random_suite(100, 5000) + random_suite(50, 0)
    entries += file_suite(REPO / "docs" / "scenarios" / "bouncing_random.json")
    return entries + [SuiteEntry(n, s, "bouncing", i) for i, (n, s) in enumerate(BOUNCING_PRESETS.items())]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--tracks", default=",".join(TRACKS))
    args = ap.parse_args()
    entries = suites()
    tally = {"steps": 0, "refined": 0, "worst_over_target": 0.0}
    t0 = time.perf_counter()
    for track in args.tracks.split(","):
        env = gym.make(impact_gym.ENV_ID, realism=track)
        sim = env.unwrapped.simulator
        kernel_step = sim._step

        def counted(state, prm, area, dt, out, kernel_step=kernel_step):
            unrefined = K.unrefined_substeps(state[0].copy(), prm[0], area[0], dt)
            failed = kernel_step(state, prm, area, dt, out)
            tally["steps"] += 1
            tally["refined"] += int(out[0, K.O_N_SUBSTEPS]) != unrefined
            tally["worst_over_target"] = max(tally["worst_over_target"],
                                             abs(out[0, K.O_ENERGY_RESIDUAL]) / prm[0, P_EACC])
            return failed

        sim._step = counted
        for name in args.controllers.split(","):
            controller = make_controller(name, env)
            for entry in entries:
                run_episode(env, controller, entry.scenario, seed=entry.seed)
        print(f"{track}: {tally} ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"{len(entries)} scenarios x {args.controllers} x {args.tracks}: {tally['steps']} env steps, "
          f"{tally['refined']} refined; largest residual / target {tally['worst_over_target']:.3g}")


if __name__ == "__main__":
    main()
