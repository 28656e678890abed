"""Checkpoint evaluation on the tracks (agents/seed_eval.py) and the seed report built on it (agents/seed_report.py)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import yaml

import impact_gym
from impact_gym.agents.seed_eval import evaluate_run, policies_of
from impact_gym.agents.seed_report import goals, markdown, report
from impact_gym.agents.train import train
from impact_gym.agents.zoo_config import load_hyperparams
from impact_gym.baselines.seed_stats import iqm

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _fake_run(root: Path, seed: int, peaks: list[float], ret: float) -> Path:
    run = root / f"seed{seed}"
    run.mkdir(parents=True)
    recs = [{"seed": 10 + i, "peak_force": p, "return": ret, "bottomed_out": i == 0} for i, p in enumerate(peaks)]
    (run / "track_eval.json").write_text(json.dumps({"seed": seed, "tracks": {"lab": {"0": recs, "100": recs}}}))
    return run


def test_report_ratios_are_over_the_reference_of_the_same_seed(tmp_path: Path) -> None:
    # Reference peaks 1000 N and 2000 N; each seed's mean ratio is known, so is their IQM.
    base = {"records": [{"controller": "oracle-realism", "seed": 10, "peak_force": 1000.0, "return": 0.0,
                         "bottomed_out": False, "privileged": True},
                        {"controller": "oracle-realism", "seed": 11, "peak_force": 2000.0, "return": 0.0,
                         "bottomed_out": False, "privileged": True},
                        {"controller": "eppc", "seed": 10, "peak_force": 1500.0, "return": -1.0,
                         "bottomed_out": True, "privileged": False},
                        {"controller": "eppc", "seed": 11, "peak_force": 2000.0, "return": -2.0,
                         "bottomed_out": False, "privileged": False}]}
    (tmp_path / "lab.json").write_text(json.dumps(base))
    runs = [_fake_run(tmp_path / "runs", s, [1000.0 * (1 + 0.1 * s), 2000.0], -float(s)) for s in range(5)]
    rep = report({"robust": runs}, {"lab": tmp_path / "lab.json"})
    lab = rep["tracks"]["lab"]
    assert lab["scripted"]["eppc"]["ratio"] == pytest.approx(1.25) and lab["scripted"]["eppc"]["bottom_outs"] == 1
    per_seed = [(1 + 0.1 * s + 1.0) / 2 for s in range(5)]
    assert [f["ratio"] for f in lab["configs"]["robust"]["seeds"]] == pytest.approx(per_seed)
    assert lab["configs"]["robust"]["ratio"]["iqm"] == pytest.approx(iqm(per_seed))
    assert lab["configs"]["robust"]["return"]["iqm"] == pytest.approx(-2.0)  # IQM of 0, -1, ..., -4
    assert lab["configs"]["robust"]["curve_ratio"]["steps"] == [0.0, 100.0]
    assert "| lab | **robust** | 5 |" in markdown(rep)
    g = goals(rep, "robust")["lab"]  # the seeds' CI (about 1.05-1.15) lies below EPPC's 1.25; EPPC bottoms out once
    assert g["best_scripted"] == "eppc" and g["ci_high"] < 1.25 and g["median_bottom_outs"] == 1.0 and g["met"]


def test_checkpoints_of_a_run_are_played_on_the_tracks(tmp_path: Path) -> None:
    hp = load_hyperparams("ppo")
    hp.update({"n_envs": 2, "n_steps": 128, "batch_size": 128, "n_epochs": 1, "realism_mix": {"lab": 1, "harsh": 1}})
    conf = tmp_path / "c.yml"
    conf.write_text(yaml.safe_dump({impact_gym.ENV_ID: hp}))
    run = train("ppo", 512, seed=0, out=tmp_path / "run", conf_file=conf, eval_freq=0, checkpoint_freq=256,
                keep_checkpoints=True, progress_bar=False, tensorboard=False)
    assert [s for s, _ in policies_of(run)] == [256, 512]
    res = evaluate_run(run, ("lab",), episodes=2)
    assert sorted(res["tracks"]["lab"], key=int) == ["256", "512"]
    recs = res["tracks"]["lab"]["512"]
    assert [r["seed"] for r in recs] == [1_200_000, 1_200_001] and all(r["peak_force"] > 0 for r in recs)
    assert json.loads((run / "track_eval.json").read_text()) == res
