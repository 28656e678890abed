"""Scenario suites of the evaluation harness: named lists of scenarios, each with its ``env.reset`` seed.

Suites: ``paper_suite()`` (every ``impact_gym.PRESETS`` entry; groups ``paper-single`` / ``paper-double``),
``random_suite(n, seed)`` (scenario ``i`` is what ``env.reset(seed=seed + i)`` draws from the default
``RandomizationSpec`` for the default absorber's stroke, or ``absorber``'s; groups ``random-single`` /
``random-double``), ``file_suite(path)`` (a JSON list of scenario dicts, each optionally with a ``"name"``, or
preset names; group ``file``). Every entry carries its own ``seed``, the ``env.reset`` seed its episodes are
played with (``evaluate``): the entry's index in its suite (paper, file), or the seed that drew it (random:
``seed + i``, so the episode is exactly what ``env.reset(seed=seed + i)`` gives, realism included). The scenario
itself comes from the reset options, so the seed only decides the realism draws (sensor noise and bias, valve
lag, faults, leakage): different for every entry of a suite, the same on every run.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from pathlib import Path

from gymnasium.utils import seeding

from impact_gym.config import DEFAULT_MAX_EPISODE_TIME_S
from impact_gym.fileio import read_json_file
from impact_gym.physics.params import AbsorberParams
from impact_gym.scenario import PRESETS, RandomizationSpec, Scenario, resolve_scenario


@dataclass(frozen=True)
class SuiteEntry:
    """One scenario of a suite: its name, the validated scenario, its group and the ``env.reset`` seed of its
    episodes (realism draws; module docstring). ``seed=None``: ``evaluate`` uses the entry's index in its list."""

    name: str
    scenario: Scenario
    group: str
    seed: int | None = None


def _group(prefix: str, scenario: Scenario) -> str:
    return f"{prefix}-{'double' if scenario.has_second_impact else 'single'}"


def paper_suite() -> list[SuiteEntry]:
    """Every paper preset (``impact_gym.PRESETS``); entry ``i`` has seed ``i``."""
    return [SuiteEntry(name, sc, _group("paper", sc), i) for i, (name, sc) in enumerate(PRESETS.items())]


def random_suite(n: int, seed: int = 0, spec: RandomizationSpec | None = None,
                 absorber: AbsorberParams | None = None,
                 max_episode_time_s: float = DEFAULT_MAX_EPISODE_TIME_S) -> list[SuiteEntry]:
    """``n`` scenarios of ``spec`` (default ``RandomizationSpec``); entry ``i`` is the draw of ``reset(seed=seed + i)``
    of an env with ``absorber`` (default ``AbsorberParams()``: the draws scale with its stroke) and that time
    limit (a second impact drawn after it is dropped, as the env does), and has that seed.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"random suite: the number of episodes must be an integer >= 1, got {n!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"random suite: the seed must be an integer >= 0, got {seed!r}")
    spec = spec or RandomizationSpec()
    stroke_m = (absorber if absorber is not None else AbsorberParams()).stroke_m
    out = []
    for i in range(n):
        rng, _ = seeding.np_random(seed + i)  # what env.reset(seed=seed + i) seeds np_random with
        sc = spec.sample(rng, stroke_m, max_episode_time_s)
        out.append(SuiteEntry(f"random-s{seed + i}", sc, _group("random", sc), seed + i))
    return out


def file_suite(path: str | Path) -> list[SuiteEntry]:
    """Scenarios from a JSON file: a list of scenario dicts (optional ``"name"`` key) or preset names; entry ``i``
    has seed ``i``.

    Errors name the file, the entry index and the field: ``ValueError("scenarios file F: entry 2: ...")``.
    """
    path = Path(path)
    data = read_json_file(path, "scenarios file")
    if isinstance(data, dict) and "scenarios" in data:
        data = data["scenarios"]
    if not isinstance(data, list) or not data:
        raise ValueError(f"scenarios file {path}: expected a non-empty JSON list of scenario dicts, got "
                         f"{type(data).__name__}{'' if data else ' (empty)'}")
    out: list[SuiteEntry] = []
    for i, entry in enumerate(data):
        try:
            if isinstance(entry, str):
                sc, name = resolve_scenario(entry), entry
            elif isinstance(entry, dict):
                body = dict(entry)
                name = body.pop("name", None)
                if name is not None and not isinstance(name, str):
                    raise ValueError(f"'name' must be a string, got {name!r}")
                sc = Scenario.from_dict(body)
                name = name or f"{path.stem}-{i}"
            else:
                raise ValueError(f"expected a scenario dict or a preset name, got {type(entry).__name__}")
        except (ValueError, TypeError) as exc:
            raise ValueError(f"scenarios file {path}: entry {i}: {exc}") from exc
        out.append(SuiteEntry(name, sc, "file", i))
    names = [e.name for e in out]
    counts = collections.Counter(names)  # linear: a 100 000-entry file is checked in milliseconds
    dup = sorted(n for n, c in counts.items() if c > 1)
    if dup:
        raise ValueError(f"scenarios file {path}: duplicate scenario names {dup}")
    return out


def build_suite(suite: str | None = "paper", episodes: int = 50, seed: int = 0,
                scenarios_file: str | Path | None = None, absorber: AbsorberParams | None = None) -> list[SuiteEntry]:
    """A suite by name (``paper``, ``random``, ``paper+random``), or from a scenarios file (which wins).

    ``absorber`` is the one the random scenarios are drawn for (default ``AbsorberParams()``)."""
    if scenarios_file is not None:
        return file_suite(scenarios_file)
    parts = (suite or "paper").split("+")
    out: list[SuiteEntry] = []
    for part in parts:
        if part == "paper":
            out += paper_suite()
        elif part == "random":
            out += random_suite(episodes, seed, absorber=absorber)
        else:
            raise ValueError(f"unknown suite {part!r}: expected 'paper', 'random' or 'paper+random'")
    return out
