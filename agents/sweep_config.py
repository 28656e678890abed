"""The configuration of a multi-seed training sweep (``impact-gym sweep --config FILE``): YAML data, checked.

The file is data (``yaml.safe_load``: no tags that build objects, nothing evaluated)::

    algo: ppo                      # ppo | sac | td3 | tqc
    hyperparams: ppo_small.yml     # base rl-zoo3 file, relative to this file (default: the algo's shipped one)
    timesteps: 200000              # env steps of every run
    n_envs: 8                      # optional: overrides the base file's
    eval_freq: 20000               # env steps between learning-curve evaluations (0: none)
    eval_episodes: 20              # scenarios of each learning-curve evaluation (fixed-seed suite)
    grid:                          # every combination of these values is one configuration
      learning_rate: [0.0003, 0.0001]
      env_kwargs.realism: [ideal, lab]   # a dotted key sets a key inside a mapping of the section
    heldout:                       # every finished run is scored on the held-out suite of each track
      tracks: [ideal, lab, harsh]  # impact_gym.baselines.tracks: a realism profile and 100 fixed scenarios each
      episodes: 100                # the first N scenarios of each track's suite (a prefix, for quick sweeps)

Seeds come from the command line (``--seeds 0-9``, ``0,3,7``, ``0-4,10``): every configuration is trained once
per seed. Errors name the file and the field with what is accepted.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from impact_gym.baselines.tracks import TRACK_EPISODES, TRACKS

from .algos import ALGOS

TRACK_NAMES = tuple(TRACKS)
KEYS = ("algo", "hyperparams", "timesteps", "n_envs", "eval_freq", "eval_episodes", "grid", "heldout")
HELDOUT_KEYS = ("episodes", "tracks")
MAX_RUNS = 10_000


@dataclass(frozen=True)
class Heldout:
    """The held-out suites: the first ``episodes`` scenarios of each track's (``impact_gym.baselines.tracks``)."""

    episodes: int = TRACK_EPISODES
    tracks: tuple[str, ...] = TRACK_NAMES


@dataclass(frozen=True)
class SweepConfig:
    """A checked sweep file (module docstring); ``configurations()`` expands the grid."""

    path: Path
    algo: str
    hyperparams: Path | None
    timesteps: int
    n_envs: int | None = None
    eval_freq: int = 0
    eval_episodes: int = 20
    grid: dict[str, list[Any]] = field(default_factory=dict)
    heldout: Heldout = Heldout()

    def configurations(self) -> dict[str, dict[str, Any]]:
        """``{name: overrides}`` for every combination of the grid (one empty configuration without a grid);
        the name lists the values (``learning_rate=0.0003,n_steps=128``), a safe directory name."""
        keys = list(self.grid)
        out: dict[str, dict[str, Any]] = {}
        for values in itertools.product(*(self.grid[k] for k in keys)):
            overrides = dict(zip(keys, values, strict=True))
            name = ",".join(f"{k}={_token(v)}" for k, v in overrides.items()) or "base"
            out[name] = overrides
        return out


def _token(v: Any) -> str:
    text = v if isinstance(v, str) else json.dumps(v, separators=(",", ":"))
    return "".join(c if c.isalnum() or c in "-_.+=" else "_" for c in text)[:60]


def _int(d: dict[str, Any], key: str, where: str, default: Any, low: int) -> Any:
    v = d.get(key, default)
    if v is None and default is None:
        return None
    if isinstance(v, float) and v.is_integer():
        v = int(v)  # YAML 2e5 is a float
    if not isinstance(v, int) or isinstance(v, bool) or v < low:
        raise ValueError(f"{where}: '{key}' must be an integer >= {low}, got {v!r}")
    return v


