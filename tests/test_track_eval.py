"""The batched track evaluation of an agent (agents/track_eval.py) plays the harness's episodes exactly."""

from __future__ import annotations

import os

import gymnasium as gym
import pytest

from impact_gym.agents.policy import AgentController
from impact_gym.agents.track_eval import evaluate_batched
from impact_gym.baselines.episode import run_episode
from impact_gym.baselines.tracks import get_track

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.mark.parametrize(("agent_dir", "track"),
                         [("pretrained_ppo", "harsh"), ("pretrained", "lab"), ("pretrained_robust", "harsh")])
def test_batched_episodes_are_the_harness_episodes(agent_dir: str, track: str) -> None:
    from pathlib import Path

    import impact_gym.agents

    path = Path(impact_gym.agents.__file__).parent / agent_dir
    suite = get_track(track).suite(4)
    batched = evaluate_batched(AgentController.load(path), suite, realism=get_track(track).realism)
    env = gym.make(impact_gym.ENV_ID, realism=get_track(track).realism)
    agent = AgentController.load(path)
    agent.set_realism(get_track(track).realism)  # the robust prior's estimator (make_controller does this)
    for entry, rec in zip(suite, batched, strict=True):
        ref = run_episode(env, agent, entry.scenario, seed=entry.seed).record
        # The same episode; the network's float32 sums on a batch of 4 round differently than on one row, so the
        # openings (and with them peak and return) agree to rounding, not to the bit.
        assert rec["seed"] == ref["seed"] and rec["n_steps"] == ref["n_steps"]
        assert rec["bottomed_out"] == ref["bottomed_out"]
        assert rec["peak_force"] == pytest.approx(ref["peak_force"], rel=1e-5)
        assert rec["return"] == pytest.approx(ref["return"], rel=1e-5, abs=1e-6)
