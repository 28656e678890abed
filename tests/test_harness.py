"""The evaluation harness: metrics on hand-checkable cases, suites, scenario files, run files."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import impact_gym
import impact_gym.baselines.controllers
import impact_gym.baselines.evaluate
from impact_gym import PRESETS
from impact_gym.baselines.episode import TRACE_FIELDS, hold_phase_metrics, run_episode
from impact_gym.baselines.evaluate import evaluate
from impact_gym.baselines.journal import journal_path
from impact_gym.baselines.oracle import Oracle
from impact_gym.baselines.oracle_reference import _ORACLE_PEAKS, oracle_key, oracle_peak_force
from impact_gym.baselines.passive import Passive
from impact_gym.baselines.runfiles import RunResult, load_run, save_csv, save_run
from impact_gym.baselines.suites import SuiteEntry, build_suite, file_suite, paper_suite, random_suite
from impact_gym.baselines.summaries import summarize, summary_markdown
from impact_gym.fileio import atomic_write
from impact_gym.physics.params import AbsorberParams
from impact_gym.realism import RealismParams


@pytest.fixture(scope="module")
def env() -> gym.Env:
    return gym.make(impact_gym.ENV_ID)


@pytest.fixture(scope="module")
def passive_nominal(env: gym.Env):
    return run_episode(env, Passive.from_env(env, area_m2=6e-6), "single-nominal", scenario_name="single-nominal")


def test_fixed_opening_metrics_by_hand(passive_nominal) -> None:
    rec, tr = passive_nominal.record, passive_nominal.trace
    area = tr["valve_area"]
    # Row 0 is the closed start; every step applies the same opening (up to the float32 action).
    assert area[0] == 0.0
    assert np.allclose(area[1:], 6e-6, rtol=1e-6)
    # Total variation: the one jump from 0 to the opening.
    assert rec["valve_travel"] == pytest.approx(6e-6, rel=1e-6)
    assert rec["valve_travel"] == pytest.approx(np.abs(np.diff(area)).sum(), rel=1e-9)
    # Peak force: the max over the trace, at sub-step resolution at least as large.
    assert rec["peak_force"] >= tr["force_abs"].max()
    assert rec["peak_force"] == pytest.approx(tr["force_abs"].max(), rel=2e-3)
    assert rec["max_displacement"] == pytest.approx(tr["displacement"].max())
    assert rec["n_steps"] == len(tr["t"]) - 1
    assert rec["return"] == pytest.approx(tr["reward"].sum())
    assert rec["peak_valve_area"] == pytest.approx(6e-6, rel=1e-6)
    assert rec["decision_time_s"] > 0.0
    # No disturbance: the absorbed energy is the impact energy less what is left.
    assert rec["absorbed_energy"] == pytest.approx(rec["impact_energy"] - rec["residual_energy"], rel=5e-3)
    # A fixed orifice keeps no identification: the env's true M_eq is traced (5 kg once the force is up).
    assert rec["equivalent_mass_source"] == "env"
    assert np.nanmedian(tr["equivalent_mass"]) == pytest.approx(5.0, rel=1e-3)
    assert set(tr) == set(TRACE_FIELDS)
    assert all(len(v) == len(tr["t"]) for v in tr.values())
    assert not rec["bottomed_out"] and math.isnan(rec["peak_force_ratio"])


def test_hold_phase_metrics_on_a_hand_made_trace() -> None:
    t = np.arange(6) * 1e-3
    base = {"t": t, "force_opt": np.full(6, 100.0), "kinetic_energy": np.full(6, 10.0)}
    flat = {**base, "force_abs": np.array([0.0, 60.0, 100.0, 100.0, 100.0, 100.0])}
    start, spread, err = hold_phase_metrics(flat, 10.0)
    assert start == pytest.approx(2e-3) and spread == 0.0 and err == 0.0
    ripple = {**base, "force_abs": np.array([0.0, 96.0, 104.0, 96.0, 104.0, 96.0])}
    start, spread, err = hold_phase_metrics(ripple, 10.0)
    assert start == pytest.approx(1e-3)
    assert spread == pytest.approx(np.std([96, 104, 96, 104, 96]) / 99.2)
    assert err == pytest.approx(math.sqrt(16.0) / 100.0)
    # The hold ends once the object has stopped (kinetic energy <= 1e-4 of the impact energy).
    stopped = {**ripple, "kinetic_energy": np.array([10.0, 10.0, 10.0, 1e-4, 0.0, 0.0])}
    _, spread, _ = hold_phase_metrics(stopped, 10.0)
    assert spread == pytest.approx(np.std([96, 104, 96]) / np.mean([96, 104, 96]))
    never = {**base, "force_abs": np.full(6, 10.0)}
    assert all(math.isnan(x) for x in hold_phase_metrics(never, 10.0))


def test_oracle_ratio_is_one_and_others_are_scored_against_it() -> None:
    suite = [e for e in paper_suite() if e.name in ("single-nominal", "single-viscous")]
    run = evaluate(["passive", "oracle"], suite, progress=False)
    by = {(r["controller"], r["scenario_name"]): r for r in run.records}
    for name in ("single-nominal", "single-viscous"):
        o, p = by[("oracle", name)], by[("passive", name)]
        assert o["peak_force_ratio"] == 1.0 and o["privileged"]
        assert p["oracle_peak_force"] == o["peak_force"]
        assert p["peak_force_ratio"] == pytest.approx(p["peak_force"] / o["peak_force"])
        assert p["peak_force_ratio"] > 1.5
    assert by[("oracle", "single-nominal")]["equivalent_mass_source"] == "controller"
    assert len(run.traces) == len(run.records) == 4
    # Cached: the same reference without running the oracle again.
    assert oracle_peak_force(PRESETS["single-nominal"]) == by[("oracle", "single-nominal")]["peak_force"]


def test_evaluate_without_the_oracle_still_gives_ratios() -> None:
    suite = [e for e in paper_suite() if e.name == "single-elastic"]
    run = evaluate(["passive"], suite, progress=False, keep_traces=False)
    assert run.traces == [None]
    assert 1.5 < run.records[0]["peak_force_ratio"] < 3.0


def test_random_suite_is_what_reset_draws(env: gym.Env) -> None:
    suite = random_suite(3, seed=11)
    assert [e.name for e in suite] == ["random-s11", "random-s12", "random-s13"]
    for i, e in enumerate(suite):
        _, info = env.reset(seed=11 + i)
        assert info["scenario"] == e.scenario.to_dict()
        assert e.group == ("random-double" if e.scenario.has_second_impact else "random-single")
    assert [e.scenario for e in random_suite(3, seed=11)] == [e.scenario for e in suite]
    assert [e.seed for e in suite] == [11, 12, 13]
    with pytest.raises(ValueError, match="episodes"):
        random_suite(0)
    with pytest.raises(ValueError, match="seed"):
        random_suite(2, seed=-1)


def test_random_suite_draws_for_the_absorber_stroke() -> None:
    short = AbsorberParams(stroke_m=0.07)
    env = gym.make(impact_gym.ENV_ID, absorber=short)
    suite = random_suite(3, seed=4, absorber=short)
    for e in suite:
        _, info = env.reset(seed=e.seed)
        assert info["scenario"] == e.scenario.to_dict()
    default = random_suite(3, seed=4)
    # The disturbances are drawn relative to the absorber's ideal force, which scales with 1 / stroke.
    assert [e.scenario.mass for e in default] == [e.scenario.mass for e in suite]
    assert [e.scenario for e in default] != [e.scenario for e in suite]
    assert [e.scenario for e in build_suite("random", episodes=3, seed=4, absorber=short)] == [
        e.scenario for e in suite]


def test_every_suite_entry_has_its_own_seed(tmp_path: Path) -> None:
    assert [e.seed for e in paper_suite()] == list(range(len(PRESETS)))
    combined = build_suite("paper+random", episodes=2, seed=7)
    assert [e.seed for e in combined] == [*range(len(PRESETS)), 7, 8]
    p = tmp_path / "twice.json"
    p.write_text(json.dumps([{"name": "a", "mass": 5.0, "velocity": 5.0}, {"name": "b", "mass": 5.0, "velocity": 5.0}]))
    twice = file_suite(p)
    assert [e.seed for e in twice] == [0, 1]
    # Under realism the seed decides the episode's draws: two entries of a suite do not share them.
    harsh = gym.make(impact_gym.ENV_ID, realism="harsh")
    draws = []
    for e in twice:
        harsh.reset(seed=e.seed, options={"scenario": e.scenario})
        draws.append(harsh.unwrapped.simulator.realism.draws[0])
    assert draws[0] != draws[1] and draws[0].noise_key != draws[1].noise_key
    # evaluate plays each entry with its seed: the same scenario twice gives two different harsh episodes, the
    # same ones on every run, and the same ideal episode twice.
    run = evaluate(["eppc"], twice, progress=False, keep_traces=False, env_kwargs={"realism": "harsh"})
    assert [r["seed"] for r in run.records] == [0, 1]
    peaks = [r["peak_force"] for r in run.records]
    assert peaks[0] != peaks[1]
    again = evaluate(["eppc"], twice, progress=False, keep_traces=False, env_kwargs={"realism": "harsh"})
    assert [r["peak_force"] for r in again.records] == peaks
    ideal = evaluate(["eppc"], twice, progress=False, keep_traces=False)
    assert ideal.records[0]["peak_force"] == ideal.records[1]["peak_force"]
    # Entries without a seed get their index in the evaluated list.
    bare = [SuiteEntry(e.name, e.scenario, e.group) for e in twice]
    assert [r["seed"] for r in evaluate(["passive"], bare, progress=False, keep_traces=False,
                                        env_kwargs={"realism": "harsh"}).records] == [0, 1]


def test_oracle_reference_is_ideal_and_keyed_by_the_full_config() -> None:
    sc = PRESETS["single-elastic"]
    harsh = gym.make(impact_gym.ENV_ID, realism="harsh")
    ideal = gym.make(impact_gym.ENV_ID, realism="ideal")
    assert oracle_key(harsh, sc) != oracle_key(ideal, sc)
    assert oracle_key(gym.make(impact_gym.ENV_ID, max_episode_time_s=0.1), sc) != oracle_key(ideal, sc)
    expected = run_episode(ideal, Oracle.from_env(ideal), sc).record["peak_force"]
    _ORACLE_PEAKS.clear()
    assert oracle_peak_force(sc, env=harsh) == expected  # computed on an ideal copy, not on the harsh env
    assert harsh.unwrapped.config.realism == RealismParams.from_any("harsh")
    _ORACLE_PEAKS.clear()
    assert oracle_peak_force("single-elastic") == expected
    assert oracle_peak_force(sc, env=ideal) == expected


def test_paper_suite_and_build_suite() -> None:
    assert [e.name for e in paper_suite()] == list(PRESETS)
    assert len(build_suite("paper+random", episodes=2)) == len(PRESETS) + 2
    with pytest.raises(ValueError, match="unknown suite"):
        build_suite("bogus")


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scenarios.json"
    p.write_text(text)
    return p


def test_scenario_file_ok(tmp_path: Path) -> None:
    p = _write(tmp_path, json.dumps([{"name": "light", "mass": 3.0, "velocity": 4.0}, "double-6.8ms",
                                     {"mass": 6.0, "velocity": 5.0, "damping": 20.0}]))
    suite = file_suite(p)
    assert [e.name for e in suite] == ["light", "double-6.8ms", "scenarios-2"]
    assert suite[0].scenario.mass == 3.0 and suite[2].scenario.damping == 20.0
    assert {e.group for e in suite} == {"file"}


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ('[{"mass": 5.0, "velocity": 5.0},', "not valid JSON.*line 1"),
        ('{"mass": 5.0}', "expected a non-empty JSON list"),
        ("[]", "expected a non-empty JSON list"),
        ('[{"mass": 5.0, "velocity": 5.0}, {"mass": -1.0, "velocity": 5.0}]', r"entry 1: scenario\.mass must be > 0"),
        ('[{"mass": 5.0, "velocity": 5.0, "colour": 1}]', r"entry 0: .*unknown key.*colour"),
        ('[{"mass": 5.0}]', "entry 0: .*velocity"),
        ('[{"mass": 5.0, "velocity": "fast"}]', r"entry 0: scenario\.velocity must be a number"),
        ('[{"mass": 5.0, "velocity": 5.0, "contact_bonded": 1}]',
         r"entry 0: scenario\.contact_bonded must be true or false"),
        ('[{"mass": 5.0, "velocity": 5.0, "contact_bonded": true}]',
         r"entry 0: scenario\.contact_bonded needs a second"),
        ('[{"mass": 4.0, "velocity": 4.5, "second_mass": 2.0}]', "entry 0: .*second_time"),
        ('["no-such-preset"]', "entry 0: unknown scenario preset"),
        ("[3]", "entry 0: expected a scenario dict"),
        ('[{"name": "a", "mass": 5, "velocity": 5}, {"name": "a", "mass": 4, "velocity": 5}]', "duplicate"),
    ],
)
def test_scenario_file_errors_name_the_entry_and_field(tmp_path: Path, text: str, pattern: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(ValueError, match=pattern) as exc:
        file_suite(p)
    assert str(p) in str(exc.value)


def test_scenario_file_missing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no such file"):
        file_suite(tmp_path / "nothing.json")


def test_run_files_round_trip(tmp_path: Path, passive_nominal) -> None:
    from impact_gym.baselines.runfiles import RunResult

    rec = dict(passive_nominal.record)
    run = RunResult([rec, dict(rec, controller="other")], [passive_nominal.trace, None], {"note": "x"})
    npz = save_run(run, tmp_path / "run.json")
    assert npz == tmp_path / "run.npz" and npz.is_file()
    back = load_run(tmp_path / "run.json")
    assert back.meta["note"] == "x" and back.meta["traces"] == "run.npz"
    assert back.records[0]["peak_force"] == rec["peak_force"]
    assert back.records[0]["peak_force_ratio"] is None  # nan -> null in JSON
    for k in TRACE_FIELDS:
        np.testing.assert_array_equal(back.traces[0][k], passive_nominal.trace[k])
    assert back.traces[1] is None
    save_csv(back.records, tmp_path / "run.csv")
    rows = list(csv.DictReader((tmp_path / "run.csv").open()))
    assert len(rows) == 2 and float(rows[0]["scenario.mass"]) == 5.0 and rows[1]["controller"] == "other"
    npz.unlink()
    with pytest.raises(ValueError, match="traces file"):
        load_run(tmp_path / "run.json")
    assert load_run(tmp_path / "run.json", traces=False).traces == [None, None]


def test_summary_counts() -> None:
    recs = [
        {"controller": "a", "group": "g1", "peak_force_ratio": 1.0, "peak_force": 800.0, "bottomed_out": False,
         "return": -1.0, "hold_force_spread": 0.1, "residual_energy": 0.2, "decision_time_s": 1e-5},
        {"controller": "a", "group": "g2", "peak_force_ratio": 2.0, "peak_force": 1600.0, "bottomed_out": True,
         "return": -3.0, "hold_force_spread": float("nan"), "residual_energy": 0.4, "decision_time_s": 3e-5},
    ]
    rows = summarize(recs)
    assert [r["group"] for r in rows] == ["g1", "g2", "all"]
    total = rows[-1]
    assert total["n"] == 2 and total["bottom_outs"] == 1
    assert total["peak_ratio_mean"] == 1.5 and total["peak_ratio_max"] == 2.0
    assert total["hold_spread_mean"] == pytest.approx(0.1)  # nan ignored
    assert total["decision_time_us"] == pytest.approx(20.0)
    md = summary_markdown(rows)
    # header, separator, 3 rows; the bottomed-out episode marks the ratios of its rows (a's g2 and all)
    assert sum(line.startswith("|") for line in md.splitlines()) == 5 and "| a | all | 2 | 1.500 * | 2.000 * |" in md


# --------------------------------------------------------------------------------------------- atomic files, resume


def test_a_write_interrupted_before_the_rename_leaves_the_old_file(tmp_path: Path, passive_nominal,
                                                                   monkeypatch) -> None:
    rec = dict(passive_nominal.record)
    target = tmp_path / "run.json"
    save_run(RunResult([rec], [passive_nominal.trace], {"note": "old"}), target)
    save_csv([rec], tmp_path / "run.csv")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert set(before) == {"run.json", "run.npz", "run.csv"}

    def interrupted(src, dst):  # the temporary file is complete, the rename never happens
        assert Path(src).parent == Path(dst).parent and Path(src).stat().st_size > 0
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    new = RunResult([dict(rec, controller="new")], [passive_nominal.trace], {"note": "new"})
    with pytest.raises(KeyboardInterrupt):
        save_run(new, target)
    with pytest.raises(KeyboardInterrupt):
        save_csv(new.records, tmp_path / "run.csv")
    monkeypatch.undo()
    # The old files, whole, and no temporary file left behind.
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert load_run(target).meta["note"] == "old"
    # An error while writing: the same.
    with pytest.raises(RuntimeError), atomic_write(target) as fh:
        fh.write('{"torn')
        raise RuntimeError("disk full")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    # A clean write replaces the file, with the usual permissions (not mkstemp's 0600).
    save_run(new, target)
    assert load_run(target).meta["note"] == "new" and load_run(target).records[0]["controller"] == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json", "run.npz"]
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


class _Interrupting:
    """Wraps a controller; Ctrl-C (KeyboardInterrupt) at the ``at_step``-th decision of its ``at_episode``-th
    episode (the harness's untimed warm-up call counts as episode 1)."""

    def __init__(self, inner, at_episode: int, at_step: int = 10) -> None:
        self._inner, self._at = inner, (at_episode, at_step)
        self._episodes = self._steps = 0

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self._episodes, self._steps = self._episodes + 1, 0
        self._steps += 1
        if (self._episodes, self._steps) == self._at:
            raise KeyboardInterrupt
        return self._inner.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def _interrupt(monkeypatch, controller: str, at_episode: int) -> None:
    real = impact_gym.baselines.controllers.make_controller

    def make(name, env, **kwargs):
        ctrl = real(name, env, **kwargs)
        return _Interrupting(ctrl, at_episode) if name == controller else ctrl

    monkeypatch.setattr(impact_gym.baselines.controllers, "make_controller", make)


def _count_episodes(monkeypatch) -> list[tuple[str, str]]:
    played: list[tuple[str, str]] = []
    real = impact_gym.baselines.episode_tasks.run_episode

    def counted(*args, **kwargs):
        played.append((kwargs.get("controller_name"), kwargs.get("scenario_name")))
        return real(*args, **kwargs)

    monkeypatch.setattr(impact_gym.baselines.episode_tasks, "run_episode", counted)
    return played


def _same_records(a: list[dict], b: list[dict]) -> bool:
    # JSON text compares nan as equal to nan; wall time is no part of the result.
    def text(r: dict) -> str:
        return json.dumps({k: v for k, v in r.items() if k != "decision_time_s"}, sort_keys=True)

    return [text(r) for r in a] == [text(r) for r in b]


def test_an_interrupted_evaluation_resumes_to_the_uninterrupted_records(tmp_path: Path, monkeypatch) -> None:
    suite = [e for e in paper_suite() if e.name in ("single-nominal", "single-elastic", "double-6.8ms")]
    names = ["oracle", "passive", "eppc"]
    full = evaluate(names, suite, progress=False)
    journal = journal_path(tmp_path / "run.json")
    assert journal == tmp_path / "run.json.partial.jsonl"

    # Ctrl-C in EPPC's second episode: the oracle's and passive's 6 episodes and EPPC's first are done.
    with monkeypatch.context() as m:
        _interrupt(m, "eppc", at_episode=3)
        with pytest.raises(KeyboardInterrupt):
            evaluate(names, suite, progress=False, journal=journal)
    lines = [json.loads(line) for line in journal.read_text().splitlines()]
    assert lines[0]["type"] == "header" and lines[0]["controllers"] == names
    assert [ln["type"] for ln in lines[1:]].count("episode") == 7
    assert [ln["type"] for ln in lines[1:]].count("reference") == 3
    # Killed while writing the next line: a torn tail, dropped on resume.
    with journal.open("a") as fh:
        fh.write('{"type": "episode", "record": {"controller": "ep')

    # Without resume an existing journal is an error; a journal of another run is refused (and kept).
    with pytest.raises(ValueError, match=r"exists.*--resume.*delete"):
        evaluate(names, suite, progress=False, journal=journal)
    for kwargs, field in [({"controller_names": ["oracle", "eppc"]}, "controllers"),
                          ({"scenarios": suite[:2]}, "suite"),
                          ({"control_period_s": 2e-4}, "control_period_s"),
                          ({"env_kwargs": {"realism": "lab"}}, "realism")]:
        args = {"controller_names": names, "scenarios": suite, **kwargs}
        with pytest.raises(ValueError, match=rf"different run \({field} differ"):
            evaluate(progress=False, journal=journal, resume=True, **args)
    assert journal.is_file()

    # Resume in a fresh cache: only EPPC's last two episodes are played (no oracle reference either).
    _ORACLE_PEAKS.clear()
    played = _count_episodes(monkeypatch)
    resumed = evaluate(names, suite, progress=False, journal=journal, resume=True)
    assert played == [("eppc", "single-elastic"), ("eppc", "double-6.8ms")]
    assert resumed.meta["resumed_episodes"] == 7
    assert _same_records(resumed.records, full.records)
    for got, want in zip(resumed.traces, full.traces, strict=True):
        assert set(got) == set(want) == set(TRACE_FIELDS)
        for k in TRACE_FIELDS:
            np.testing.assert_array_equal(got[k], want[k])
    # The journal stays until the caller has written its files; resuming it again plays nothing.
    played.clear()
    again = evaluate(names, suite, progress=False, journal=journal, resume=True)
    assert played == [] and again.meta["resumed_episodes"] == 9
    assert _same_records(again.records, full.records)
    # A run that fails before its first result leaves no journal behind.
    other = tmp_path / "other.json.partial.jsonl"
    with pytest.raises(ValueError, match="unknown controller"):
        evaluate(["passive", "nope"], suite, progress=False, journal=other)
    assert not other.exists()


def test_the_readme_contact_study_file_is_a_valid_suite() -> None:
    """docs/scenarios/contact_study.json (README, the contact study): the Fig. 7 dampings, unilateral and bonded."""
    entries = file_suite(Path(__file__).resolve().parents[1] / "docs" / "scenarios" / "contact_study.json")
    assert len(entries) == 6
    assert sorted(e.scenario.contact_bonded for e in entries) == [False] * 3 + [True] * 3
    assert {e.scenario.contact_damping for e in entries} == {1000.0, 400.0, 150.0}
    assert all(e.scenario.has_second_impact for e in entries)


def test_tables_show_units_and_mark_bottomed_out_rows() -> None:
    """The console table keeps the units' brackets (rich markup would swallow ``[us]``), fits a 100-column
    terminal, and a row with bottom-outs carries a mark on its peak-force ratios in both tables."""
    from rich.console import Console

    from impact_gym.baselines.summaries import summary_markdown, summary_table

    row = {"controller": "passive-tuned", "group": "random-double", "n": 12, "peak_ratio_mean": 1.9,
           "peak_ratio_max": 2.8, "track_ratio_mean": 1.5, "track_ratio_max": 1.9, "peak_force_mean": 2900.0,
           "bottom_outs": 6, "return_mean": -4.3, "hold_spread_mean": 0.45, "residual_energy_mean": 2.3,
           "decision_time_us": 10.2}
    good = {**row, "controller": "eppc", "bottom_outs": 0, "peak_ratio_mean": 1.06, "peak_ratio_max": 1.3}
    console = Console(width=100, record=True)
    console.print(summary_table([row, good], title="run [us]", width=100))
    text = console.export_text()
    assert "[us]" in text and "left out to fit 100 columns" in text
    assert max(len(line) for line in text.splitlines()) <= 100
    assert "passive-tuned" in text and "1.900 *" in text and "bottomed out" in text
    wide = Console(width=200, record=True)
    wide.print(summary_table([row, good], width=200))
    wide_text = wide.export_text()
    assert "[N]" in wide_text and "[J]" in wide_text and "left out" not in wide_text
    md = summary_markdown([row, good])
    assert "| 1.900 * | 2.800 * | 1.500 * |" in md and "| 1.060 | 1.300 | 1.500 |" in md and "bottomed out" in md
    assert "bottomed out" not in summary_markdown([good])


def test_every_controller_of_a_figure_has_its_own_colour_and_line_style() -> None:
    from impact_gym.baselines.plots import COLOURS, PALETTE, line_styles

    names = [*COLOURS, *(f"agent-{i}" for i in range(40))]
    styles = line_styles(names)
    assert len(set(styles.values())) == len(names)  # no two alike, beyond the palette's colours too
    assert all(styles[n][0] == COLOURS[n] for n in COLOURS)  # the known ones keep their colour
    assert len({c for c, _ in line_styles([f"c{i}" for i in range(len(PALETTE))]).values()}) == len(PALETTE)
