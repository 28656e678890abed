"""Can a different identification or constraint bring EPPC within 1.15 of the oracle on the soft-contact presets?

The study behind README "Bouncing second objects": EPPC's variants on the paper presets and a random suite of the
default randomization, as mean peak-force ratios to the oracle. The filters do not ship; the ``eppc`` controller
is the paper's method (Eq. 36 every step), and the contact observer ships as the ``eppc-contact`` controller.

| variant                 | what changes                                                                        |
|-------------------------|-------------------------------------------------------------------------------------|
| ``eppc``                | the controller as shipped (two-step horizon)                                        |
| ``horizon-1``, ``-4``   | the prediction interval in control periods (``EPPC(horizon_steps=...)``)           |
| ``rate-A``              | the valve speed constraint of Eq. 68, ``A`` [m^2/s] (``valve_rate_limit_m2_s``)     |
| ``ema-T``               | ``1 / M_eq`` low-passed with time constant ``T`` [ms] from the first step           |
| ``collision-ema-T``     | the same, switched on once object I is pushed (``a >= 0`` under pneumatic force)   |
| ``collision-window-T``  | from then on ``1 / M_eq = -dv / integral F_p dt`` over the last ``T`` [ms]          |
| ``contact-observer``    | ``eppc-contact`` (``baselines/eppc_contact.py``): object II identified from the     |
|                         | contact force on object I, the pair's stopping force tracked                        |

The filters feed EPPC the acceleration ``a = -F_p / M_filtered``, so its own Eq. 36 returns the filtered mass and
everything else (target, prediction, constraints, termination) is unchanged.

    python docs/experiments/eppc_identification.py              # all variants, 13 presets + 50 random (seed 0)
    python docs/experiments/eppc_identification.py --variants eppc,collision-ema-2 --episodes 10
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from impact_gym.baselines.episode import make_env, run_episode
from impact_gym.baselines.eppc import EPPC
from impact_gym.baselines.eppc_contact import EPPCContact
from impact_gym.baselines.oracle_reference import oracle_peak_force
from impact_gym.baselines.suites import random_suite
from impact_gym.scenario import BOUNCING_PRESETS, PRESETS

#: Collision detection: object I pushed (not decelerating) while the pneumatic force is this large [N] and the
#: object still moving [m/s]; before any contact of object II the force always decelerates object I.
PUSH_FORCE_N, MOVING_M_S = 50.0, 0.05
SOFT = ("bouncing-10.4ms-contact-high", "bouncing-10.4ms-contact-intermediate", "bouncing-10.4ms-contact-low",
        "bouncing-elastic-contact-low", "bouncing-viscous-contact-low")


class FilteredEPPC(EPPC):
    """EPPC with a filtered inverse mass (module table): ``mode`` "ema" or "window", ``after_collision``."""

    def __init__(self, *args: Any, mode: str = "ema", time_s: float = 2e-3, after_collision: bool = True,
                 **kwargs: Any) -> None:
        self.mode, self.time_s, self.after_collision = mode, time_s, after_collision
        super().__init__(*args, **kwargs)
        self.alpha = 1.0 - math.exp(-self.control_period_s / time_s)
        self.window = max(1, round(time_s / self.control_period_s))

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        m = measurement
        f_p = self.absorber.piston_area_m2 * (m["pressure_bottom_pa"] - m["pressure_top_pa"])
        acc, v = m["acceleration_m_s2"], m["velocity_m_s"]
        history = memory.setdefault("history", [])
        history.append((v, f_p))
        if f_p > PUSH_FORCE_N and acc >= 0.0 and v > MOVING_M_S:
            memory.setdefault("collision_step", len(history))
        start = memory.get("collision_step") if self.after_collision else 1
        mu = self._filtered_mu(f_p, acc, history, memory, start)
        if mu is not None:
            m = {**m, "acceleration_m_s2": -f_p * mu}
        return super().decide(m, memory)

    def _filtered_mu(self, f_p: float, acc: float, history: list[tuple[float, float]], memory: dict[str, Any],
                     start: int | None) -> float | None:
        if f_p <= 1.0:  # EPPC's kinematic rule below 1 N: nothing to identify from
            return None
        mu_min = 1.0 / self.equivalent_mass_cap_kg
        if self.mode == "ema":
            # Before the collision the filter state follows Eq. 36 unfiltered, so it starts from object I's mass.
            mu = max(-acc / f_p, mu_min)
            previous = memory.get("mu_filtered")
            filtered = mu if previous is None or start is None else previous + self.alpha * (mu - previous)
            memory["mu_filtered"] = filtered
            return None if start is None else filtered
        if start is None:
            return None
        k = min(self.window, len(history) - start)
        if k < 2:
            return None
        seg = history[-k - 1:]
        impulse = sum(0.5 * (a[1] + b[1]) for a, b in zip(seg[:-1], seg[1:], strict=True)) * self.control_period_s
        return max(-(seg[-1][0] - seg[0][0]) / impulse, mu_min) if impulse > 0.0 else None


def variants() -> dict[str, Callable[[Any], EPPC]]:
    out: dict[str, Callable[[Any], EPPC]] = {"eppc": lambda env: EPPC.from_env(env)}
    for h in (1, 4):
        out[f"horizon-{h}"] = lambda env, h=h: EPPC.from_env(env, horizon_steps=float(h))
    for rate in (0.03, 0.015):
        out[f"rate-{rate:g}"] = lambda env, r=rate: EPPC.from_env(env, valve_rate_limit_m2_s=r)
    out["ema-2"] = lambda env: FilteredEPPC.from_env(env, mode="ema", time_s=2e-3, after_collision=False)
    for t in (2, 4):
        out[f"collision-ema-{t}"] = lambda env, t=t: FilteredEPPC.from_env(env, mode="ema", time_s=t * 1e-3)
    for t in (2, 4, 7):
        out[f"collision-window-{t}"] = lambda env, t=t: FilteredEPPC.from_env(env, mode="window", time_s=t * 1e-3)
    out["contact-observer"] = lambda env: EPPCContact.from_env(env)
    return out


def study(names: list[str], presets: list[str], episodes: int, seed: int) -> list[dict[str, Any]]:
    """One row per variant: mean ratios on the random singles and doubles, each preset's ratio, bottom-outs."""
    env = make_env()
    suite = random_suite(episodes, seed=seed) if episodes else []
    rows = []
    for name in names:
        make = variants()[name]
        row: dict[str, Any] = {"variant": name, "bottom_outs": 0}
        for preset in presets:
            rec = run_episode(env, make(env), preset, oracle_peak_force=oracle_peak_force(preset)).record
            row[preset] = rec["peak_force_ratio"]
            row["bottom_outs"] += int(rec["bottomed_out"])
        ratios: dict[bool, list[float]] = {False: [], True: []}
        for entry in suite:
            rec = run_episode(env, make(env), entry.scenario, oracle_peak_force=oracle_peak_force(entry.scenario),
                              seed=entry.seed).record
            ratios[entry.scenario.has_second_impact].append(rec["peak_force_ratio"])
            row["bottom_outs"] += int(rec["bottomed_out"])
        row["random_single"] = float(np.mean(ratios[False])) if ratios[False] else math.nan
        row["random_double"] = float(np.mean(ratios[True])) if ratios[True] else math.nan
        rows.append(row)
    env.close()
    return rows


