"""Write ``docs/scenarios/bouncing_random.json``: random double impacts with soft, bouncing contacts.

The default randomization keeps contacts well damped (1500-5000 N s/m), so the random suite says little about a
second object that bounces off. This suite draws every scenario with a second impact and a contact of unknown
stiffness and damping, from the default ranges otherwise (``RandomizationSpec``, seed 0):

| field                  | range                   | why                                                   |
|------------------------|-------------------------|-------------------------------------------------------|
| ``p_second_impact``    | 1.0                     | every scenario a double impact                        |
| ``contact_damping``    | 100 - 5000 N s/m        | damping ratios from about 0.05 (bouncing) to 2        |
| ``contact_stiffness``  | 3e5 - 3e6 N/m           | the observer of ``eppc-contact`` must not rely on one |

    python docs/experiments/bouncing_suite.py              # 40 scenarios -> docs/scenarios/bouncing_random.json
    impact-gym compare --controllers eppc,eppc-contact,passive-tuned --scenarios docs/scenarios/bouncing_random.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from impact_gym.scenario import RandomizationSpec

OUT = Path(__file__).resolve().parent.parent / "scenarios" / "bouncing_random.json"
SPEC = RandomizationSpec(p_second_impact=1.0, contact_damping_n_s_m=(100.0, 5000.0),
                         contact_stiffness_n_m=(3e5, 3e6))


def scenarios(n: int, seed: int) -> list[dict]:
    """``n`` scenario dicts (with a ``name``) drawn from ``SPEC`` by one generator seeded ``seed``."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        sc = SPEC.sample(rng, max_time_s=0.1).to_dict()
        out.append({"name": f"bouncing-{i:02d}", **{k: v for k, v in sc.items() if v is not None}})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    args.out.write_text(json.dumps(scenarios(args.episodes, args.seed), indent=1) + "\n")
    print(f"wrote {args.out} ({args.episodes} scenarios)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
