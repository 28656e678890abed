"""``impact-gym train`` as a new user meets it: every bad input is one line on stderr and exit status 2; an existing
run is never overwritten by accident; Ctrl-C leaves a checkpoint that --resume continues; --timesteps says when
SB3 trains more than asked."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

import impact_gym
from impact_gym.agents.zoo_config import load_hyperparams
from impact_gym.baselines.cli import main

pytest.importorskip("stable_baselines3")

SHORT_PPO = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}
FAST = ["--eval-freq", "0", "--no-progress", "--no-tensorboard"]


def _conf(tmp_path: Path, name: str = "ppo.yml", **overrides) -> Path:
    hp = {**load_hyperparams("ppo"), **SHORT_PPO, **overrides}
    path = tmp_path / name
    path.write_text(yaml.safe_dump({impact_gym.ENV_ID: hp}))
    return path


def _fake_run(path: Path, algo: str) -> Path:
    path.mkdir(parents=True)
    (path / "model.zip").write_bytes(b"")
    (path / "agent.json").write_text(json.dumps({"algo": algo}))
    return path


def _error(capsys, argv: list[str]) -> str:
    capsys.readouterr()
    status = main(["train", *argv])
    err = capsys.readouterr().err.strip()
    assert status == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("impact-gym: error: "), err
    return err


def test_bad_inputs_are_one_line_errors(tmp_path: Path, capsys) -> None:
    out = ["--out", str(tmp_path / "new")]
    assert "learning_rat" in _error(capsys, [*out, "--conf-file", str(_conf(tmp_path, "typo.yml", learning_rat=1e-3))])
    bad_yaml = tmp_path / "bad.yml"
    bad_yaml.write_text(f"{impact_gym.ENV_ID}:\n  n_envs: [2\n  n_steps: 64\n")
    assert "not valid YAML at line" in _error(capsys, [*out, "--conf-file", str(bad_yaml)])
    sac_run = _fake_run(tmp_path / "sac_run", "sac")
    assert "trained with --algo sac" in _error(capsys, [*out, "--algo", "ppo", "--resume", str(sac_run)])
    assert "no such run directory" in _error(capsys, [*out, "--resume", str(tmp_path / "missing")])
    assert "--timesteps must be an integer >= 1, got 0" in _error(capsys, [*out, "--timesteps", "0"])
    assert "--n-envs must be an integer >= 1" in _error(capsys, [*out, "--n-envs", "0"])
    existing = _fake_run(tmp_path / "existing", "ppo")
    err = _error(capsys, ["--out", str(existing)])
    assert "holds a run already" in err and "--force" in err
    assert not (tmp_path / "new").exists()  # nothing was written by any of them


def test_timesteps_note_force_and_interrupt(tmp_path: Path, capsys, monkeypatch) -> None:
    conf = _conf(tmp_path)
    run = tmp_path / "run"
    assert main(["train", "--timesteps", "100", "--out", str(run), "--conf-file", str(conf), *FAST]) == 0
    err = capsys.readouterr().err
    # PPO collects whole rollouts of 64 x 2 = 128 env steps: 100 asked, 128 trained, and it says so.
    assert "trained 128 steps, 28 more than the 100 asked for" in err
    assert json.loads((run / "agent.json").read_text())["num_timesteps"] == 128
    _error(capsys, ["--timesteps", "100", "--out", str(run), "--conf-file", str(conf), *FAST])

    import stable_baselines3

    def interrupted(self, *args, **kwargs):
        self.num_timesteps += 64
        raise KeyboardInterrupt

    monkeypatch.setattr(stable_baselines3.PPO, "learn", interrupted)
    status = main(["train", "--timesteps", "1000", "--out", str(run), "--resume", str(run), "--conf-file",
                   str(conf), *FAST])
    assert status == 130
    assert f"checkpoint saved in {run}; continue with --resume {run}" in capsys.readouterr().err
    meta = json.loads((run / "agent.json").read_text())
    assert meta["interrupted"] is True and meta["num_timesteps"] == 192
    monkeypatch.undo()
    assert main(["train", "--timesteps", "100", "--out", str(run), "--conf-file", str(conf), "--force",
                 *FAST]) == 0  # --force trains a new run over it
    assert "interrupted" not in json.loads((run / "agent.json").read_text())
