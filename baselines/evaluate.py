"""The evaluation harness: every controller on every scenario of a suite -> records (metrics) and traces.

``evaluate(controller_names, suite)`` builds the controllers (``make_controller``), computes the oracle reference
of every scenario (``oracle_reference``), plays every (controller, scenario) episode (``episode.run_episode``),
journals them when asked (``journal``) and returns a ``RunResult`` (``runfiles``). The parts, one job each:

- ``suites``: the scenario suites (paper presets, random draws, files), each entry with its ``env.reset`` seed;
- ``episode``: one episode -> its record (metrics) and trace;
- ``oracle_reference``: the oracle's peak force, the reference of the peak-force ratio (cached);
- ``journal``: the append-only journal of a resumable run;
- ``runfiles``: run files (JSON + npz traces, CSV);
- ``summaries``: the per controller x group tables;
- ``impact_gym.fileio``: atomic writes.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import impact_gym
from impact_gym.scenario import Scenario

from .episode import EpisodeResult, make_env, run_episode
from .journal import EvalJournal, journal_header
from .oracle_reference import _ORACLE_PEAKS, oracle_key
from .runfiles import RunResult, json_safe
from .suites import SuiteEntry
from .track_reference import _TRACK_PEAKS, track_key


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
    from .oracle_realism import RealismOracle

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
    # The track reference: oracle-realism on the controllers' absorber, the same realism draw (the same seed).
    track_env = make_env(control_period_s, **env_kwargs)
    ideal = track_env.unwrapped.config.realism.is_ideal
    envs: dict[str, gym.Env] = {}
    jr: EvalJournal | None = None
    prog = None
    finished = False
    try:
        control_period = float(ref_env.unwrapped.control_period_s)
        if journal is not None:
            header = journal_header(entries, seeds, names, suites_for, control_period, env_kwargs, keep_traces)
            jr = EvalJournal.open(journal, header, resume)
            for p, (n, i) in enumerate(plan):
                done = jr.episodes.get(EvalJournal.key(n, entries[i].name, seeds[i]))
                if done:
                    results[p] = done.pop(0)
            for i, peak in jr.references.items():
                _ORACLE_PEAKS.setdefault(oracle_key(ref_env, entries[i].scenario), peak)
            for i, peak in jr.track_references.items():
                _TRACK_PEAKS.setdefault(track_key(track_env, entries[i].scenario, seeds[i]), peak)
        n_resumed = sum(r is not None for r in results)
        pending = [p for p, r in enumerate(results) if r is None]
        ctrls: dict[str, Any] = {}
        for name in names:
            if name != "oracle" and (name != "oracle-realism" or ideal) and any(plan[p][0] == name for p in pending):
                envs[name] = make_env(control_period_s, **env_kwargs)
                ctrls[name] = make_controller(name, envs[name], trust_model=trust_model)
        oracle_plan = {plan[p][1]: p for p in pending if plan[p][0] == "oracle"}  # entry index -> plan index
        ref_runs = {i for i, e in enumerate(entries)
                    if i in oracle_plan or oracle_key(ref_env, e.scenario) not in _ORACLE_PEAKS}
        track_plan = {} if ideal else {plan[p][1]: p for p in pending if plan[p][0] == "oracle-realism"}
        track_runs = set() if ideal else {i for i, e in enumerate(entries) if i in track_plan
                                          or track_key(track_env, e.scenario, seeds[i]) not in _TRACK_PEAKS}
        prog = _progress(progress, len(pending) + sum(i not in oracle_plan for i in ref_runs)
                         + sum(i not in track_plan for i in track_runs))

        def finish(p: int, res: EpisodeResult) -> None:
            name, i = plan[p]
            ref = _ORACLE_PEAKS[oracle_key(ref_env, entries[i].scenario)]
            track = _TRACK_PEAKS[track_key(track_env, entries[i].scenario, seeds[i])]
            res.record["oracle_peak_force"] = ref
            res.record["peak_force_ratio"] = res.record["peak_force"] / ref
            res.record["track_reference_peak_force"] = track
            res.record["track_peak_force_ratio"] = res.record["peak_force"] / track
            trace = res.trace if keep_traces else None
            if jr is not None:
                jr.add_episode(res.record, trace)
            results[p] = EpisodeResult(res.record, trace)
            if prog is not None:
                prog.update(prog.task_ids[0], advance=1, what=f"{name} on {entries[i].name}")

        # References first: the oracle's peak on every scenario (from the oracle's own run when it is evaluated),
        # then the track reference on every scenario and realism draw (the oracle's peak under ideal).
        if ref_runs:
            oracle = Oracle.from_env(ref_env)
            _warm_up(ref_env, oracle, entries[0].scenario)
        if track_runs:
            realism_oracle = RealismOracle.from_env(track_env)
            _warm_up(track_env, realism_oracle, entries[0].scenario)
        for i, e in enumerate(entries):
            key, tkey = oracle_key(ref_env, e.scenario), track_key(track_env, e.scenario, seeds[i])
            if i in ref_runs:
                res = run_episode(ref_env, oracle, e.scenario, controller_name="oracle", scenario_name=e.name,
                                  group=e.group, seed=seeds[i])
                _ORACLE_PEAKS[key] = res.record["peak_force"]
            if ideal:
                _TRACK_PEAKS.setdefault(tkey, _ORACLE_PEAKS[key])
            if i in track_runs:
                track_res = run_episode(track_env, realism_oracle, e.scenario, controller_name="oracle-realism",
                                        scenario_name=e.name, group=e.group, seed=seeds[i])
                _TRACK_PEAKS[tkey] = track_res.record["peak_force"]
            if jr is not None and i not in jr.references:
                jr.add_reference(i, e.name, _ORACLE_PEAKS[key], _TRACK_PEAKS[tkey])
            if i in oracle_plan:
                finish(oracle_plan[i], res)
            elif i in ref_runs and prog is not None:
                prog.update(prog.task_ids[0], advance=1, what=f"oracle reference {e.name}")
            if i in track_plan:
                finish(track_plan[i], track_res)
            elif i in track_runs and prog is not None:
                prog.update(prog.task_ids[0], advance=1, what=f"track reference {e.name}")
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
        track_env.close()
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
        "realism": json_safe(env_kwargs.get("realism")),
        "wall_time_s": time.perf_counter() - t_start,
        "impact_gym_version": impact_gym.__version__,
    }
    if jr is not None:
        meta["resumed_episodes"] = n_resumed
    return RunResult([r.record for r in done_results], [r.trace for r in done_results], meta)
