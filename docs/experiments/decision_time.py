"""Decision time per control step (mean and 99th percentile, microseconds) of controllers on a track's suite.

    python docs/experiments/decision_time.py --controllers eppc,pretrained-robust --track lab --episodes 10

Every ``predict`` call of a single-env episode is timed (``time.perf_counter``), as the harness does per
episode; here the distribution over all decisions is kept, so the tail (p99) shows too. The machine is shared:
compare controllers measured in the same run, not across runs.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import impact_gym
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.tracks import get_track


def decision_times_s(name: str, track: str, episodes: int) -> np.ndarray:
    t = get_track(track)
    env = gym.make(impact_gym.ENV_ID, realism=t.realism)
    controller = make_controller(name, env)
    times = []
    for entry in t.suite(episodes):
        if hasattr(controller, "reset"):
            controller.reset()
        obs, _ = env.reset(seed=entry.seed, options={"scenario": entry.scenario})
        start, done = np.ones(1, dtype=bool), False
        while not done:
            t0 = time.perf_counter()
            action, _ = controller.predict(obs, state=None, episode_start=start, deterministic=True)
            times.append(time.perf_counter() - t0)
            start = np.zeros(1, dtype=bool)
            obs, _, terminated, truncated, _ = env.step(np.asarray(action, dtype=np.float32).reshape(1))
            done = terminated or truncated
    return np.array(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--controllers", required=True)
    p.add_argument("--track", default="lab")
    p.add_argument("--episodes", type=int, default=10)
    args = p.parse_args()
    out = {}
    for name in args.controllers.split(","):
        t = decision_times_s(name, args.track, args.episodes) * 1e6
        out[name] = {"n": int(t.size), "mean_us": float(t.mean()), "p99_us": float(np.percentile(t, 99))}
        print(f"{name}: {out[name]}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
