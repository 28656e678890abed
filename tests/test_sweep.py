"""Multi-seed sweeps (impact-gym sweep) and the Optuna search through rl-zoo3 (impact-gym tune), end to end on
tiny budgets: a few hundred env steps per run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from impact_gym import ENV_ID  # noqa: E402
from impact_gym.agents.sweep_config import apply_overrides, load_sweep_config, parse_seeds  # noqa: E402
from impact_gym.baselines.cli import main  # noqa: E402

BASE = f"""\
{ENV_ID}:
  n_envs: 2
  n_timesteps: 256
  policy: 'MlpPolicy'
  normalize: true
  env_wrapper: impact_gym.agents.features.AbsorberFeatures
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {{net_arch: [16, 16]}}
"""
SWEEP = """\
algo: ppo
hyperparams: base.yml
timesteps: 256
eval_freq: 128
eval_episodes: 2
grid:
  learning_rate: [0.001, 0.0003]
heldout:
  episodes: 3
  tracks: [ideal, lab]
"""


def write_sweep(tmp_path: Path, text: str = SWEEP) -> Path:
    (tmp_path / "base.yml").write_text(BASE)
    path = tmp_path / "sweep.yml"
    path.write_text(text)
    return path


def test_seeds_and_overrides() -> None:
    assert parse_seeds("0-4,10") == [0, 1, 2, 3, 4, 10]
    assert parse_seeds("3") == [3] and parse_seeds("2,2,1") == [2, 1]
    for bad in ("", "a", "5-2", "-1", "0-"):
        with pytest.raises(ValueError, match="--seeds must be"):
            parse_seeds(bad)
    section = {"gamma": 0.99, "env_kwargs": {"realism": "ideal"}}
    assert apply_overrides(section, {"gamma": 0.9, "env_kwargs.realism": "lab"}) == \
        {"gamma": 0.9, "env_kwargs": {"realism": "lab"}}
    assert section["env_kwargs"]["realism"] == "ideal"  # a copy
    with pytest.raises(ValueError, match="'gamma' is not a mapping"):
        apply_overrides(section, {"gamma.x": 1})


@pytest.mark.parametrize(("text", "match"), [
    ("algo: ppo\ntimesteps: 10\nlr: 3\n", r"unknown key\(s\) \['lr'\]"),
    ("algo: a2c\ntimesteps: 10\n", "'algo' must be one of"),
    ("algo: ppo\n", "'timesteps' .* is required"),
    ("algo: ppo\ntimesteps: -5\n", "'timesteps' must be an integer >= 1"),
    ("timesteps: 10\ngrid: {learning_rate: []}\n", "non-empty list"),
    ("timesteps: 10\nheldout: {tracks: [moon]}\n", "'heldout.tracks' must be"),
    ("timesteps: 10\nhyperparams: nope.yml\n", "'hyperparams': no such file"),
    ("timesteps: 10\nheldout: {episodes: 101}\n", r"'episodes' must be an integer in \[1, 100\]"),
    ("!!python/object/apply:os.system ['echo hi']\n", "not valid YAML"),  # data only: safe_load builds nothing
])
def test_bad_sweep_files_name_the_field(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        load_sweep_config(write_sweep(tmp_path, text))


def test_grid_configurations(tmp_path: Path) -> None:
    cfg = load_sweep_config(write_sweep(tmp_path, SWEEP + "n_envs: 2\n").parent / "sweep.yml")
    assert list(cfg.configurations()) == ["learning_rate=0.001", "learning_rate=0.0003"]
    assert cfg.heldout.tracks == ("ideal", "lab") and cfg.n_envs == 2 and cfg.timesteps == 256


@pytest.mark.slow
def test_sweep_trains_every_seed_aggregates_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    conf, out = write_sweep(tmp_path), tmp_path / "out"
    argv = ["sweep", "--config", str(conf), "--seeds", "0-1", "--out", str(out), "--workers", "2", "--no-progress"]
    assert main(argv) == 0
    data = json.loads((out / "sweep.json").read_text())
    runs = data["runs"]
    assert [(r["config"], r["seed"]) for r in runs] == [("learning_rate=0.001", 0), ("learning_rate=0.001", 1),
                                                         ("learning_rate=0.0003", 0), ("learning_rate=0.0003", 1)]
    for r in runs:
        assert set(r["heldout"]) == {"ideal", "lab"} and r["heldout"]["lab"]["n"] == 3
        assert (Path(r["run_dir"]) / "model.zip").is_file()
        trained = json.loads((Path(r["run_dir"]) / "agent.json").read_text())
        assert trained["seed"] == r["seed"] and trained["num_timesteps"] >= 256
    # Different seeds train different policies: the held-out scores differ.
    assert runs[0]["heldout"]["ideal"]["peak_force_ratio"] != runs[1]["heldout"]["ideal"]["peak_force_ratio"]
    agg = data["aggregate"]["learning_rate=0.001"]["lab"]["peak_force_ratio"]
    seeds = sorted(r["heldout"]["lab"]["peak_force_ratio"] for r in runs[:2])
    assert agg["n"] == 2 and agg["iqm"] == pytest.approx(sum(seeds) / 2)  # IQM of 2 values: their mean
    assert agg["ci_low"] == pytest.approx(seeds[0]) and agg["ci_high"] == pytest.approx(seeds[1])
    band = data["curves"]["learning_rate=0.001"]["return"]
    assert band["steps"] == [128.0, 256.0] and band["n"] == [2, 2]
    assert all(math.isfinite(v) for v in band["iqm"])
    assert (out / "curves.png").stat().st_size > 0 and "IQM [95 % CI]" in (out / "summary.md").read_text()
    assert "0 of 4 runs reused" in capsys.readouterr().out

    # Interrupted sweep: one run has no result yet; the same command trains only that one.
    victim = Path(runs[3]["run_dir"]) / "result.json"
    victim.unlink()
    model = Path(runs[3]["run_dir"]) / "model.zip"
    trained_at = model.stat().st_mtime_ns
    assert main(argv) == 0
    assert "3 of 4 runs reused" in capsys.readouterr().out
    assert model.stat().st_mtime_ns == trained_at  # its model was complete: scored again, not trained again
    assert victim.is_file()
    again = json.loads((out / "sweep.json").read_text())
    assert [r["heldout"] for r in again["runs"][:3]] == [r["heldout"] for r in runs[:3]]
    # Another budget in the same directory is refused, not mixed with the old runs.
    conf.write_text(SWEEP.replace("timesteps: 256", "timesteps: 512"))
    assert main(argv) == 2
    assert "written by another sweep" in capsys.readouterr().err


@pytest.mark.slow
def test_tune_searches_with_an_sqlite_storage(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    optuna = pytest.importorskip("optuna")
    (tmp_path / "base.yml").write_text(BASE)
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    argv = ["tune", "--conf-file", str(tmp_path / "base.yml"), "--storage", storage, "--study-name", "tiny",
            "--trials", "2", "--timesteps", "256", "--n-evaluations", "1", "--eval-episodes", "2", "--sampler",
            "random", "--pruner", "none", "--log-folder", str(tmp_path / "logs")]
    assert main(argv) == 0
    study = optuna.load_study(study_name="tiny", storage=storage)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 2 and all(math.isfinite(t.value) for t in done)
    assert {"n_steps_pow", "batch_size_pow", "learning_rate"} <= set(done[0].params)  # rl-zoo3 PPO sampler
    assert "best of 2 complete trials" in capsys.readouterr().out
    # A second command on the same storage and study adds its trials to it (how many machines share a search).
    assert main([*argv[:-2], "--log-folder", str(tmp_path / "logs2"), "--trials", "1"]) == 0
    assert len(optuna.load_study(study_name="tiny", storage=storage).trials) == 3
    with pytest.raises(SystemExit):
        main(["tune", "--timesteps", "10", "--study-name", "x"])  # --storage is required
    assert main([*argv[:3], "--storage", "study.db", *argv[5:]]) == 2
    assert "--storage must be a database URL" in capsys.readouterr().err
