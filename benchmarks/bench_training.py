"""Training-speed benchmark: SB3 env-steps/s with the native-vector adapter vs. DummyVecEnv (same run).

    python benchmarks/bench_training.py [--seconds 20] [--out results/bench_training.json]

For PPO and SAC, trains from scratch for a fixed number of env steps on each vec-env kind with the project's
hyperparameters (agents/hyperparams) and reports env-steps/s and the ratio native / dummy. A ratio, not a
time: both are measured on the same machine in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def measure(algo: str, vec: str, steps: int, n_envs: int) -> float:
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from impact_gym.agents.algos import algo_class
    from impact_gym.agents.literal_kwargs import parse_kwargs
    from impact_gym.agents.training_env import make_vec_env
    from impact_gym.agents.zoo_config import algo_kwargs_from, load_hyperparams

    torch.set_num_threads(1)
    hp = load_hyperparams(algo)
    venv = VecNormalize(make_vec_env(n_envs, 0, int(hp.get("frame_stack", 1)), vec=vec), norm_reward=False)
    kwargs = algo_kwargs_from(hp)
    if "learning_starts" in kwargs:
        kwargs["learning_starts"] = min(kwargs["learning_starts"], steps // 4)
    model = algo_class(algo)("MlpPolicy", venv, seed=0, device="cpu",
                             policy_kwargs=parse_kwargs(hp.get("policy_kwargs"), "policy_kwargs"), **kwargs)
    model.learn(total_timesteps=min(steps, 2000))  # warm-up: compile the kernel, allocate buffers
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - t0)
    venv.close()
    return rate


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ppo-steps", type=int, default=60_000)
    p.add_argument("--sac-steps", type=int, default=3_000)
    p.add_argument("--out", default="results/bench_training.json")
    args = p.parse_args()
    rows = []
    for algo, steps in (("ppo", args.ppo_steps), ("sac", args.sac_steps)):
        from impact_gym.agents.zoo_config import load_hyperparams

        n_envs = int(load_hyperparams(algo).get("n_envs", 1))
        native = measure(algo, "native", steps, n_envs)
        dummy = measure(algo, "dummy", steps, n_envs)
        rows.append({"algo": algo, "n_envs": n_envs, "steps": steps, "native_steps_per_s": native,
                     "dummy_steps_per_s": dummy, "ratio_native_over_dummy": native / dummy})
        print(f"{algo:4s} n_envs={n_envs:3d}  native {native:9.0f} steps/s  dummy {dummy:9.0f} steps/s  "
              f"ratio {native / dummy:5.2f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
