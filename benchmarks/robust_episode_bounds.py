"""What bounds one track episode: the realism-aware reference's rule at fixed horizons and EPPC's family on ideal
sensors, beside the robust controllers on the track.

    python benchmarks/robust_episode_bounds.py --track lab --scenario random-s1200096

Issue 11's ``lab`` goal asks for a max track ratio <= 1.20; its worst episode is a double impact. This plays that
scenario (with the track's seed, so the same realism draw) with

- the reference (``oracle-realism``) and its rule with the horizon fixed at each of ``HORIZONS_STEPS`` instead of
  chosen by rollouts (those see object II; a fixed horizon does not): true state, mass and other forces known,
  object II seen from its arrival only; counting a bounced-off object II (the reference, which knows it will
  hit again) or only while it touches object I (``count_separated=False``: causal in object II);
- EPPC's family and ``oracle-reactive`` (the oracle counting object II only while it touches object I) on ideal
  sensors and an ideal valve, against the ideal oracle: what the control law costs with perfect measurements;
- the robust controllers on the track's realism, against the reference.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from impact_gym.baselines.controllers import make_controller  # noqa: E402
from impact_gym.baselines.episode import make_env, run_episode  # noqa: E402
from impact_gym.baselines.oracle_realism import HORIZONS_STEPS, RealismOracle  # noqa: E402
from impact_gym.baselines.oracle_reference import oracle_peak_force  # noqa: E402
from impact_gym.baselines.tracks import get_track  # noqa: E402

IDEAL = ("eppc", "eppc-optimal", "eppc-optimal-profile", "eppc-contact", "oracle-reactive")
ROBUST = ("eppc-robust", "hpc-robust", "eppc")


class FixedHorizon(RealismOracle):
    """The reference's rule with its prediction horizon fixed (no rollouts of the whole episode)."""

    horizon_steps = 1

    def _best_horizon(self, shadow, start):
        shadow.restore(start)
        while not self._rule_step(shadow, self.horizon_steps):
            pass
        return self.horizon_steps, shadow.score()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="lab")
    parser.add_argument("--scenario", default="random-s1200096", help="a scenario name of the track's suite")
    args = parser.parse_args(argv)
    track = get_track(args.track)
    entries = {e.name: e for e in track.suite()}
    if args.scenario not in entries:
        raise SystemExit(f"--scenario must be one of the {args.track} track's scenarios, got {args.scenario!r}")
    e = entries[args.scenario]
    print(e.scenario)
    env = make_env(realism=track.realism)
    ref = run_episode(env, make_controller("oracle-realism", env), e.scenario, seed=e.seed).record["peak_force"]
    print(f"reference (oracle-realism): peak {ref:.0f} N")
    for separated in (True, False):
        for h in HORIZONS_STEPS:
            FixedHorizon.horizon_steps = h
            ctrl = FixedHorizon.from_env(env, count_separated=separated)
            peak = run_episode(env, ctrl, e.scenario, seed=e.seed).record["peak_force"]
            print(f"reference rule, horizon fixed at {h} steps, object II counted "
                  f"{'also while bounced off' if separated else 'only while touching'}: peak {peak:.0f} N, "
                  f"track ratio {peak / ref:.3f}")
    ideal_env = make_env()
    ideal_oracle = oracle_peak_force(e.scenario, env=ideal_env)
    for name in IDEAL:
        peak = run_episode(ideal_env, make_controller(name, ideal_env), e.scenario, seed=e.seed).record["peak_force"]
        print(f"ideal sensors and valve, {name}: peak {peak:.0f} N, ideal-oracle ratio {peak / ideal_oracle:.3f}")
    for name in ROBUST:
        peak = run_episode(env, make_controller(name, env), e.scenario, seed=e.seed).record["peak_force"]
        print(f"{args.track}, {name}: track ratio {peak / ref:.3f}")
    env.close()
    ideal_env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
