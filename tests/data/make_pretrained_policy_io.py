"""Re-record ``tests/data/pretrained_policy_io.npz`` after a shipped agent is re-trained (run by hand, trusted files).

For each shipped agent: the policy inputs (stacked features, before normalisation) of 6 harness episodes, and
the raw actions that SB3's own loader (``PPO.load``: it unpickles, so only for our own zips) gives for them
after the data-only loader's normalisation. ``tests/test_untrusted_files.py`` checks that the data-only loader
(``impact_gym.agents.sb3_zip``) gives the same actions to the bit.

    .venv/bin/python tests/data/make_pretrained_policy_io.py
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

import impact_gym
from impact_gym.agents.policy import AgentController
from impact_gym.baselines.episode import run_episode

REPO = Path(__file__).resolve().parents[2]
AGENTS = ("pretrained", "pretrained_ppo", "pretrained_robust")
EPISODES = (("single-nominal", "ideal"), ("double-10.4ms", "ideal"), ("single-nominal", "lab"),
            ("double-6.8ms", "lab"), ("single-nominal", "harsh"), ("double-10.4ms", "harsh"))


def record(name: str) -> dict[str, np.ndarray]:
    from stable_baselines3 import PPO

    agent = AgentController.load(REPO / "agents" / name)
    stacked: list[np.ndarray] = []
    normalise = agent.normalise
    agent.normalise = lambda x: (stacked.append(x.copy()), normalise(x))[1]
    for scenario, realism in EPISODES:
        env = gym.make(impact_gym.ENV_ID, realism=realism)
        agent.set_realism(env.unwrapped.config.realism)
        run_episode(env, agent, scenario, seed=7)
    inputs = np.concatenate(stacked).astype(np.float32)
    model = PPO.load(REPO / "agents" / name / "model.zip", device="cpu")  # the pickle loader: our own file
    raw, _ = model.predict(normalise(inputs), deterministic=True)
    return {f"{name}_stacked": inputs, f"{name}_raw_action": raw}


def main() -> None:
    out: dict[str, np.ndarray] = {}
    for name in AGENTS:
        out.update(record(name))
    np.savez_compressed(Path(__file__).parent / "pretrained_policy_io.npz", **out)
    print({k: v.shape for k, v in out.items()})


if __name__ == "__main__":
    main()
