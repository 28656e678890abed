"""The evaluation harness: episodes -> records (metrics) and traces, suites of scenarios, run files.

``run_episode(env, controller, scenario)`` plays one episode, calling the controller only through its
SB3-style ``predict(obs, state, episode_start, deterministic=True)`` (scripted controllers and SB3 models
alike), and returns an ``EpisodeResult``: a flat ``record`` of metrics and a per-step ``trace``.

Trace (numpy arrays, one row per control-step boundary: row 0 the state at first contact, row k the state
after step k): ``t`` [s], ``force_abs`` (total absorber force ``F_p + F_dist``, Eq. 28), ``force_pneumatic``,
``force_opt`` (the actually optimal force, Eq. 29), ``force_contact`` [N], ``valve_area`` [m^2] (row k: the
opening applied during step k, row 0: 0, closed at the start), ``displacement`` [m], ``velocity`` [m/s],
``acceleration`` [m/s^2], ``equivalent_mass`` [kg] (row k: the controller's identified ``M_eq`` from the
observation of row k, ``memory["equivalent_mass"]``, when it keeps one, else the env's Eq. 36 value on the true
state; ``nan`` where there is none; the record says which: ``equivalent_mass_source``), ``equivalent_mass_true``
[kg] (the env's), ``kinetic_energy`` [J] of the objects and ``reward`` (row k: the reward of step k, row 0: 0).

Record (one episode; SI units):

| key                     | meaning                                                                              |
|-------------------------|--------------------------------------------------------------------------------------|
| controller              | the registry name or model path it was built from                                    |
| privileged              | whether it reads the simulator's hidden state (the oracle)                           |
| scenario, scenario_name | the scenario dict (``Scenario.to_dict``) and its name; ``group`` its scenario group     |
| seed                    | the ``env.reset`` seed of the episode (its realism draws; suites: ``SuiteEntry.seed``) |
| return                  | sum of the env's rewards                                                             |
| peak_force              | largest total force [N] over the episode, at sub-step resolution (env ``peak_force``) |
| oracle_peak_force       | the oracle's peak on the same scenario, absorber and control period, ideal [N]      |
| peak_force_ratio        | ``peak_force / oracle_peak_force`` (1.0: the realisable optimum, facts.md)          |
| max_displacement        | largest stroke used [m]                                                              |
| bottomed_out            | reached the stroke end with more than 2 % of the impact energy                       |
| residual_energy         | kinetic energy left at the end [J]; ``impact_energy`` the scenario's [J]               |
| absorbed_energy         | ``integral F_abs du`` over the trace [J] (trapezoidal; area under force-displacement)  |
| valve_travel            | total variation of the opening [m^2], from the closed start (env ``valve_travel``)   |
| peak_valve_area         | largest opening applied before the object stopped [m^2]                              |
| decision_time_s         | mean wall time of one ``predict`` call [s] (after one untimed warm-up call)         |
| hold_start_s            | start of the hold phase [s] (below), ``nan`` if the force never reaches it           |
| hold_force_spread       | std / mean of ``F_abs`` over the hold phase (0: perfectly flat force)                |
| hold_tracking_error     | RMS of ``F_abs - F_opt`` over the hold phase / mean ``F_opt`` there                  |
| duration_s, n_steps     | simulated time and control steps of the episode; ``terminated``, ``truncated``        |

Hold phase: from the first trace row at which the total force reaches 95 % of the actually optimal force
(``F_abs >= 0.95 F_opt``: the end of the closed build-up phase) to the earliest of: the row at which the objects
have stopped (kinetic energy at most ``STOPPED_ENERGY_FRACTION`` = 1e-4 of the impact energy, velocity below 1 %
of the impact velocity), the last row at which ``F_abs`` is still at least ``RELEASED_FRACTION`` (5 %) of the peak
force (after it, the force has been released for good: a fixed orifice leaves the object creeping with almost
no force once the pressures have equalised, and that tail is no part of holding the force), the episode end.
Its force spread is what "keeping the force constant" means; for a double impact it includes the step up to the
joint force (which the paper's strategy cannot avoid either), so compare it within a scenario.

Suites: ``paper_suite()`` (every ``impact_gym.PRESETS`` entry; groups ``paper-single`` / ``paper-double``),
``random_suite(n, seed)`` (scenario ``i`` is what ``env.reset(seed=seed + i)`` draws from the default
``RandomizationSpec`` for the default absorber's stroke, or ``absorber``'s; groups ``random-single`` /
``random-double``), ``file_suite(path)`` (a JSON list of scenario dicts, each optionally with a ``"name"``, or
preset names; group ``file``). Every entry carries its own ``seed``, the ``env.reset`` seed its episodes are
played with (``evaluate``): the entry's index in its suite (paper, file), or the seed that drew it (random:
``seed + i``, so the episode is exactly what ``env.reset(seed=seed + i)`` gives, realism included). The scenario
itself comes from the reset options, so the seed only decides the realism draws (sensor noise and bias, valve
lag, faults, leakage): different for every entry of a suite, the same on every run.

Run files (``save_run``/``load_run``): ``FILE.json`` holds ``{"meta": ..., "records": [...]}`` and, when traces
are kept, the companion ``FILE.npz`` beside it holds the traces, array ``"{trace_index:05d}/{field}"`` for the
record whose ``trace_index`` it is (``impact_gym.baselines.plots`` reads both).

Atomic writes: every results file (run JSON, its npz, CSV, the CLI's markdown and text tables) is written with
``atomic_write``: to a temporary file in the target's directory, flushed and fsynced, then renamed over the
target (``os.replace``), so an interrupted or crashed run leaves the old file or the new one, never a torn one.
``save_run`` writes the npz before the JSON that names it.

Journal (resumable runs): ``evaluate(..., journal=PATH)`` appends every finished episode to ``PATH`` (the CLI
uses ``journal_path(out)`` = ``FILE.json.partial.jsonl`` beside its output), one JSON object per line, each
line flushed and fsynced before the next episode starts:

- line 1, ``{"type": "header", "format": "impact-gym evaluation journal", "version": 1, ...}``: what the run is
  (``JOURNAL_IDENTITY``: the suite (every entry's name, group, seed and scenario), the controllers and the
  SHA-256 of their model files, the
  per-controller suite restriction, the control period [s], the realism (as ``RealismParams`` fields), the
  other env arguments, whether traces are kept);
- ``{"type": "reference", "index": i, "scenario_name": ..., "oracle_peak_force": ...}``: the oracle reference
  of suite entry ``i`` (so a resumed run does not play the reference episodes again);
- ``{"type": "episode", "record": {...}, "trace_npz": ...}``: one finished episode: its record (before
  ``trace_index``; non-finite floats as JSON ``NaN``/``Infinity``, so they come back exactly) and its trace,
  the bytes of a compressed npz (arrays ``TRACE_FIELDS``) in base64, inside the same line (``null`` without
  traces): record and trace are written together or not at all.

``resume=True`` reloads the journal (a torn last line, cut off mid-write, is dropped), refuses one written for
another run (``ValueError`` naming the fields that differ), takes the episodes it holds, keyed by
(controller, scenario name, seed), and plays only the others; the records come out in the order of an
uninterrupted run and equal its records (up to the wall-time ``decision_time_s``). Without ``resume`` an
existing journal is an error (resume it or delete it). ``evaluate`` leaves the journal in place; whoever writes
the final files removes it afterwards (``remove_journal``; the CLI does so once its outputs are written).
"""

