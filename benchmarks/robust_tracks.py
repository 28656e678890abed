"""Issue 11's goals on the held-out tracks: every controller's track ratio, bottom-outs and decision time.

    python benchmarks/robust_tracks.py [--tracks ideal,lab,harsh] [--controllers eppc,hpc-analog,eppc-robust,...]
                                       [--episodes 100] [--out FILE.json]

For each track (``impact_gym.baselines.tracks``: realism profile and its 100 held-out scenarios with their seeds)
the realism-aware reference (``oracle-realism``: the oracle through the episode's own valve and leak) plays every
scenario once, then every controller does, in the harness's single-env loop (``run_episode``; the controllers
take turns episode by episode, so their decision times come from the same stretch of the machine's load). Per
controller: the mean and max **track ratio** (peak force over the reference's on the same scenario and realism
draw), the mean and max ratio to the ideal oracle (``peak_force_ratio``), bottom-outs, bottom-outs in episodes where the
reference does not bottom out, and the mean decision time (the harness's per-episode mean, averaged; the
machine is shared, ``bench_controllers.py`` times decisions beside ``env.step``). Then the goals of issue 11:
``ideal``: eppc-robust's mean within 0.5 % of EPPC's; ``lab``: mean <= 1.05, max <= 1.20, no bottom-out;
``harsh``: mean <= 1.20 and no bottom-out where the reference does not. ``eppc-robust/no-bound`` is
``eppc-robust`` without its fail-safe opening bound, listed only on tracks where the bound is on (``harsh``);
``eppc-robust/hold`` and ``eppc-robust/shrink5mm`` its planned forms of the bound (on request, ``--controllers``).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from impact_gym.baselines.controllers import make_controller  # noqa: E402
from impact_gym.baselines.episode import make_env, run_episode  # noqa: E402
from impact_gym.baselines.eppc_robust import stuck_window_s  # noqa: E402
from impact_gym.baselines.oracle_reference import oracle_peak_force  # noqa: E402
from impact_gym.baselines.tracks import get_track  # noqa: E402

REFERENCE = "oracle-realism"
CONTROLLERS = ("eppc", "hpc-analog", "eppc-robust", "hpc-robust", "eppc-robust/no-bound")
#: Ablations by label: (registry name, parameters). ``eppc-robust/no-bound``: without its fail-safe opening bound
#: (``baselines/failsafe.py``), run on the tracks where the bound is on (the profile draws stuck valves).
#: ``eppc-robust/hold``: the bound with ``failsafe_plan`` (once it binds, EPPC plans for the force reached).
VARIANTS = {"eppc-robust/no-bound": ("eppc-robust", {"failsafe_until_s": 0.0}),
            "eppc-robust/hold": ("eppc-robust", {"failsafe_plan": True}),
            "eppc-robust/shrink5mm": ("eppc-robust", {"failsafe_shrink_m": 0.005}),
            "eppc-robust/shrink10mm": ("eppc-robust", {"failsafe_shrink_m": 0.010})}


def build(label: str, env):
    """The controller of a label: a registry name, or a ``VARIANTS`` ablation."""
    name, kwargs = VARIANTS.get(label, (label, {}))
    return make_controller(name, env, **kwargs)


def run_track(track_name: str, names: list[str], episodes: int) -> dict:
    """Records of the reference and every controller on the track's first ``episodes`` scenarios."""
    track = get_track(track_name)
    suite = track.suite(episodes)
    env = make_env(realism=track.realism)
    reference = make_controller(REFERENCE, env)
    ref = [run_episode(env, reference, e.scenario, seed=e.seed).record for e in suite]
    # The bound is off on a track without stuck valves: the (eppc-robust) ablations are then the controller itself.
    stuck = stuck_window_s(track.realism) > 0.0
    ctrls = {name: build(name, env) for name in names if name not in VARIANTS or stuck}
    rows: dict[str, list[dict]] = {name: [] for name in ctrls}
    for e, r in zip(suite, ref, strict=True):  # the controllers interleaved per episode: they share the load
        ideal_peak = oracle_peak_force(e.scenario, env=env)
        for name, ctrl in ctrls.items():
            rec = run_episode(env, ctrl, e.scenario, seed=e.seed, oracle_peak_force=ideal_peak).record
            rows[name].append({"scenario": e.name, "track_ratio": rec["peak_force"] / r["peak_force"],
                               "ideal_ratio": rec["peak_force_ratio"], "bottomed_out": rec["bottomed_out"],
                               "reference_bottomed_out": r["bottomed_out"],
                               "decision_time_s": rec["decision_time_s"]})
    env.close()
    return {"track": track_name, "episodes": episodes, "rows": rows}


