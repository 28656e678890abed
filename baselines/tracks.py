"""The evaluation tracks ``ideal``, ``lab`` and ``harsh``: a realism profile and a fixed held-out suite each.

A track is what ``impact-gym benchmark --track NAME`` runs every controller on (``baselines.benchmark``): the
realism profile of ``impact_gym.realism`` and ``TRACK_EPISODES`` = 100 random scenarios, single and double
impacts as the default ``RandomizationSpec`` draws them. Scenario ``i`` of a track is the draw of
``env.reset(seed=seed + i)`` (``random_suite``), and its episode is played with that seed, so its realism draw
(sensor noise and bias, valve lag, rate, dead time, minimum opening, fault, leak) is fixed too: the same for
every controller and every run.

| track | realism profile | seeds                 |
|-------|-----------------|-----------------------|
| ideal | ``ideal``       | 1 100 000 ... 1 100 099 |
| lab   | ``lab``         | 1 200 000 ... 1 200 099 |
| harsh | ``harsh``       | 1 300 000 ... 1 300 099 |

Held out: the seeds are disjoint from every seed training uses: the training envs' reset seeds
``0 ... n_envs - 1`` (``impact-gym train --seed 0``; later episodes continue those generators), the model
selection suite of the training callback (``EVAL_SUITE_SEED`` = 20 231 209 onwards, 40 scenarios) and the seeds
of the project's studies and tests (below 100 000, and 9000 of issue 11). ``TRAINING_SEED_RANGES`` lists them;
``tests/test_tracks.py`` checks the disjointness and that every suite is rebuilt identically from its seed.

The track's ratio of a record is its peak force over the realism-aware reference's (``oracle-realism``) on the
same scenario and realism draw; the ideal oracle's ratio is kept beside it (``baselines.evaluate``).
"""

from __future__ import annotations

from dataclasses import dataclass

from .suites import SuiteEntry, random_suite

TRACK_EPISODES = 100
#: Seed ranges used for training and model selection (half-open ``[low, high)``): no track seed is in them.
TRAINING_SEED_RANGES: tuple[tuple[int, int], ...] = ((0, 100_000), (20_231_209, 20_231_209 + 1000))


@dataclass(frozen=True)
class Track:
    """A named evaluation track: realism profile and the first seed of its held-out random suite."""

    name: str
    realism: str
    seed: int
    episodes: int = TRACK_EPISODES

    def suite(self, episodes: int | None = None) -> list[SuiteEntry]:
        """The held-out suite (its first ``episodes`` entries if given: a prefix, for a quick look)."""
        n = self.episodes if episodes is None else episodes
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= self.episodes:
            raise ValueError(f"track {self.name!r}: episodes must be an integer in [1, {self.episodes}], got {n!r}")
        return random_suite(n, seed=self.seed)

    @property
    def seeds(self) -> range:
        return range(self.seed, self.seed + self.episodes)


TRACKS: dict[str, Track] = {
    "ideal": Track("ideal", "ideal", 1_100_000),
    "lab": Track("lab", "lab", 1_200_000),
    "harsh": Track("harsh", "harsh", 1_300_000),
}


def get_track(name: str) -> Track:
    """The track ``name``; a clear error naming the tracks otherwise."""
    if name not in TRACKS:
        raise ValueError(f"unknown track {name!r}; tracks are {list(TRACKS)} (or 'all')")
    return TRACKS[name]
