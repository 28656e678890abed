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
- ``episode_tasks``, ``parallel``: an episode as a picklable task, and where the tasks run (this process, a
  local process pool, Ray), results in the plan's order (``evaluate(..., workers=N, ray=ADDRESS)``;
  ``docs/scale.md``);
- ``impact_gym.fileio``: atomic writes.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import impact_gym

from .episode import EpisodeResult, make_env
from .episode_tasks import EpisodeRunner, EpisodeSpec, check_controller, play
from .journal import EvalJournal, journal_header
from .oracle_reference import _ORACLE_PEAKS, oracle_key
from .runfiles import RunResult, json_safe
from .suites import SuiteEntry
from .track_reference import _TRACK_PEAKS, track_key


def progress_bar(enabled: bool, total: int, description: str = "evaluating"):
    """A started ``rich`` progress bar of ``total`` steps (``None`` when not ``enabled``); ``stop()`` it."""
    if not enabled:
        return None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TextColumn("{task.fields[what]}"), transient=False)
    prog.start()
    prog.add_task(description, total=total, what="")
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
    workers: int | None = 1,
    ray: str | None = None,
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

    ``journal``: append every finished episode (and oracle reference) to this file, flushed per episode;
    ``resume``: take the episodes an earlier, interrupted run with the same arguments left there and play only
    the rest (module docstring, "Journal"; ``meta["resumed_episodes"]`` counts them). The journal is left in
    place (``remove_journal`` once the results are saved). ``trust_model``: model files may hold pickled content
    (``make_controller``; ``docs/security.md``).

    ``workers``: episodes spread over that many local processes (``None``: one per core; 1: in this process),
    ``ray``: as Ray tasks (``"local"`` or a cluster address; ``impact_gym.baselines.parallel``). Every episode
    and every reference run is an ``EpisodeSpec`` played to the same record and trace wherever it runs; the
    results are journalled as they arrive and returned in the plan's order, so the run is the serial run
    (``docs/scale.md``). In this process the controllers are built up front (a bad name fails at once); for
    workers only checked (``check_controller``) and built in each worker.
    """
    from .controllers import make_controller
    from .parallel import SerialBackend, check_workers, make_backend, ordered_map

    entries = list(scenarios)
    if not entries:
        raise ValueError("evaluate: no scenarios")
    names = list(dict.fromkeys(controller_names))
    if not names:
        raise ValueError("evaluate: no controllers")
    env_kwargs = dict(env_kwargs or {})
    if workers is not None:
        check_workers(workers)
    seeds = [e.seed if e.seed is not None else i for i, e in enumerate(entries)]
    # The plan, in the order of the records: (controller, entry index).
    plan = [(n, i) for n in names for i, e in enumerate(entries) if suites_for is None or n not in suites_for
            or e.group in suites_for[n]]
    results: list[EpisodeResult | None] = [None] * len(plan)
    t_start = time.perf_counter()
    # The reference is the realisable optimum of the scenario itself: the oracle always runs on the ideal
    # absorber (no realism), so under realism the ratios show what the sensors, valve and faults cost.
    ideal_kwargs = {k: v for k, v in env_kwargs.items() if k != "realism"}
    ref_env = make_env(control_period_s, **ideal_kwargs)
    # The track reference: oracle-realism on the controllers' absorber, the same realism draw (the same seed).
    track_env = make_env(control_period_s, **env_kwargs)
    ideal = track_env.unwrapped.config.realism.is_ideal
    runner = EpisodeRunner()
    backend = None
    jr: EvalJournal | None = None
    prog = None
    finished = False

    def spec(name: str, i: int, kwargs: dict[str, Any]) -> EpisodeSpec:
        e = entries[i]
        return EpisodeSpec(name, e.scenario.to_dict(), e.name, e.group, seeds[i], control_period_s, kwargs,
                           keep_traces, trust_model)

    def keys(i: int) -> tuple[str, str]:
        return oracle_key(ref_env, entries[i].scenario), track_key(track_env, entries[i].scenario, seeds[i])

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
                _ORACLE_PEAKS.setdefault(keys(i)[0], peak)
            for i, peak in jr.track_references.items():
                _TRACK_PEAKS.setdefault(keys(i)[1], peak)
        n_resumed = sum(r is not None for r in results)
        pending = [p for p, r in enumerate(results) if r is None]
        # The references, each a kind of run: (controller, its env, cache, key index). The oracle's own episodes
        # are its reference runs (ideal absorber); so are oracle-realism's under realism (under ideal the track
        # reference is the oracle's peak and oracle-realism an ordinary controller).
        kinds = [("oracle", ideal_kwargs, _ORACLE_PEAKS, 0)] + ([] if ideal else
                                                                  [("oracle-realism", env_kwargs, _TRACK_PEAKS, 1)])
        doubles = {kind[0]: {plan[p][1]: p for p in pending if plan[p][0] == kind[0]} for kind in kinds}
        ref_runs = [(k, i) for k, (name, _, cache, ki) in enumerate(kinds) for i in range(len(entries))
                    if i in doubles[name] or keys(i)[ki] not in cache]
        episodes = [p for p in pending if plan[p][0] not in doubles]
        tasks = [spec(kinds[k][0], i, kinds[k][1]) for k, i in ref_runs] + \
                [spec(plan[p][0], plan[p][1], env_kwargs) for p in episodes]
        backend = make_backend(workers, ray) if tasks else SerialBackend()
        in_process = isinstance(backend, SerialBackend)
        firsts = {plan[p][0]: p for p in reversed(episodes)}  # each controller's first episode
        for name, p in firsts.items():
            if in_process:  # built now: a bad name fails at once
                env = make_env(control_period_s, **env_kwargs)
                runner.add(spec(name, plan[p][1], env_kwargs), env,
                           make_controller(name, env, trust_model=trust_model))
            else:
                check_controller(name)
        prog = progress_bar(progress, len(tasks))
        waiting: dict[int, list[tuple[int, EpisodeResult]]] = {}  # entry index -> episodes awaiting its references

        def finish(p: int, res: EpisodeResult) -> None:
            name, i = plan[p]
            key, tkey = keys(i)
            ref, track = _ORACLE_PEAKS[key], _TRACK_PEAKS[tkey]
            res.record["oracle_peak_force"] = ref
            res.record["peak_force_ratio"] = res.record["peak_force"] / ref
            res.record["track_reference_peak_force"] = track
            res.record["track_peak_force_ratio"] = res.record["peak_force"] / track
            trace = res.trace if keep_traces else None
            if jr is not None:
                jr.add_episode(res.record, trace)
            results[p] = EpisodeResult(res.record, trace)

        def release(i: int) -> None:
            """Once both references of entry ``i`` are known: journal them, finish the episodes that waited."""
            key, tkey = keys(i)
            if key not in _ORACLE_PEAKS:
                return
            if ideal:
                _TRACK_PEAKS.setdefault(tkey, _ORACLE_PEAKS[key])
            if tkey not in _TRACK_PEAKS:
                return
            if jr is not None and i not in jr.references:
                jr.add_reference(i, entries[i].name, _ORACLE_PEAKS[key], _TRACK_PEAKS[tkey])
            for p, res in waiting.pop(i, []):
                finish(p, res)

        def on_result(t: int, res: EpisodeResult) -> None:
            if t < len(ref_runs):
                k, i = ref_runs[t]
                name, _, cache, ki = kinds[k]
                cache[keys(i)[ki]] = res.record["peak_force"]
                if i in doubles[name]:
                    waiting.setdefault(i, []).append((doubles[name][i], res))
                what = f"{'oracle' if ki == 0 else 'track'} reference {entries[i].name}"
            else:
                p = episodes[t - len(ref_runs)]
                name, i = plan[p]
                waiting.setdefault(i, []).append((p, res))
                what = f"{name} on {entries[i].name}"
            release(i)
            if prog is not None:
                prog.update(prog.task_ids[0], advance=1, what=what)

        for i in range(len(entries)):  # references known already (cache, journal)
            release(i)
        ordered_map(runner.play if in_process else play, tasks, backend, on_result=on_result)
        finished = True
    finally:
        if backend is not None:
            backend.close()
        runner.close()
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