def load_sweep_config(path: str | Path) -> SweepConfig:
    """Read and check a sweep file (module docstring); ``ValueError`` naming the file and the field."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep config {path}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"sweep config {path}: not valid YAML: {exc}") from exc
    where = f"sweep config {path}"
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping with keys {list(KEYS)}, got {type(data).__name__}")
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; accepted: {list(KEYS)}")
    algo = data.get("algo", "ppo")
    if algo not in ALGOS:
        raise ValueError(f"{where}: 'algo' must be one of {list(ALGOS)}, got {algo!r}")
    hp = data.get("hyperparams")
    if hp is not None and not isinstance(hp, str):
        raise ValueError(f"{where}: 'hyperparams' must be the path of an rl-zoo3 YAML file, got {hp!r}")
    hp_path = (path.parent / hp) if hp is not None else None
    if hp_path is not None and not hp_path.is_file():
        raise ValueError(f"{where}: 'hyperparams': no such file {hp_path}")
    grid = data.get("grid") or {}
    if not isinstance(grid, dict):
        raise ValueError(f"{where}: 'grid' must map hyperparameter names to lists of values, got {grid!r}")
    for k, v in grid.items():
        if not isinstance(k, str) or not k or not isinstance(v, list) or not v:
            raise ValueError(f"{where}: grid entry {k!r} must be a name with a non-empty list of values, got {v!r}")
    held = data.get("heldout") or {}
    if not isinstance(held, dict) or set(held) - set(HELDOUT_KEYS):
        raise ValueError(f"{where}: 'heldout' must be a mapping with keys {list(HELDOUT_KEYS)}, got {held!r}")
    tracks = held.get("tracks", list(TRACK_NAMES))
    if not isinstance(tracks, list) or not tracks or any(t not in TRACKS for t in tracks):
        raise ValueError(f"{where}: 'heldout.tracks' must be a non-empty list of {list(TRACK_NAMES)}, got {tracks!r}")
    episodes = _int(held, "episodes", f"{where}: heldout", TRACK_EPISODES, 1)
    if episodes > TRACK_EPISODES:
        raise ValueError(f"{where}: heldout: 'episodes' must be an integer in [1, {TRACK_EPISODES}] (a track's "
                         f"suite has {TRACK_EPISODES}), got {episodes}")
    heldout = Heldout(episodes, tuple(tracks))
    cfg = SweepConfig(path=path, algo=algo, hyperparams=hp_path, timesteps=_int(data, "timesteps", where, None, 1),
                      n_envs=_int(data, "n_envs", where, None, 1), eval_freq=_int(data, "eval_freq", where, 0, 0),
                      eval_episodes=_int(data, "eval_episodes", where, 20, 1), grid=dict(grid), heldout=heldout)
    if cfg.timesteps is None:
        raise ValueError(f"{where}: 'timesteps' (env steps of every run, an integer >= 1) is required")
    n = len(cfg.configurations())
    if n > MAX_RUNS:
        raise ValueError(f"{where}: the grid has {n} configurations, at most {MAX_RUNS} accepted")
    return cfg


def parse_seeds(spec: str) -> list[int]:
    """``"0-9"`` -> 0..9, ``"0,3,7"``, ``"0-4,10"``: distinct integers >= 0 in the order given."""
    out: list[int] = []
    try:
        for part in str(spec).split(","):
            part = part.strip()
            lo, sep, hi = part.partition("-")
            a, b = int(lo), int(hi) if sep else int(lo)
            if a < 0 or b < a:
                raise ValueError
            out += [s for s in range(a, b + 1) if s not in out]
    except ValueError:
        raise ValueError(f"--seeds must be integers >= 0 and ranges such as 0-9 or 0,3,7 or 0-4,10, got {spec!r}") \
            from None
    if len(out) > MAX_RUNS:
        raise ValueError(f"--seeds: {len(out)} seeds, at most {MAX_RUNS} accepted")
    return out


def apply_overrides(section: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A copy of an rl-zoo3 section with ``overrides`` set (dotted keys set inside mappings)."""
    out = json.loads(json.dumps(section))  # a deep copy of plain YAML data
    for key, value in overrides.items():
        *parents, leaf = key.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ValueError(f"grid key {key!r}: {p!r} is not a mapping in the hyperparameters")
        node[leaf] = value
    return out
