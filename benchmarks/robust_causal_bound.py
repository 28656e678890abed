"""What the stuck-valve hedge costs a controller that has everything but the fault time (issue 11's harsh goal).

    python benchmarks/robust_causal_bound.py [--track harsh] [--episodes 100] [--hedges greedy,causal,robust]
                                             [--out FILE.json]

``harsh`` draws a stuck valve in 4 % of its episodes at an unknown time in 0-20 ms. The realism-aware reference
(``oracle-realism``) knows that time and leaves its rule for a constant opening just before it. A controller that
cannot know it must never *hold* an opening at which a valve stuck from now on lets the object reach the stop
(``baselines/failsafe.py``). ``CausalHedge`` is the reference with exactly that constraint and without the fault
time: true state and parameters (mass, other forces, object II, leak), its own valve model, the reference's rule
(its horizon chosen by rollouts of the whole episode), but

- its rollouts see the episode's valve *without* its stuck fault (no t_f; a weakened valve is kept);
- its command is at most the stuck-safe opening (``failsafe.refresh_bound`` on the true state and row, limit the
  stop's face, arrival speed 0) at every decision until the profile's stuck window ends;
- its rule aims at the stop's face less a shrink ``s`` (a flatter, higher force under the bound: the "plan
  instead of clip" hedge), ``s`` chosen per episode from ``SHRINKS_M`` by rollouts (lowest peak, no bottom-out).

Its mean track ratio (peak over ``oracle-realism``'s on the same scenario and draw) with no bottom-out where the
reference has none is what the hedge costs a near-optimal controller that cannot foresee the fault: a lower
bound, within this rule family, on what ``eppc-robust`` can reach under the same guarantee. The hedges
(``--hedges``): ``greedy`` (``s = 0`` only: the greedy clip on the reference), ``causal`` (``s`` chosen on the valve
that does not stick) and ``robust`` (``s`` only while the valve may stick, chosen for the lowest expected peak
over no fault and a valve stuck at four times in the window, weighted by the profile's stuck probability).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from impact_gym.baselines.episode import make_env, run_episode  # noqa: E402
from impact_gym.baselines.eppc_robust import stuck_window_s  # noqa: E402
from impact_gym.baselines.failsafe import UNKNOWN, refresh_bound  # noqa: E402
from impact_gym.baselines.oracle_realism import RealismOracle, _Shadow  # noqa: E402
from impact_gym.baselines.tracks import get_track  # noqa: E402
from impact_gym.physics.forces import stop_face  # noqa: E402
from impact_gym.physics.params import P_END, S_TIME  # noqa: E402
from impact_gym.realism import RealismParams  # noqa: E402
from impact_gym.valve import FAULT_NONE, FAULT_STUCK  # noqa: E402

#: Shrinks of the rule's stroke end [m] tried per episode (0: the greedy clip).
SHRINKS_M: tuple[float, ...] = (0.0, 0.002, 0.005, 0.01, 0.02, 0.035)
BOUND_TOL = 1.0 / 256.0  # the stuck-safe opening's resolution [A_max]


class CausalHedge(RealismOracle):
    """The reference's rule under the stuck-safe bound, without the fault time (module docstring)."""

    name = "oracle-realism/causal-hedge"
    shrinks_m: tuple[float, ...] = SHRINKS_M
    window_shrink = False  # True: the shrink only while the valve may stick
    stuck_times_s: tuple[float, ...] = ()  # the choice's rollouts also stick the valve at these times
    p_stuck = 0.0  # with this weight (the profile's documented stuck probability)

    def __init__(self, *args, window_s: float = 0.02, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.window_s = float(window_s)
        self.shrink_m = 0.0
        self._last_bound = UNKNOWN

    def _rule(self, sim, i, state, prm, horizon):
        aimed = prm.copy()
        if not self.window_shrink or state[S_TIME] < self.window_s:
            aimed[P_END] += self.shrink_m  # the rule's target (Eq. 29's d) s before the face; the stop is not moved
        area, phase, saturated = super()._rule(sim, i, state, aimed, horizon)
        if state[S_TIME] < self.window_s:
            a_max = self.valve_area_max_m2
            # Bracketed from the last bound found (any start gives the same bound, this one is the cheapest).
            bound, _ = refresh_bound(state, prm, stop_face(prm), 0.0, a_max, BOUND_TOL * a_max, self._last_bound)
            self._last_bound = bound
            if bound >= 0.0:
                area = min(area, bound)
        return area, phase, saturated

    def _episode_plan(self, sim, memory) -> None:
        memory["horizon"], memory["plan"], memory["plan_score"] = 1, None, None
        if self._shadow is None:
            self._shadow = _Shadow(sim)
        shadow = self._shadow
        shadow.begin_episode(sim, self.env_index)
        valve = shadow.batch.realism.valve
        if int(valve.fault_kind[0]) == FAULT_STUCK:  # t_f unknown: plan on the valve that does not stick
            valve.fault_kind[0] = FAULT_NONE
            valve.fault_time[0] = np.inf
        start = shadow.save()
        best = None
        for s in self.shrinks_m:
            self.shrink_m = s
            if best is None:
                horizon, score = self._best_horizon(shadow, start)
            else:
                score = self._rollout(shadow, start, horizon)
            if self.stuck_times_s:  # expected peak over no fault and a valve stuck at each time
                stuck = [self._rollout(shadow, start, horizon, t) for t in self.stuck_times_s]
                score = (any(b for b, _ in stuck) or score[0],
                         (1.0 - self.p_stuck) * score[1] + self.p_stuck * float(np.mean([f for _, f in stuck])))
            if best is None or score < best[0]:
                best = (score, s)
        memory["horizon"], memory["plan_score"] = horizon, best[0]
        memory["shrink_m"] = self.shrink_m = best[1]

    def _rollout(self, shadow, start, horizon, stuck_at_s=None):
        """(bottomed out, peak [N]) of the rule played on the shadow from ``start``, its valve sticking at
        ``stuck_at_s`` [s] (None: never)."""
        shadow.restore(start)
        if stuck_at_s is not None:
            valve = shadow.batch.realism.valve
            valve.fault_kind[0], valve.fault_time[0] = FAULT_STUCK, stuck_at_s
        while not self._rule_step(shadow, horizon):
            pass
        return shadow.score()

    def decide(self, measurement, memory):
        if "plan" in memory:
            self.shrink_m = memory["shrink_m"]
        return super().decide(measurement, memory)


class GreedyHedge(CausalHedge):
    """``CausalHedge`` with ``s = 0`` only: the reference's rule clipped to the stuck-safe opening."""

    name = "oracle-realism/greedy-hedge"
    shrinks_m = (0.0,)


class RobustHedge(CausalHedge):
    """``CausalHedge`` with the shrink only while the valve may stick, chosen for the lowest *expected* peak: no
    fault with the profile's probability ``1 - p``, else a valve stuck at 2.5, 7.5, 12.5 or 17.5 ms (the window's
    quarters; the track draws t_f uniformly in it), a bottom-out in any of them excluding the shrink. A causal
    choice (it uses the profile's documented stuck probability and window, not the episode's fault)."""

    name = "oracle-realism/robust-hedge"
    shrinks_m = (0.0, 0.002, 0.005, 0.01, 0.02)
    window_shrink = True

    def __init__(self, *args, p_stuck: float = 0.04, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.p_stuck = float(p_stuck)
        self.stuck_times_s = tuple(self.window_s * q for q in (0.125, 0.375, 0.625, 0.875))


HEDGES = {"greedy": GreedyHedge, "causal": CausalHedge, "robust": RobustHedge}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="harsh")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--hedges", default="greedy,causal", help=f"comma-separated, of {','.join(HEDGES)}")
    parser.add_argument("--out", type=Path, default=Path("results/robust_causal_bound.json"))
    args = parser.parse_args(argv)
    track = get_track(args.track)
    env = make_env(realism=track.realism)
    window = stuck_window_s(track.realism)
    ref = RealismOracle.from_env(env)
    p_stuck = RealismParams.from_any(track.realism).p_valve_stuck
    ctrls = {}
    for h in args.hedges.split(","):
        extra = {"p_stuck": p_stuck} if h == "robust" else {}
        c = HEDGES[h].from_env(env, window_s=window, **extra)
        ctrls[c.name] = c
    rows: dict[str, list[dict]] = {n: [] for n in ctrls}
    for e in track.suite(args.episodes):
        r = run_episode(env, ref, e.scenario, seed=e.seed).record
        for n, c in ctrls.items():
            res = run_episode(env, c, e.scenario, seed=e.seed)
            rows[n].append({"scenario": e.name, "track_ratio": res.record["peak_force"] / r["peak_force"],
                            "bottomed_out": res.record["bottomed_out"], "reference_bottomed_out": r["bottomed_out"],
                            "shrink_m": c.shrink_m})
    env.close()
    print(f"{args.track}, {args.episodes} episodes, stuck window {window * 1e3:.0f} ms")
    print("| controller | track ratio mean | max | bottom-outs (reference not) |")
    print("|---|---|---|---|")
    for n, rs in rows.items():
        t = np.array([x["track_ratio"] for x in rs])
        bo = sum(x["bottomed_out"] for x in rs)
        bo_not = sum(x["bottomed_out"] and not x["reference_bottomed_out"] for x in rs)
        print(f"| {n} | {t.mean():.4f} | {t.max():.3f} | {bo} ({bo_not}) |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
