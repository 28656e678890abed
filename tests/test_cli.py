"""The ``impact-gym`` command line end to end: scenario file in, JSON / CSV / figures out, clear errors."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from impact_gym.baselines.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture()
def scenarios(tmp_path: Path) -> Path:
    p = tmp_path / "scenarios.json"
    p.write_text(json.dumps([
        {"name": "light-fast", "mass": 3.5, "velocity": 5.5},
        {"name": "heavy-damped", "mass": 7.0, "velocity": 4.0, "damping": 30.0},
    ]))
    return p


def test_compare_writes_json_csv_markdown_and_plots(tmp_path: Path, scenarios: Path, capsys) -> None:
    out, csv_path, figs = tmp_path / "run.json", tmp_path / "run.csv", tmp_path / "figs"
    md = tmp_path / "table.md"
    status = main(["compare", "--controllers", "passive,oracle", "--scenarios", str(scenarios), "--out", str(out),
                   "--csv", str(csv_path), "--plots", str(figs), "--markdown", str(md), "--no-progress"])
    assert status == 0
    printed = capsys.readouterr().out
    assert "passive" in printed and "oracle" in printed and "peak /" in printed
    data = json.loads(out.read_text())
    recs = data["records"]
    assert len(recs) == 4
    assert {(r["controller"], r["scenario_name"]) for r in recs} == {
        (c, s) for c in ("passive", "oracle") for s in ("light-fast", "heavy-damped")}
    assert all(r["peak_force_ratio"] == 1.0 for r in recs if r["controller"] == "oracle")
    assert (tmp_path / "run.npz").is_file()
    rows = list(csv.DictReader(csv_path.open()))
    assert len(rows) == 4 and {"peak_force_ratio", "scenario.mass", "valve_travel"} <= set(rows[0])
    assert sorted(p.name for p in figs.glob("*.png")) == ["heavy-damped.png", "light-fast.png"]
    assert "| passive | file |" in md.read_text()
    # plot: figures again from the saved run (JSON + companion npz).
    figs2 = tmp_path / "figs2"
    assert main(["plot", "--run", str(out), "--out", str(figs2), "--scenario", "light-fast"]) == 0
    assert [p.name for p in figs2.glob("*.png")] == ["light-fast.png"]
    (tmp_path / "run.npz").unlink()
    assert main(["plot", "--run", str(out), "--out", str(figs2)]) == 2
    assert "traces file" in capsys.readouterr().err


def test_eval_random_suite(tmp_path: Path) -> None:
    out = tmp_path / "eval.json"
    assert main(["eval", "--controller", "hpc", "--suite", "random", "--episodes", "2", "--seed", "5",
                 "--control-period", "2e-4", "--out", str(out), "--no-progress"]) == 0
    recs = json.loads(out.read_text())["records"]
    assert [r["scenario_name"] for r in recs] == ["random-s5", "random-s6"]
    assert all(r["control_period_s"] == 2e-4 for r in recs)


@pytest.mark.parametrize(
    ("content", "needles"),
    [
        ('[{"mass": 5.0, "velocity": 5.0}, {"mass": 5.0, "velocity": -2.0}]', ["entry 1", "velocity"]),
        ('[{"mass": 5.0, "velocity": 5.0, "stifness": 10}]', ["entry 0", "stifness"]),
        ("[{oops", ["not valid JSON"]),
    ],
)
def test_bad_scenario_file_exits_nonzero_naming_the_field(tmp_path: Path, content: str, needles: list[str],
                                                          capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    status = main(["eval", "--controller", "passive", "--scenarios", str(bad), "--no-progress"])
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("impact-gym: error:")
    for n in needles:
        assert n in err


def test_unknown_controller_exits_nonzero(capsys) -> None:
    assert main(["eval", "--controller", "nope", "--no-progress"]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err


def test_demo_small(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--episodes", "2", "--controllers", "passive,oracle",
                 "--random-figures", "1", "--no-progress"]) == 0
    for name in ("table.md", "table.txt", "run.json", "run.npz", "run.csv"):
        assert (out / name).is_file(), name
    # Written atomically, the journal removed once done: nothing else is left in the directory.
    assert sorted(p.name for p in out.iterdir()) == ["figures", "run.csv", "run.json", "run.npz", "table.md",
                                                     "table.txt"]
    md = (out / "table.md").read_text()
    assert "| oracle | paper-single |" in md and "| passive | random-" in md
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "single-nominal.png" in figs and "random-s0.png" in figs and "random-s1.png" not in figs


def test_parser_has_the_subcommands() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"eval", "compare", "plot", "demo"} <= set(sub.choices)


def test_python_dash_m_baselines(tmp_path: Path, scenarios: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    out = tmp_path / "sub.json"
    proc = subprocess.run(
        [sys.executable, "-m", "impact_gym.baselines", "eval", "--controller", "passive-tuned", "--scenarios",
         str(scenarios), "--out", str(out), "--no-progress"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "passive-tuned" in proc.stdout and out.is_file()
    bad = tmp_path / "bad.json"
    bad.write_text('[{"mass": 0, "velocity": 5}]')
    proc = subprocess.run([sys.executable, "-m", "impact_gym.baselines", "eval", "--controller", "passive",
                           "--scenarios", str(bad)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "entry 0" in proc.stderr and "mass" in proc.stderr


def test_eval_realism_profile_degrades_against_the_ideal_oracle(tmp_path) -> None:
    """--realism harsh runs the controller on the degraded absorber; the oracle reference stays ideal."""
    import gymnasium as gym

    import impact_gym
    from impact_gym.baselines.cli import main
    from impact_gym.baselines.episode import run_episode
    from impact_gym.baselines.oracle import Oracle
    from impact_gym.baselines.oracle_reference import _ORACLE_PEAKS
    from impact_gym.scenario import Scenario

    out_ideal, out_harsh = tmp_path / "ideal.json", tmp_path / "harsh.json"
    args = ["eval", "--controller", "eppc", "--suite", "random", "--episodes", "4", "--seed", "3", "--no-progress"]
    # The harsh run first, on an empty cache: its references cannot come from an ideal run's cache entries.
    _ORACLE_PEAKS.clear()
    assert main([*args, "--realism", "harsh", "--out", str(out_harsh)]) == 0
    assert main([*args, "--out", str(out_ideal)]) == 0
    ideal = json.loads(out_ideal.read_text())
    harsh = json.loads(out_harsh.read_text())
    assert harsh["meta"]["realism"] == "harsh" and ideal["meta"]["realism"] is None
    ref_i = [r["oracle_peak_force"] for r in ideal["records"]]
    ref_h = [r["oracle_peak_force"] for r in harsh["records"]]
    assert ref_i == ref_h  # same ideal reference
    # ... and it is the oracle's peak on an explicitly ideal env.
    ideal_env = gym.make(impact_gym.ENV_ID, realism="ideal")
    oracle = Oracle.from_env(ideal_env)
    expected = [run_episode(ideal_env, oracle, Scenario.from_dict(r["scenario"])).record["peak_force"]
                for r in harsh["records"]]
    assert ref_h == expected
    peaks_i = [r["peak_force"] for r in ideal["records"]]
    peaks_h = [r["peak_force"] for r in harsh["records"]]
    assert peaks_i != peaks_h
    # Every entry gets its own realism draws: the same scenario listed twice gives two different harsh
    # episodes (and one ideal episode twice).
    twice = tmp_path / "twice.json"
    twice.write_text(json.dumps([{"name": "first", "mass": 5.0, "velocity": 5.0},
                                 {"name": "second", "mass": 5.0, "velocity": 5.0}]))
    file_args = ["eval", "--controller", "eppc", "--scenarios", str(twice), "--no-progress"]
    assert main([*file_args, "--realism", "harsh", "--out", str(tmp_path / "twice-harsh.json")]) == 0
    assert main([*file_args, "--out", str(tmp_path / "twice-ideal.json")]) == 0
    twice_h = json.loads((tmp_path / "twice-harsh.json").read_text())["records"]
    twice_i = json.loads((tmp_path / "twice-ideal.json").read_text())["records"]
    assert [r["seed"] for r in twice_h] == [0, 1]
    assert twice_h[0]["peak_force"] != twice_h[1]["peak_force"]
    assert twice_i[0]["peak_force"] == twice_i[1]["peak_force"]
    assert twice_h[0]["oracle_peak_force"] == twice_h[1]["oracle_peak_force"] == twice_i[0]["oracle_peak_force"]


def test_eval_realism_bad_value_is_a_clear_error(tmp_path, capsys) -> None:
    from impact_gym.baselines.cli import main

    status = main(["eval", "--controller", "eppc", "--suite", "paper", "--realism", "martian", "--no-progress"])
    assert status == 2
    assert "realism" in capsys.readouterr().err


class _CtrlC:
    """A controller that gets Ctrl-C at the 10th decision of its ``at_episode``-th episode (warm-up: episode 1)."""

    def __init__(self, inner, at_episode: int) -> None:
        self._inner, self._at_episode, self._episodes, self._steps = inner, at_episode, 0, 0

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(episode_start.reshape(-1)[0]):
            self._episodes, self._steps = self._episodes + 1, 0
        self._steps += 1
        if (self._episodes, self._steps) == (self._at_episode, 10):
            raise KeyboardInterrupt
        return self._inner.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def test_interrupted_compare_finishes_with_resume(tmp_path: Path, scenarios: Path, monkeypatch, capsys) -> None:
    import impact_gym.baselines.controllers
    import impact_gym.baselines.evaluate

    common = ["compare", "--controllers", "passive,eppc", "--scenarios", str(scenarios), "--no-progress"]
    ref = tmp_path / "ref.json"
    assert main([*common, "--out", str(ref)]) == 0
    assert not (tmp_path / "ref.json.partial.jsonl").exists()
    out, journal = tmp_path / "run.json", tmp_path / "run.json.partial.jsonl"
    args = [*common, "--out", str(out), "--csv", str(tmp_path / "run.csv")]
    real = impact_gym.baselines.controllers.make_controller
    with monkeypatch.context() as m:
        m.setattr(impact_gym.baselines.controllers, "make_controller",
                  lambda name, env, **kw: _CtrlC(real(name, env, **kw), 3) if name == "eppc" else real(name, env, **kw))
        capsys.readouterr()
        assert main(args) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and str(journal) in err and "--resume" in err
    assert journal.is_file() and not out.exists() and not (tmp_path / "run.npz").exists()
    # An existing journal needs --resume (or deleting); a journal of other controllers is refused.
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--controllers", "passive,hpc", "--resume"]) == 2
    assert "different run (controllers differ" in capsys.readouterr().err
    assert main(["eval", "--controller", "passive", "--resume", "--no-progress"]) == 2
    assert "--resume needs --out" in capsys.readouterr().err
    # Resume: only EPPC's second scenario is played, the result is the uninterrupted run's, the journal is gone.
    played = []
    run_episode = impact_gym.baselines.episode_tasks.run_episode
    monkeypatch.setattr(impact_gym.baselines.episode_tasks, "run_episode",
                        lambda *a, **kw: played.append((kw["controller_name"], kw["scenario_name"])) or run_episode(
                            *a, **kw))
    impact_gym.baselines.evaluate._ORACLE_PEAKS.clear()
    assert main([*args, "--resume"]) == 0
    assert "resumed: 3 episode(s)" in capsys.readouterr().out
    assert played == [("eppc", "heavy-damped")]
    assert not journal.exists() and (tmp_path / "run.npz").is_file() and (tmp_path / "run.csv").is_file()

    def records(p: Path) -> list[str]:
        return [json.dumps({k: v for k, v in r.items() if k != "decision_time_s"}, sort_keys=True)
                for r in json.loads(p.read_text())["records"]]

    assert records(out) == records(ref)


def test_demo_refuses_a_journal_it_was_not_asked_to_resume(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    out.mkdir()
    journal = out / "run.json.partial.jsonl"
    from impact_gym.baselines.journal import JOURNAL_FORMAT, JOURNAL_VERSION, journal_line

    journal.write_text(journal_line({"type": "header", "format": JOURNAL_FORMAT, "version": JOURNAL_VERSION,
                                     "controllers": ["hpc"]}) + "\n")
    args = ["demo", "--out", str(out), "--episodes", "1", "--controllers", "passive", "--no-progress"]
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 2
    assert "different run" in capsys.readouterr().err
    assert journal.is_file() and not (out / "run.json").exists()
