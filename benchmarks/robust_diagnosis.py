"""Per-episode breakdown of a controller on a track: what carries its mean and its max track ratio.

    python benchmarks/robust_diagnosis.py --track harsh [--controller eppc-robust] [--episodes 100]
                                          [--first 0] [--out FILE.json] [--top 15]

For every scenario of the track (``baselines.tracks``) the realism-aware reference (``oracle-realism``) and the
controller play the episode with the same seed (the same realism draw). Each row holds the track ratio, where
the peak force came from (the end stop's force ``info["force_stop"]`` at the peak step against the absorber's
total), how far each of the two went (maximum displacement, the end stop's peak force), the scenario (mass,
velocity, disturbances, object II's time) and the realism draw (noise scale, biases of u, v and a, leak, valve
lag and dead time, fault, its time and the time the controller's estimator flagged it). ``--out`` writes the
rows as JSON; the table printed lists the ``--top`` worst episodes and the means per cause.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from impact_gym.baselines.controllers import make_controller  # noqa: E402
from impact_gym.baselines.episode import make_env  # noqa: E402
from impact_gym.baselines.tracks import get_track  # noqa: E402
from impact_gym.realism import REALISM_PROFILES  # noqa: E402

REFERENCE = "oracle-realism"


def play(env, controller, scenario, seed: int) -> dict:
    """One episode; the per-step quantities the breakdown needs (true state, end stop, controller memory)."""
    if hasattr(controller, "reset"):
        controller.reset()
    obs, info = env.reset(seed=seed, options={"scenario": scenario})
    start = np.ones((1,), dtype=bool)
    rows = []
    fault_flag_t = np.nan
    state = None
    while True:
        action, state = controller.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros((1,), dtype=bool)
        mem = getattr(controller, "_memory", {}).get(0, {})
        if np.isnan(fault_flag_t) and mem.get("valve_fault", "none") not in ("none",):
            fault_flag_t = float(info["time"])
        action = np.asarray(action, dtype=np.float32).reshape(env.action_space.shape)
        obs, _, terminated, truncated, info = env.step(action)
        rows.append((info["time"], info["force_abs"], info["force_stop"], info["displacement"], info["velocity"],
                     info["force_opt"]))
        if terminated or truncated:
            break
    a = np.array(rows)
    k = int(np.argmax(a[:, 1]))
    touched = a[:, 2] > 0.0
    v_touch = float(a[np.argmax(touched), 4]) if touched.any() else np.nan
    return {"peak": float(info["peak_force"]), "peak_t": float(a[k, 0]), "peak_stop_share": float(a[k, 2] / a[k, 1]),
            "stop_peak": float(a[:, 2].max()), "max_u": float(info["max_displacement"]),
            "v_at_stop": v_touch, "bottomed_out": bool(info["bottomed_out"]),
            "residual_energy": float(info["residual_energy"]), "fault_flag_t": fault_flag_t}


def draw_fields(env, profile) -> dict:
    d = env.unwrapped.simulator.realism.draws[0]
    base = profile.noise_std
    scale = d.noise_std[0] / base[0] if base[0] > 0 else 0.0
    return {"noise_scale": float(scale), "bias_u": float(d.bias[0]), "bias_v": float(d.bias[1]),
            "bias_a": float(d.bias[2]), "leak_mm2": d.leak_area_m2 * 1e6, "valve_tau_ms": d.valve_tau_s * 1e3,
            "valve_dead": d.valve_dead_steps, "valve_min_frac": d.valve_min_opening_frac,
            "valve_full_stroke_ms": d.valve_full_stroke_time_s * 1e3,
            "fault": d.fault, "fault_t_ms": d.fault_time_s * 1e3 if d.fault != "none" else np.nan,
            "fault_frac": d.fault_max_opening_frac, "sensor_delay": d.sensor_delay_steps}


def cause(r: dict) -> str:
    """The main cause of a row's excess (first match): bottom-out, fault, end stop in the peak, double impact."""
    if r["bottomed_out"]:
        return "bottom-out"
    if r["fault"] != "none":
        return f"fault-{r['fault']}"
    if r["peak_stop_share"] > 0.05:
        return "end-stop-peak"
    if r["second_time_ms"] == r["second_time_ms"]:  # not nan
        return "double-impact"
    return "single-tracking"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="harsh")
    parser.add_argument("--controller", default="eppc-robust")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--first", type=int, default=0, help="skip the track's first N scenarios")
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--kwargs", default="{}", help="JSON controller parameters (development)")
    args = parser.parse_args(argv)
    track = get_track(args.track)
    suite = track.suite(args.first + args.episodes)[args.first:]
    env = make_env(realism=track.realism)
    profile = REALISM_PROFILES[track.realism]
    ref = make_controller(REFERENCE, env)
    ctrl = make_controller(args.controller, env, **json.loads(args.kwargs))
    out = []
    for e in suite:
        r = play(env, ref, e.scenario, e.seed)
        c = play(env, ctrl, e.scenario, e.seed)
        sc = e.scenario
        row = {"scenario": e.name, "seed": e.seed, "track_ratio": c["peak"] / r["peak"],
               "mass": sc.mass, "velocity": sc.velocity,
               "second_time_ms": sc.second_time * 1e3 if sc.has_second_impact else np.nan,
               "second_mass": sc.second_mass if sc.has_second_impact else 0.0,
               "external_rel": sc.external_force, "stiffness": sc.stiffness, "damping": sc.damping,
               "friction": sc.friction, **draw_fields(env, profile),
               **c, **{f"ref_{k}": v for k, v in r.items() if k in ("peak", "max_u", "stop_peak", "bottomed_out")}}
        row["cause"] = cause(row)
        out.append(row)
    env.close()
    t = np.array([r["track_ratio"] for r in out])
    print(f"{args.controller} on {args.track} ({len(out)} scenarios from #{args.first}): mean {t.mean():.4f}, "
          f"max {t.max():.3f}, bottom-outs {sum(r['bottomed_out'] for r in out)} "
          f"(reference not: {sum(r['bottomed_out'] and not r['ref_bottomed_out'] for r in out)})")
    print("\nby cause: episodes, mean ratio, share of the excess sum(ratio - 1)")
    excess = float(np.sum(t - 1.0))
    for name in sorted({r["cause"] for r in out}):
        rs = [r["track_ratio"] for r in out if r["cause"] == name]
        print(f"  {name:<16} {len(rs):>3}  {np.mean(rs):7.3f}  {np.sum(np.array(rs) - 1.0) / excess:6.1%}")
    print(f"\nworst {args.top}:")
    cols = ("scenario", "track_ratio", "cause", "mass", "velocity", "second_time_ms", "peak_stop_share", "max_u",
            "ref_max_u", "v_at_stop", "noise_scale", "bias_u", "bias_v", "leak_mm2", "valve_tau_ms", "fault",
            "fault_t_ms", "fault_flag_t")
    print(" | ".join(cols))
    for r in sorted(out, key=lambda r: -r["track_ratio"])[: args.top]:
        vals = []
        for k in cols:
            v = r[k]
            if k in ("max_u", "ref_max_u"):
                v = f"{v * 1e3:.2f}"
            elif k == "fault_flag_t":
                v = f"{v * 1e3:.1f}"
            elif k in ("bias_u",):
                v = f"{v * 1e3:.3f}"
            elif isinstance(v, float):
                v = f"{v:.3g}"
            vals.append(str(v))
        print(" | ".join(vals))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1, default=float))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
