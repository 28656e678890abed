"""The episode runner of the evaluation harness and the metrics of one episode.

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
| track_reference_peak_force | ``oracle-realism``'s peak on the same scenario and realism draw [N] (ideal: oracle's) |
| track_peak_force_ratio  | ``peak_force / track_reference_peak_force``: the track's ratio (``baselines.tracks``)  |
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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import impact_gym
from impact_gym.scenario import Scenario, resolve_scenario

HOLD_FRACTION = 0.95
#: The object counts as stopped when its kinetic energy is at most this fraction of the impact energy.
STOPPED_ENERGY_FRACTION = 1e-4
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


@dataclass
class EpisodeResult:
    """One episode: flat metrics (``record``) and per-step arrays (``trace``, fields ``TRACE_FIELDS``)."""

    record: dict[str, Any]
    trace: dict[str, np.ndarray]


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
        "track_reference_peak_force": math.nan,  # filled by ``evaluate`` (``track_reference``)
        "track_peak_force_ratio": math.nan,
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
