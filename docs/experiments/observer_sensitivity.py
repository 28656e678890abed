"""How clean must the sensors be for ``eppc-contact``'s contact observer? A sweep between ideal and ``lab``.

Under the ``lab`` profile no contact fit of ``eppc-contact`` passes its standard-error gate (README, "Real sensors
and valves"). This study takes ``lab``'s imperfections one at a time, and its sensor noise at a fraction of its
level, and reports on the five soft-contact presets and ``double-10.4ms`` (each with ``--seeds`` realism draws):
the share of episodes in which object II was identified, the mean peak-force ratio of ``eppc-contact`` and of
``eppc`` (oracle on the ideal absorber), and bottom-outs.

| condition        | what differs from the ideal absorber                                                |
|------------------|-------------------------------------------------------------------------------------|
| ``noise-F``      | ``lab``'s sensor noise (every channel) times ``F``; nothing else                    |
| ``quantization`` | ``lab``'s quantization steps                                                       |
| ``bias``         | ``lab``'s sensor biases                                                            |
| ``delay``        | ``lab``'s one-step sensor delay                                                    |
| ``accel-filter`` | ``lab``'s accelerometer low-pass (0.05-0.1 ms)                                     |
| ``valve``        | ``lab``'s valve lag (0.15-0.25 ms) and leak (0.05-0.2 mm^2)                         |
| ``lab``          | all of them                                                                         |

    python docs/experiments/observer_sensitivity.py                 # all conditions, 3 seeds (about 10 s)
    python docs/experiments/observer_sensitivity.py --conditions noise-0.1,delay --seeds 1
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any

import numpy as np

from impact_gym.baselines.episode import make_env, run_episode
from impact_gym.baselines.eppc import EPPC
from impact_gym.baselines.eppc_contact import EPPCContact
from impact_gym.baselines.oracle_reference import oracle_peak_force
from impact_gym.realism import REALISM_PROFILES

PRESETS = ("double-10.4ms", "bouncing-10.4ms-contact-high", "bouncing-10.4ms-contact-intermediate",
           "bouncing-10.4ms-contact-low", "bouncing-elastic-contact-low", "bouncing-viscous-contact-low")
NOISE_FACTORS = (0.01, 0.03, 0.1, 0.3, 1.0)


def conditions() -> dict[str, dict[str, Any]]:
    """Realism dicts by condition name (module table)."""
    lab = REALISM_PROFILES["lab"]
    out: dict[str, dict[str, Any]] = {"ideal": {}}
    for f in NOISE_FACTORS:
        out[f"noise-{f:g}"] = {"noise_std": [x * f for x in lab.noise_std], "noise_scale": list(lab.noise_scale)}
    out["quantization"] = {"quantization": list(lab.quantization)}
    out["bias"] = {"bias": list(lab.bias)}
    out["delay"] = {"sensor_delay_steps": list(lab.sensor_delay_steps)}
    out["accel-filter"] = {"accel_filter_tau_s": list(lab.accel_filter_tau_s)}
    out["valve"] = {"valve_tau_s": list(lab.valve_tau_s), "leak_area_m2": list(lab.leak_area_m2)}
    out["lab"] = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(lab).items()}
    return out


def study(names: list[str], seeds: int) -> list[dict[str, Any]]:
    """One row per condition: identified share, mean ratios of eppc-contact and eppc, bottom-outs."""
    table = conditions()
    refs = {p: oracle_peak_force(p) for p in PRESETS}
    rows = []
    for name in names:
        env = make_env(realism=table[name]) if table[name] else make_env()
        found, contact, eppc, bottoms = [], [], [], [0, 0]
        for preset in PRESETS:
            for seed in range(seeds):
                ctrl = EPPCContact.from_env(env)
                rec = run_episode(env, ctrl, preset, oracle_peak_force=refs[preset], seed=seed).record
                found.append(not math.isnan(ctrl.memory(0)["second_mass_estimate"]))
                contact.append(rec["peak_force_ratio"])
                bottoms[0] += int(rec["bottomed_out"])
                rec = run_episode(env, EPPC.from_env(env), preset, oracle_peak_force=refs[preset], seed=seed).record
                eppc.append(rec["peak_force_ratio"])
                bottoms[1] += int(rec["bottomed_out"])
        env.close()
        rows.append({"condition": name, "identified": float(np.mean(found)), "eppc_contact": float(np.mean(contact)),
                     "eppc": float(np.mean(eppc)), "bottom_outs": tuple(bottoms), "episodes": len(found)})
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| condition | identified | eppc-contact | eppc | bottom-outs (eppc-contact / eppc) |",
             "|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['condition']} | {r['identified']:.0%} | {r['eppc_contact']:.3f} | {r['eppc']:.3f} | "
                     f"{r['bottom_outs'][0]} / {r['bottom_outs'][1]} of {r['episodes']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--conditions", default=",".join(conditions()), help="comma-separated (default: all)")
    p.add_argument("--seeds", type=int, default=3, help="realism draws per preset (default 3)")
    args = p.parse_args(argv)
    names = [n for n in args.conditions.split(",") if n]
    unknown = sorted(set(names) - set(conditions()))
    if unknown:
        p.error(f"unknown condition(s) {unknown}; known: {list(conditions())}")
    if args.seeds < 1:
        p.error("--seeds must be >= 1")
    print(markdown(study(names, args.seeds)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
