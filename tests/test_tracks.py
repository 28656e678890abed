"""The evaluation tracks: held-out suites reproducible from their seeds, disjoint from training seeds."""

from __future__ import annotations

import pytest

from impact_gym.agents.callbacks import EVAL_SUITE_SEED
from impact_gym.baselines.episode import make_env
from impact_gym.baselines.tracks import TRACK_EPISODES, TRACKS, TRAINING_SEED_RANGES, get_track


def test_three_tracks_of_at_least_100_disjoint_held_out_seeds() -> None:
    assert list(TRACKS) == ["ideal", "lab", "harsh"]
    seen: set[int] = set()
    for track in TRACKS.values():
        assert track.realism == track.name and track.episodes >= 100 == TRACK_EPISODES
        seeds = set(track.seeds)
        assert not seeds & seen  # no two tracks share a scenario seed
        seen |= seeds
        for lo, hi in TRAINING_SEED_RANGES:
            assert not any(lo <= s < hi for s in seeds)
    assert any(lo <= EVAL_SUITE_SEED < hi for lo, hi in TRAINING_SEED_RANGES)


def test_suites_are_reproducible_from_their_seeds() -> None:
    """The same scenarios on every build, each the draw of env.reset(seed); the realism draws of the episodes
    are the same in two fresh envs; both single and double impacts occur."""
    for track in TRACKS.values():
        a, b = track.suite(), track.suite()
        assert [e.seed for e in a] == list(track.seeds)
        assert [(e.name, e.scenario, e.seed) for e in a] == [(e.name, e.scenario, e.seed) for e in b]
        groups = {e.group for e in a}
        assert groups == {"random-single", "random-double"}
        env = make_env()
        for e in a[:3]:
            _, info = env.reset(seed=e.seed)
            assert info["scenario"] == e.scenario.to_dict()
        if track.realism != "ideal":
            draws = []
            for _ in range(2):
                env = make_env(realism=track.realism)
                draws.append([])
                for e in a[:5]:
                    env.reset(seed=e.seed, options={"scenario": e.scenario})
                    draws[-1].append(env.unwrapped.simulator.realism.draws[0])
            assert draws[0] == draws[1]
            assert len({d.noise_key for d in draws[0]}) == 5


def test_track_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match="unknown track 'wet'.*'ideal', 'lab', 'harsh'"):
        get_track("wet")
    with pytest.raises(ValueError, match=r"episodes must be an integer in \[1, 100\]"):
        TRACKS["lab"].suite(101)
    assert [e.seed for e in TRACKS["lab"].suite(4)] == [1_200_000 + i for i in range(4)]