from __future__ import annotations

import base64
import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import tempfile
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding

import impact_gym
from impact_gym.config import DEFAULT_MAX_EPISODE_TIME_S
from impact_gym.physics.params import AbsorberParams
from impact_gym.scenario import PRESETS, RandomizationSpec, Scenario, resolve_scenario

from .passive import STOPPED_ENERGY_FRACTION

HOLD_FRACTION = 0.95
RELEASED_FRACTION = 0.05
TRACE_FIELDS: tuple[str, ...] = (
    "t",
    "force_abs",
    "force_pneumatic",
    "force_opt",
    "force_contact",
    "valve_area",
    "displacement",
    "velocity",
    "acceleration",
    "equivalent_mass",
    "equivalent_mass_true",
    "kinetic_energy",
    "reward",
)
_INFO_FIELDS = {
    "t": "time",
    "force_abs": "force_abs",
    "force_pneumatic": "force_pneumatic",
    "force_opt": "force_opt",
    "force_contact": "force_contact",
    "valve_area": "valve_area",
    "displacement": "displacement",
    "velocity": "velocity",
    "acceleration": "acceleration",
    "equivalent_mass_true": "equivalent_mass",
    "kinetic_energy": "kinetic_energy",
}


@dataclass(frozen=True)
class SuiteEntry:
    """One scenario of a suite: its name, the validated scenario, its group and the ``env.reset`` seed of its
    episodes (realism draws; module docstring). ``seed=None``: ``evaluate`` uses the entry's index in its list."""

    name: str
    scenario: Scenario
    group: str
    seed: int | None = None


@dataclass
class EpisodeResult:
    """One episode: flat metrics (``record``) and per-step arrays (``trace``, fields ``TRACE_FIELDS``)."""

    record: dict[str, Any]
    trace: dict[str, np.ndarray]


@dataclass
class RunResult:
    """Records of many episodes, their traces (same order; ``None`` when not kept) and run metadata."""

    records: list[dict[str, Any]]
    traces: list[dict[str, np.ndarray] | None] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------- suites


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


def read_json_file(path: Path, what: str) -> Any:
    """A JSON file's content; ``ValueError`` naming ``what``, the path and where the JSON breaks."""
    if not path.is_file():
        raise ValueError(f"{what} {path}: no such file")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what} {path}: not valid JSON: {exc.msg} at line {exc.lineno} column "
                         f"{exc.colno}") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {path}: not a text (UTF-8) file: {exc}") from exc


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
    dup = sorted({n for n in names if names.count(n) > 1})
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


# --------------------------------------------------------------------------------------------- episodes


def make_env(control_period_s: float | None = None, **env_kwargs: Any) -> gym.Env:
    """The single env for evaluation (``gym.make``), with an optional control period [s]."""
    if control_period_s is not None:
        env_kwargs["control_period_s"] = control_period_s
    return gym.make(impact_gym.ENV_ID, **env_kwargs)


