"""``impact-gym benchmark``: both ratios in every record, the track tables and the leaderboard, end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from impact_gym.baselines.benchmark import lower_bound_violations, track_rows
from impact_gym.baselines.cli import main
from impact_gym.baselines.evaluate import evaluate
from impact_gym.baselines.tracks import TRACKS


def test_records_carry_the_track_and_the_ideal_ratio() -> None:
    """Under lab: the track ratio is against oracle-realism on the same draw (its own ratio is exactly 1), the
    ideal ratio against the oracle on the ideal absorber; under ideal the two references are the same."""
    suite = TRACKS["lab"].suite(2)
    run = evaluate(["oracle-realism", "eppc"], suite, progress=False, keep_traces=False, env_kwargs={"realism": "lab"})
    for r in run.records:
        assert r["track_peak_force_ratio"] == r["peak_force"] / r["track_reference_peak_force"]
        assert r["peak_force_ratio"] == r["peak_force"] / r["oracle_peak_force"]
        assert r["track_reference_peak_force"] > r["oracle_peak_force"]  # the lab valve and leak cost something
    ref = [r for r in run.records if r["controller"] == "oracle-realism"]
    assert all(r["track_peak_force_ratio"] == 1.0 for r in ref)
    eppc = [r for r in run.records if r["controller"] == "eppc"]
    assert all(r["track_peak_force_ratio"] < r["peak_force_ratio"] for r in eppc)
    ideal = evaluate(["eppc"], TRACKS["ideal"].suite(2), progress=False, keep_traces=False)
    assert all(r["track_reference_peak_force"] == r["oracle_peak_force"] for r in ideal.records)


def test_benchmark_command_writes_tables_and_leaderboard(tmp_path: Path, capsys) -> None:
    board = tmp_path / "leaderboard.md"
    status = main(["benchmark", "--track", "all", "--controllers", "oracle-realism,passive", "--episodes", "2",
                   "--out", str(tmp_path / "b"), "--leaderboard", str(board), "--no-progress"])
    assert status == 0
    printed = capsys.readouterr().out
    assert "track ratio (mean)" in printed and "lower-bound check met" in printed
    md = board.read_text()
    for track in TRACKS:
        assert f"### Track `{track}`" in md
        run = json.loads((tmp_path / "b" / f"{track}.json").read_text())
        assert run["meta"]["track"] == track and len(run["records"]) == 4
        rows = {r["controller"]: r for r in track_rows(run["records"])}
        assert rows["oracle-realism"]["track_ratio_mean"] == 1.0 and rows["oracle-realism"]["privileged"]
        assert rows["passive"]["track_ratio_mean"] > 1.0 and math.isfinite(rows["passive"]["decision_time_us"])
        assert not (tmp_path / "b" / f"{track}.json.partial.jsonl").exists()
    assert "impact-gym benchmark --track all --controllers oracle-realism,passive --episodes 2" in md
    # --resume keeps the finished track files (tracks run as separate processes, then gathered)
    before = (tmp_path / "b" / "lab.json").read_text()
    board.unlink()
    assert main(["benchmark", "--track", "all", "--controllers", "oracle-realism,passive", "--episodes", "2",
                 "--out", str(tmp_path / "b"), "--leaderboard", str(board), "--no-progress", "--resume"]) == 0
    assert "the finished run" in capsys.readouterr().out and (tmp_path / "b" / "lab.json").read_text() == before
    assert board.read_text().split("Machine:")[0] == md.split("Machine:")[0]
    with pytest.raises(SystemExit):
        main(["benchmark", "--track", "wet"])


def test_lower_bound_violation_is_reported() -> None:
    rows = [{"controller": "a", "privileged": False, "track_ratio_mean": 0.98},
            {"controller": "oracle", "privileged": True, "track_ratio_mean": 0.9},
            {"controller": "b", "privileged": False, "track_ratio_mean": 0.995}]
    assert lower_bound_violations(rows) == ["a"]