def markdown(rows: list[dict[str, Any]], presets: list[str]) -> str:
    stiff = [p for p in presets if p.startswith("double") and p not in SOFT]
    soft = [p for p in SOFT if p in presets]
    singles = [p for p in presets if p.startswith("single")]
    head = ["variant", "random single", "random double", "paper single (max)", "stiff-contact doubles (max)",
            *[p.removeprefix("double-").removeprefix("10.4ms-") for p in soft], "bottom-outs"]
    lines = ["| " + " | ".join(head) + " |", "|---" + "|---:" * (len(head) - 1) + "|"]
    for r in rows:
        cells = [r["variant"], f"{r['random_single']:.3f}", f"{r['random_double']:.3f}",
                 f"{max((r[p] for p in singles), default=math.nan):.3f}",
                 f"{max((r[p] for p in stiff), default=math.nan):.3f}", *[f"{r[p]:.3f}" for p in soft],
                 str(r["bottom_outs"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variants", default=",".join(variants()), help="comma-separated (default: all)")
    p.add_argument("--presets", default=",".join([*PRESETS, *BOUNCING_PRESETS]),
                   help="comma-separated presets (default: the paper's and the bouncing suite)")
    p.add_argument("--episodes", type=int, default=50, help="random scenarios of the default randomization")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    names = [n for n in args.variants.split(",") if n]
    unknown = sorted(set(names) - set(variants()))
    if unknown:
        p.error(f"unknown variant(s) {unknown}; known: {list(variants())}")
    presets = [n for n in args.presets.split(",") if n]
    bad = sorted(set(presets) - set(PRESETS) - set(BOUNCING_PRESETS))
    if bad:
        p.error(f"unknown preset(s) {bad}; known: {[*PRESETS, *BOUNCING_PRESETS]}")
    print(markdown(study(names, presets, args.episodes, args.seed), presets))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