def _controller_memory(controller: Any) -> dict[str, Any]:
    # Scripted controllers (``impact_gym.baselines.base.Controller``) keep one memory dict per sub-env; the harness
    # reads sub-env 0's (read-only) for the identified equivalent mass. SB3 models have none.
    memory = getattr(controller, "memory", None)
    return memory(0) if callable(memory) else {}


def hold_phase_metrics(trace: dict[str, np.ndarray], impact_energy_j: float) -> tuple[float, float, float]:
    """``(hold_start_s, hold_force_spread, hold_tracking_error)`` of a trace (definitions: module docstring)."""
    f = trace["force_abs"]
    f_opt = trace["force_opt"]
    reached = np.flatnonzero((f >= HOLD_FRACTION * f_opt) & (f > 0.0))
    if reached.size == 0:
        return math.nan, math.nan, math.nan
    k = int(reached[0])
    stopped = np.flatnonzero(trace["kinetic_energy"][k:] <= STOPPED_ENERGY_FRACTION * impact_energy_j)
    end = k + int(stopped[0]) + 1 if stopped.size else len(f)
    carrying = np.flatnonzero(f >= RELEASED_FRACTION * float(np.max(f)))
    end = max(min(end, int(carrying[-1]) + 1), k + 1)
    seg, seg_opt = f[k:end], f_opt[k:end]
    mean = float(np.mean(seg))
    spread = float(np.std(seg) / mean) if mean > 0.0 else math.nan
    mean_opt = float(np.mean(seg_opt))
    err = float(np.sqrt(np.mean((seg - seg_opt) ** 2)) / mean_opt) if mean_opt > 0.0 else math.nan
    return float(trace["t"][k]), spread, err


def absorbed_energy_j(trace: dict[str, np.ndarray]) -> float:
    """``integral F_abs du`` [J] over the trace (trapezoidal rule)."""
    f, u = trace["force_abs"], trace["displacement"]
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(u)))