def summary(rows: list[dict]) -> dict:
    t = np.array([r["track_ratio"] for r in rows])
    i = np.array([r["ideal_ratio"] for r in rows])
    return {"track_mean": float(t.mean()), "track_max": float(t.max()), "ideal_mean": float(i.mean()),
            "ideal_max": float(i.max()), "bottom_outs": int(sum(r["bottomed_out"] for r in rows)),
            "bottom_outs_reference_not": int(sum(r["bottomed_out"] and not r["reference_bottomed_out"]
                                                 for r in rows)),
            "decision_us": float(np.mean([r["decision_time_s"] for r in rows]) * 1e6)}


def goals(track: str, s: dict[str, dict]) -> list[str]:
    out = []
    rob = s.get("eppc-robust")
    if rob is None:
        return out
    if track == "ideal" and "eppc" in s:
        rel = rob["track_mean"] / s["eppc"]["track_mean"] - 1.0
        out.append(f"ideal: eppc-robust mean {rob['track_mean']:.4f} vs eppc {s['eppc']['track_mean']:.4f} "
                   f"({rel:+.2%}; goal within 0.5 %): {'met' if abs(rel) <= 0.005 else 'NOT met'}")
    if track == "lab":
        ok = rob["track_mean"] <= 1.05 and rob["track_max"] <= 1.20 and rob["bottom_outs"] == 0
        out.append(f"lab: eppc-robust mean {rob['track_mean']:.4f} (<= 1.05), max {rob['track_max']:.3f} (<= 1.20), "
                   f"bottom-outs {rob['bottom_outs']} (0): {'met' if ok else 'NOT met'}")
    if track == "harsh":
        ok = rob["track_mean"] <= 1.20 and rob["bottom_outs_reference_not"] == 0
        out.append(f"harsh: eppc-robust mean {rob['track_mean']:.4f} (<= 1.20), bottom-outs where the reference "
                   f"does not {rob['bottom_outs_reference_not']} (0): {'met' if ok else 'NOT met'}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", default="ideal,lab,harsh")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--episodes", type=int, default=100, help="first N scenarios of each track (default 100)")
    parser.add_argument("--out", type=Path, default=Path("results/robust_tracks.json"))
    args = parser.parse_args(argv)
    names = [n for n in args.controllers.split(",") if n]
    results = []
    print("| track | controller | track ratio mean | max | ideal-oracle ratio mean | max | bottom-outs "
          "(reference not) | decision [us] |")
    print("|---|---|---|---|---|---|---|---|")
    for track in args.tracks.split(","):
        res = run_track(track, names, args.episodes)
        res["summary"] = {n: summary(rows) for n, rows in res["rows"].items()}
        for n, s in res["summary"].items():
            print(f"| {track} | {n} | {s['track_mean']:.4f} | {s['track_max']:.3f} | {s['ideal_mean']:.4f} | "
                  f"{s['ideal_max']:.3f} | {s['bottom_outs']} ({s['bottom_outs_reference_not']}) | "
                  f"{s['decision_us']:.1f} |", flush=True)
        res["goals"] = goals(track, res["summary"])
        results.append(res)
    for res in results:
        for line in res["goals"]:
            print(line)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