def run_episode(
    env: gym.Env,
    controller: Any,
    scenario: str | dict[str, Any] | Scenario,
    *,
    controller_name: str | None = None,
    scenario_name: str | None = None,
    group: str = "",
    oracle_peak_force: float | None = None,
    seed: int | None = 0,
) -> EpisodeResult:
    """One episode of ``controller`` on ``scenario`` in ``env`` (see the module docstring for the outputs).

    ``oracle_peak_force`` [N] gives ``peak_force_ratio``; when ``None`` it is ``nan`` (``evaluate`` fills it).
    ``seed`` is the ``env.reset`` seed: the scenario comes from the reset options, so it only decides the
    realism draws of a realism env (give every episode of a suite its own: ``SuiteEntry.seed``).
    """
    sc = resolve_scenario(scenario)
    if scenario_name is None:
        scenario_name = scenario if isinstance(scenario, str) else "scenario"
    if hasattr(controller, "reset"):
        controller.reset()
    obs, info = env.reset(seed=seed, options={"scenario": sc})
    rows: list[dict[str, float]] = []
    m_eq: list[float] = []
    rewards: list[float] = [0.0]
    own_mass = True
    episode_start = np.ones((1,), dtype=bool)
    decision_s = 0.0
    n_decisions = 0
    state = None
    terminated = truncated = False
    while True:
        rows.append({k: float(info[v]) for k, v in _INFO_FIELDS.items()})
        if terminated or truncated:
            m_eq.append(math.nan)
            break
        t0 = time.perf_counter()
        action, state = controller.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        decision_s += time.perf_counter() - t0
        n_decisions += 1
        episode_start = np.zeros((1,), dtype=bool)
        memory = _controller_memory(controller)
        if "equivalent_mass" in memory:
            m_eq.append(float(memory["equivalent_mass"]))
        else:
            own_mass = False
            m_eq.append(math.nan)
        action = np.asarray(action, dtype=np.float32).reshape(env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
    trace = {k: np.array([r[k] for r in rows]) for k in _INFO_FIELDS}
    trace["equivalent_mass"] = np.array(m_eq) if own_mass else trace["equivalent_mass_true"].copy()
    trace["reward"] = np.array(rewards)
    trace = {k: trace[k] for k in TRACE_FIELDS}
    hold_start, spread, track_err = hold_phase_metrics(trace, float(info["impact_energy"]))
    moving = trace["velocity"][:-1] > 0.0  # rows at which the object still moved into the absorber
    opened = trace["valve_area"][1:][moving]
    peak = float(info["peak_force"])
    name = controller_name or getattr(controller, "name", type(controller).__name__)
    record: dict[str, Any] = {
        "controller": name,
        "privileged": bool(getattr(controller, "privileged", False)),
        "scenario_name": scenario_name,
        "group": group,
        "scenario": sc.to_dict(),
        "seed": seed,
        "return": float(np.sum(rewards)),
        "peak_force": peak,
        "oracle_peak_force": math.nan if oracle_peak_force is None else float(oracle_peak_force),
        "peak_force_ratio": math.nan if oracle_peak_force is None else peak / float(oracle_peak_force),
        "max_displacement": float(info["max_displacement"]),
        "bottomed_out": bool(info["bottomed_out"]),
        "residual_energy": float(info["residual_energy"]),
        "impact_energy": float(info["impact_energy"]),
        "absorbed_energy": absorbed_energy_j(trace),
        "valve_travel": float(info["valve_travel"]),
        "peak_valve_area": float(opened.max()) if opened.size else 0.0,
        "decision_time_s": decision_s / max(n_decisions, 1),
        "hold_start_s": hold_start,
        "hold_force_spread": spread,
        "hold_tracking_error": track_err,
        "duration_s": float(trace["t"][-1]),
        "n_steps": n_decisions,
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "equivalent_mass_source": "controller" if own_mass else "env",
        "control_period_s": float(env.unwrapped.control_period_s),
    }
    return EpisodeResult(record, trace)


# --------------------------------------------------------------------------------------------- oracle cache

_ORACLE_PEAKS: dict[str, float] = {}


def _oracle_key(env: gym.Env, scenario: Scenario) -> str:
    """Cache key of the oracle's peak: everything of the env's config that can change it, and the scenario."""
    cfg = env.unwrapped.config
    return json.dumps(
        [dataclasses.asdict(cfg.absorber), cfg.control_period_s, cfg.max_episode_time_s,
         dataclasses.asdict(cfg.realism), scenario.to_dict()],
        sort_keys=True,
    )


def ideal_env_like(env: gym.Env) -> gym.Env:
    """A new env with ``env``'s settings (absorber, control period, time limit, ...) but no realism."""
    cfg = env.unwrapped.config
    return gym.make(impact_gym.ENV_ID, absorber=cfg.absorber, control_period_s=cfg.control_period_s,
                    max_episode_time_s=cfg.max_episode_time_s, randomization=cfg.randomization, reward=cfg.reward,
                    scenario=cfg.scenario)


def oracle_peak_force(scenario: str | dict[str, Any] | Scenario, control_period_s: float | None = None,
                      env: gym.Env | None = None) -> float:
    """The oracle's peak force [N] on ``scenario``: the reference of ``peak_force_ratio``.

    Computed on the ideal absorber with ``env``'s settings (a realism env is not used: an ideal copy,
    ``ideal_env_like``, is), or on a default env with ``control_period_s`` when no env is given. Cached per
    absorber, control period, time limit and scenario.
    """
    from .oracle import Oracle

    sc = resolve_scenario(scenario)
    if env is None:
        ref, own = make_env(control_period_s), True
    elif env.unwrapped.config.realism.is_ideal:
        ref, own = env, False
    else:
        ref, own = ideal_env_like(env), True
    try:
        key = _oracle_key(ref, sc)
        if key not in _ORACLE_PEAKS:
            res = run_episode(ref, Oracle.from_env(ref), sc, controller_name="oracle")
            _ORACLE_PEAKS[key] = res.record["peak_force"]
        return _ORACLE_PEAKS[key]
    finally:
        if own:
            ref.close()


# --------------------------------------------------------------------------------------------- atomic files, journal


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kwargs: Any) -> Iterator[Any]:
    """``with atomic_write(path) as fh: ...``: write ``path`` all at once or not at all.

    ``fh`` is a temporary file in ``path``'s directory (created with it); on a clean exit it is flushed, fsynced
    and renamed over ``path`` (``os.replace``: atomic on POSIX), on any exception (``KeyboardInterrupt`` too) it
    is removed and ``path`` is left as it was. ``mode`` ``"w"`` (text, ``open_kwargs`` as for ``open``) or
    ``"wb"``. The file gets the usual permissions (``0o666`` less the umask), not ``mkstemp``'s ``0o600``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_UMASK)
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def _fsync_dir(directory: Path) -> None:
    # Make a rename or a new file durable (best effort: not every platform or file system allows it).
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


JOURNAL_SUFFIX = ".partial.jsonl"
JOURNAL_FORMAT = "impact-gym evaluation journal"
JOURNAL_VERSION = 1
#: Header fields that must match for ``evaluate(..., resume=True)`` to take a journal's episodes.
JOURNAL_IDENTITY: tuple[str, ...] = ("suite", "controllers", "model_files", "suites_for", "control_period_s",
                                     "realism", "env_kwargs", "keep_traces")


def journal_path(out: str | Path) -> Path:
    """The journal of a run written to ``out`` (``FILE.json`` -> ``FILE.json.partial.jsonl``, beside it)."""
    out = Path(out)
    return out.with_name(out.name + JOURNAL_SUFFIX)


def remove_journal(path: str | Path) -> None:
    """Delete a journal once the final files are written (no error if there is none)."""
    Path(path).unlink(missing_ok=True)


def _json_default(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return dataclasses.asdict(x)
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (set, frozenset)):
        return sorted(x, key=repr)
    return repr(x)


def _jsonable(x: Any) -> Any:
    """``x`` as it comes back from JSON (tuples to lists, dataclasses to dicts), for comparing headers."""
    return json.loads(json.dumps(x, default=_json_default))


def _model_fingerprints(names: Sequence[str]) -> dict[str, str]:
    """SHA-256 of the model file behind each controller that is one (a path or a shipped agent), so a journal is
    not resumed with a policy that training has overwritten since."""
    import hashlib

    from .controllers import PRETRAINED, SCRIPTED

    out = {}
    for name in names:
        if name in SCRIPTED:
            continue
        path = PRETRAINED.get(name, Path(name))
        path = path / "model.zip" if path.is_dir() else path
        out[name] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "missing"
    return out


def _journal_header(entries: Sequence[SuiteEntry], seeds: Sequence[int], names: Sequence[str],
                    suites_for: dict[str, set[str]] | None, control_period_s: float, env_kwargs: dict[str, Any],
                    keep_traces: bool) -> dict[str, Any]:
    from impact_gym.realism import RealismParams

    identity = {
        "suite": [{"name": e.name, "group": e.group, "seed": s, "scenario": e.scenario.to_dict()}
                  for e, s in zip(entries, seeds, strict=True)],
        "controllers": list(names),
        "model_files": _model_fingerprints(names),
        "suites_for": None if suites_for is None else {k: sorted(v) for k, v in sorted(suites_for.items())},
        "control_period_s": float(control_period_s),
        "realism": dataclasses.asdict(RealismParams.from_any(env_kwargs.get("realism"))),
        "env_kwargs": {k: v for k, v in sorted(env_kwargs.items()) if k != "realism"},
        "keep_traces": bool(keep_traces),
    }
    return _jsonable({"type": "header", "format": JOURNAL_FORMAT, "version": JOURNAL_VERSION, **identity})


def _encode_trace(trace: dict[str, np.ndarray]) -> str:
    buf = io.BytesIO()
    np.savez_compressed(buf, **trace)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _decode_trace(text: str) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(base64.b64decode(text))) as z:
        return {k: z[k] for k in z.files}


def _short(x: Any, n: int = 160) -> str:
    text = json.dumps(x)
    return text if len(text) <= n else text[: n - 3] + "..."


class EvalJournal:
    """The append-only journal of one ``evaluate`` run (module docstring: format). ``open`` it, then
    ``add_reference`` / ``add_episode``; ``episodes`` and ``references`` hold what a resumed journal had."""

    def __init__(self, path: Path, episodes: dict[tuple[str, str, Any], list[EpisodeResult]],
                 references: dict[int, float]) -> None:
        self.path = path
        self.episodes = episodes
        self.references = references
        self.n_loaded = sum(len(v) for v in episodes.values())
        self.n_written = 0
        self._fh = path.open("a", encoding="utf-8")

    @staticmethod
    def key(controller: str, scenario_name: str, seed: Any) -> tuple[str, str, Any]:
        return (controller, scenario_name, seed)

    @classmethod
    def open(cls, path: str | Path, header: dict[str, Any], resume: bool) -> EvalJournal:
        """A new journal (writes ``header``), or with ``resume`` the existing one at ``path`` (checked against
        ``header``; none there: a new one). An existing journal without ``resume`` is a ``ValueError``."""
        path = Path(path)
        if path.exists():
            if not resume:
                raise ValueError(
                    f"journal {path} exists: an interrupted run of this output left it (finished episodes "
                    "inside): pass --resume (evaluate(..., resume=True)) to finish that run, or delete the file "
                    "to start over")
            return cls._load(path, header)
        with atomic_write(path, encoding="utf-8") as fh:
            fh.write(json.dumps(header) + "\n")
        return cls(path, {}, {})

    @classmethod
    def _load(cls, path: Path, header: dict[str, Any]) -> EvalJournal:
        data = path.read_bytes()
        end = data.rfind(b"\n") + 1  # complete lines only: a last line cut off mid-write is dropped
        lines = data[:end].decode("utf-8", errors="replace").splitlines()
        restart = "delete it to start over"
        try:
            stored = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            stored = None
        if not isinstance(stored, dict) or stored.get("format") != JOURNAL_FORMAT:
            raise ValueError(f"journal {path}: not an impact-gym evaluation journal (no header line): {restart}")
        if stored.get("version") != JOURNAL_VERSION:
            raise ValueError(f"journal {path}: format version {stored.get('version')!r}, this impact-gym writes "
                             f"{JOURNAL_VERSION}: {restart}")
        diff = [k for k in JOURNAL_IDENTITY if stored.get(k) != header[k]]
        if diff:
            def show(k: str, h: dict[str, Any]) -> str:
                v = h.get(k)
                return _short([e["name"] for e in v] if k == "suite" and isinstance(v, list) else v)

            details = "; ".join(f"{k}: journal {show(k, stored)}, now {show(k, header)}" for k in diff)
            raise ValueError(f"journal {path} was written for a different run ({', '.join(diff)} differ: "
                             f"{details}): resume with the same suite, controllers, control period and realism, "
                             f"or {restart}")
        episodes: dict[tuple[str, str, Any], list[EpisodeResult]] = {}
        references: dict[int, float] = {}
        for n, line in enumerate(lines[1:], start=2):
            try:
                obj = json.loads(line)
                kind = obj["type"]
                if kind == "reference":
                    references[int(obj["index"])] = float(obj["oracle_peak_force"])
                elif kind == "episode":
                    rec = obj["record"]
                    tr = _decode_trace(obj["trace_npz"]) if obj.get("trace_npz") is not None else None
                    k = cls.key(rec["controller"], rec["scenario_name"], rec["seed"])
                    episodes.setdefault(k, []).append(EpisodeResult(rec, tr))
                else:
                    raise ValueError(f"unknown line type {kind!r}")
            except (ValueError, KeyError, TypeError, OSError) as exc:
                raise ValueError(f"journal {path}: line {n} is corrupt ({exc}): {restart}") from exc
        if end < len(data):
            os.truncate(path, end)
        return cls(path, episodes, references)

    def _append(self, obj: dict[str, Any]) -> None:
        self._fh.write(json.dumps(obj, default=_json_default) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def add_reference(self, index: int, scenario_name: str, peak_force: float) -> None:
        self._append({"type": "reference", "index": index, "scenario_name": scenario_name,
                      "oracle_peak_force": float(peak_force)})
        self.references[index] = float(peak_force)

    def add_episode(self, record: dict[str, Any], trace: dict[str, np.ndarray] | None) -> None:
        self._append({"type": "episode", "record": record,
                      "trace_npz": None if trace is None else _encode_trace(trace)})
        self.n_written += 1

    def close(self, discard_if_empty: bool = False) -> None:
        """Close; with ``discard_if_empty`` delete a journal that holds nothing but its header (a run that
        failed before its first result leaves nothing to resume)."""
        self._fh.close()
        if discard_if_empty and self.n_loaded == 0 and not self.references and self.n_written == 0:
            remove_journal(self.path)


# --------------------------------------------------------------------------------------------- evaluate


def _warm_up(env: gym.Env, controller: Any, scenario: Scenario) -> None:
    """One untimed ``predict`` (compiles or loads the numba functions), then a clean controller."""
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    controller.predict(obs, state=None, episode_start=np.ones((1,), dtype=bool), deterministic=True)
    if hasattr(controller, "reset"):
        controller.reset()


def _progress(enabled: bool, total: int):
    if not enabled:
        return None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TextColumn("{task.fields[what]}"), transient=False)
    prog.start()
    prog.add_task("evaluating", total=total, what="")
    return prog


def evaluate(
    controller_names: Sequence[str],
    scenarios: Iterable[SuiteEntry] | Sequence[SuiteEntry],
    *,
    control_period_s: float | None = None,
    progress: bool = True,
    keep_traces: bool = True,
    suites_for: dict[str, set[str]] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    journal: str | Path | None = None,
    resume: bool = False,
    trust_model: bool = False,
) -> RunResult:
    """Every controller on every scenario; records with the oracle's peak ratio (oracle run once per scenario).

    ``env_kwargs`` go to ``gym.make`` (e.g. ``{"realism": "harsh"}``); the oracle is always evaluated on the
    ideal absorber (it is the reference). ``suites_for`` optionally restricts a controller to some scenario
    groups (``{"eppc-optimal": {"paper-single", ...}}``); controllers are built with
    ``impact_gym.baselines.controllers.make_controller`` (names or model paths), all of them before the first episode
    (a bad name fails at once).

    Seeds: every episode of an entry is reset with the entry's ``seed`` (its index in ``scenarios`` when it has
    none): the suites give every entry its own (``paper_suite``, ``file_suite``: its index there;
    ``random_suite``: the seed that drew it, module docstring). The scenario comes from the reset options, so the
    seed only decides the realism draws: under realism every entry gets its own sensor noise, biases, valve lag,
    faults and leakage, and every controller meets the same ones on the same entry.

    ``journal``: append every finished episode (and oracle reference) to this file, fsynced per episode;
    ``resume``: take the episodes an earlier, interrupted run with the same arguments left there and play only
    the rest (module docstring, "Journal"; ``meta["resumed_episodes"]`` counts them). The journal is left in
    place (``remove_journal`` once the results are saved). ``trust_model``: model files may hold pickled content
    (``make_controller``; ``docs/security.md``).
    """
    from .controllers import make_controller
    from .oracle import Oracle

    entries = list(scenarios)
    if not entries:
        raise ValueError("evaluate: no scenarios")
    names = list(dict.fromkeys(controller_names))
    if not names:
        raise ValueError("evaluate: no controllers")
    env_kwargs = dict(env_kwargs or {})
    seeds = [e.seed if e.seed is not None else i for i, e in enumerate(entries)]
    # The plan, in the order of the records: (controller, entry index).
    plan = [(n, i) for n in names for i, e in enumerate(entries) if suites_for is None or n not in suites_for
            or e.group in suites_for[n]]
    results: list[EpisodeResult | None] = [None] * len(plan)
    t_start = time.perf_counter()
    # The reference is the realisable optimum of the scenario itself: the oracle always runs on the ideal
    # absorber (no realism), so under realism the ratios show what the sensors, valve and faults cost.
    ref_env = make_env(control_period_s, **{k: v for k, v in env_kwargs.items() if k != "realism"})
    envs: dict[str, gym.Env] = {}
    jr: EvalJournal | None = None
    prog = None
    finished = False
    try:
        control_period = float(ref_env.unwrapped.control_period_s)
        if journal is not None:
            header = _journal_header(entries, seeds, names, suites_for, control_period, env_kwargs, keep_traces)
            jr = EvalJournal.open(journal, header, resume)
            for p, (n, i) in enumerate(plan):
                done = jr.episodes.get(EvalJournal.key(n, entries[i].name, seeds[i]))
                if done:
                    results[p] = done.pop(0)
            for i, peak in jr.references.items():
                _ORACLE_PEAKS.setdefault(_oracle_key(ref_env, entries[i].scenario), peak)
        n_resumed = sum(r is not None for r in results)
        pending = [p for p, r in enumerate(results) if r is None]
        ctrls: dict[str, Any] = {}
        for name in names:
            if name != "oracle" and any(plan[p][0] == name for p in pending):
                envs[name] = make_env(control_period_s, **env_kwargs)
                ctrls[name] = make_controller(name, envs[name], trust_model=trust_model)
        oracle_plan = {plan[p][1]: p for p in pending if plan[p][0] == "oracle"}  # entry index -> plan index
        ref_runs = {i for i, e in enumerate(entries)
                    if i in oracle_plan or _oracle_key(ref_env, e.scenario) not in _ORACLE_PEAKS}
        prog = _progress(progress, len(pending) + sum(i not in oracle_plan for i in ref_runs))

        def finish(p: int, res: EpisodeResult) -> None:
            name, i = plan[p]
            ref = _ORACLE_PEAKS[_oracle_key(ref_env, entries[i].scenario)]
            res.record["oracle_peak_force"] = ref
            res.record["peak_force_ratio"] = res.record["peak_force"] / ref
            trace = res.trace if keep_traces else None
            if jr is not None:
                jr.add_episode(res.record, trace)
            results[p] = EpisodeResult(res.record, trace)
            if prog is not None:
                prog.update(prog.task_ids[0], advance=1, what=f"{name} on {entries[i].name}")

        # References first: the oracle's peak on every scenario (from the oracle's own run when it is evaluated).
        if ref_runs:
            oracle = Oracle.from_env(ref_env)
            _warm_up(ref_env, oracle, entries[0].scenario)
        for i, e in enumerate(entries):
            key = _oracle_key(ref_env, e.scenario)
            if i in ref_runs:
                res = run_episode(ref_env, oracle, e.scenario, controller_name="oracle", scenario_name=e.name,
                                  group=e.group, seed=seeds[i])
                _ORACLE_PEAKS[key] = res.record["peak_force"]
            if jr is not None and i not in jr.references:
                jr.add_reference(i, e.name, _ORACLE_PEAKS[key])
            if i in oracle_plan:
                finish(oracle_plan[i], res)
            elif i in ref_runs and prog is not None:
                prog.update(prog.task_ids[0], advance=1, what=f"oracle reference {e.name}")
        for name, ctrl in ctrls.items():
            env = envs[name]
            _warm_up(env, ctrl, entries[0].scenario)
            for p in pending:
                n, i = plan[p]
                if n != name:
                    continue
                e = entries[i]
                finish(p, run_episode(env, ctrl, e.scenario, controller_name=name, scenario_name=e.name,
                                      group=e.group, seed=seeds[i]))
            envs.pop(name).close()
        finished = True
    finally:
        for env in envs.values():
            env.close()
        ref_env.close()
        if prog is not None:
            prog.stop()
        if jr is not None:
            jr.close(discard_if_empty=not finished)
    done_results = [r for r in results if r is not None]
    assert len(done_results) == len(plan)
    meta = {
        "controllers": names,
        "scenarios": [e.name for e in entries],
        "control_period_s": control_period,
        "realism": _json_safe(env_kwargs.get("realism")),
        "wall_time_s": time.perf_counter() - t_start,
        "impact_gym_version": impact_gym.__version__,
    }
    if jr is not None:
        meta["resumed_episodes"] = n_resumed
    return RunResult([r.record for r in done_results], [r.trace for r in done_results], meta)


# --------------------------------------------------------------------------------------------- run files

CSV_EXCLUDE = ("scenario",)


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return _json_safe(x.item())
    return x


def companion_npz(json_path: str | Path) -> Path:
    """The traces file beside a run JSON: same name, ``.npz``."""
    return Path(json_path).with_suffix(".npz")


def save_run(run: RunResult, json_path: str | Path) -> Path | None:
    """Write ``run`` to ``json_path`` (+ the traces to ``companion_npz(json_path)``); returns the npz path.

    Both files are written atomically (``atomic_write``), the npz first."""
    json_path = Path(json_path)
    records = []
    arrays: dict[str, np.ndarray] = {}
    for i, (rec, tr) in enumerate(zip(run.records, run.traces or [None] * len(run.records), strict=False)):
        rec = dict(rec)
        if tr is not None:
            rec["trace_index"] = i
            for k, v in tr.items():
                arrays[f"{i:05d}/{k}"] = np.asarray(v)
        records.append(rec)
    npz = None
    if arrays:
        npz = companion_npz(json_path)
        with atomic_write(npz, "wb") as fh:  # the traces first: the JSON names them
            np.savez_compressed(fh, **arrays)
        meta = {**run.meta, "traces": npz.name}
    else:
        meta = dict(run.meta)
    with atomic_write(json_path) as fh:
        fh.write(json.dumps(_json_safe({"meta": meta, "records": records}), indent=1))
    return npz


def load_run(json_path: str | Path, traces: bool = True) -> RunResult:
    """Read a run JSON (and its companion ``.npz`` traces when ``traces``); clear errors for missing files."""
    json_path = Path(json_path)
    data = read_json_file(json_path, "run file")
    if not isinstance(data, dict) or "records" not in data:
        raise ValueError(f"run file {json_path}: expected an object with 'records' (written by impact-gym eval)")
    records = data["records"]
    out: list[dict[str, np.ndarray] | None] = [None] * len(records)
    if traces:
        npz = companion_npz(json_path)
        if not npz.is_file():
            raise ValueError(f"run file {json_path}: its traces file {npz} is missing (eval/compare write it beside "
                             "the JSON)")
        with np.load(npz) as z:
            for i, rec in enumerate(records):
                idx = rec.get("trace_index")
                if idx is None:
                    continue
                out[i] = {k: z[f"{idx:05d}/{k}"] for k in TRACE_FIELDS if f"{idx:05d}/{k}" in z}
    return RunResult(records, out, data.get("meta", {}))


def flat_record(rec: dict[str, Any]) -> dict[str, Any]:
    """A record for CSV: the scenario dict flattened to ``scenario.<key>`` columns."""
    out = {k: v for k, v in rec.items() if k not in CSV_EXCLUDE}
    for k, v in (rec.get("scenario") or {}).items():
        out[f"scenario.{k}"] = v
    return out


def save_csv(records: Sequence[dict[str, Any]], csv_path: str | Path) -> None:
    """One CSV row per record (``flat_record``), written atomically (``atomic_write``)."""
    rows = [flat_record(r) for r in records]
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    with atomic_write(csv_path, newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})


# --------------------------------------------------------------------------------------------- summaries

SUMMARY_COLUMNS: tuple[tuple[str, str], ...] = (
    ("controller", "controller"),
    ("group", "scenarios"),
    ("n", "n"),
    ("peak_ratio_mean", "peak / oracle (mean)"),
    ("peak_ratio_max", "peak / oracle (max)"),
    ("peak_force_mean", "peak force [N] (mean)"),
    ("bottom_outs", "bottom-outs"),
    ("return_mean", "return (mean)"),
    ("hold_spread_mean", "hold force spread (mean)"),
    ("residual_energy_mean", "residual energy [J] (mean)"),
    ("decision_time_us", "decision time [us]"),
)


def summarize(records: Sequence[dict[str, Any]], groups: str = "group") -> list[dict[str, Any]]:
    """Per controller x scenario group (and per controller over all): means, maxima and counts."""
    def nanmean(xs: list[float]) -> float:
        a = np.array([x for x in xs if x is not None], dtype=float)
        a = a[np.isfinite(a)]
        return float(a.mean()) if a.size else math.nan

    def nanmax(xs: list[float]) -> float:
        a = np.array([x for x in xs if x is not None], dtype=float)
        a = a[np.isfinite(a)]
        return float(a.max()) if a.size else math.nan

    controllers = list(dict.fromkeys(r["controller"] for r in records))
    group_names = list(dict.fromkeys(r[groups] for r in records))
    out = []
    for c in controllers:
        mine = [r for r in records if r["controller"] == c]
        for g in [*group_names, "all"]:
            rs = mine if g == "all" else [r for r in mine if r[groups] == g]
            if not rs or (g == "all" and len({r[groups] for r in mine}) < 2):
                continue
            out.append({
                "controller": c,
                "group": g,
                "n": len(rs),
                "peak_ratio_mean": nanmean([r["peak_force_ratio"] for r in rs]),
                "peak_ratio_max": nanmax([r["peak_force_ratio"] for r in rs]),
                "peak_force_mean": nanmean([r["peak_force"] for r in rs]),
                "bottom_outs": int(sum(bool(r["bottomed_out"]) for r in rs)),
                "return_mean": nanmean([r["return"] for r in rs]),
                "hold_spread_mean": nanmean([r["hold_force_spread"] for r in rs]),
                "residual_energy_mean": nanmean([r["residual_energy"] for r in rs]),
                "decision_time_us": nanmean([r["decision_time_s"] for r in rs]) * 1e6,
            })
    return out


def _fmt(key: str, v: Any) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if key.startswith("peak_ratio") or key == "hold_spread_mean":
        return f"{v:.3f}"
    if key in ("peak_force_mean", "decision_time_us"):
        return f"{v:.0f}" if v >= 100 else f"{v:.1f}"
    return f"{v:.3f}" if abs(v) < 100 else f"{v:.0f}"


def summary_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The summary as a GitHub markdown table."""
    head = "| " + " | ".join(t for _, t in SUMMARY_COLUMNS) + " |"
    sep = "|" + "|".join("---" if k in ("controller", "group") else "---:" for k, _ in SUMMARY_COLUMNS) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(k, r[k]) for k, _ in SUMMARY_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def summary_table(rows: Sequence[dict[str, Any]], title: str = "impact-gym evaluation"):
    """The summary as a ``rich.table.Table``."""
    from rich.table import Table

    table = Table(title=title)
    for k, t in SUMMARY_COLUMNS:
        table.add_column(t, justify="left" if k in ("controller", "group") else "right")
    last = None
    for r in rows:
        if last is not None and r["controller"] != last:
            table.add_section()
        last = r["controller"]
        table.add_row(*[_fmt(k, r[k]) for k, _ in SUMMARY_COLUMNS])
    return table
