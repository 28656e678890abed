"""Files from users are data: crafted model zips, pickles and YAML run no code without --trust-model.

Every hostile file would create a marker file when its payload runs; each test first shows the payload is live
(the plain loader creates the marker), then that the project's loader, the CLI and training do not, and that
the refusal is one line naming the file and the way out (``--trust-model``). The shipped agents load without
pickle and act exactly as with it (golden policy inputs and outputs recorded with the former pickle loader).
"""

from __future__ import annotations

import json
import pickle
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hostile import escape_string, hostile_yaml, pickle_payload, serialized_zip, torch_zip, write_pickle

import impact_gym
from impact_gym.agents.literal_kwargs import LiteralError, parse_kwargs
from impact_gym.agents.policy import AgentController
from impact_gym.agents.trust import UntrustedFileError
from impact_gym.baselines.cli import main

REPO = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).parent / "data" / "pretrained_policy_io.npz"


@pytest.fixture(scope="module")
def clean_zip(tmp_path_factory) -> Path:
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make(impact_gym.ENV_ID), n_steps=64, batch_size=32, seed=0, device="cpu",
                learning_rate=lambda p: 3e-4 * p, policy_kwargs={"net_arch": [8]})
    path = tmp_path_factory.mktemp("clean") / "model.zip"
    model.save(path)
    return path


@pytest.fixture()
def marker(tmp_path: Path) -> Path:
    return tmp_path / "PAYLOAD_RAN"


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    lines = [ln for ln in err.splitlines() if ln.startswith("impact-gym: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def _scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "one.json"
    path.write_text(json.dumps([{"name": "short", "mass": 5.0, "velocity": 3.0}]))
    return path


def test_payloads_are_live(clean_zip: Path, marker: Path, tmp_path: Path) -> None:
    """Control: each crafted file runs its payload under the plain loader (so the tests below are not vacuous)."""
    import torch
    import torch.nn as nn
    from stable_baselines3 import PPO

    pickle.loads(pickle_payload(marker))
    assert marker.exists()
    marker.unlink()
    with pytest.raises(Exception), warnings.catch_warnings():  # noqa: B017 - the data is garbage once unpickled
        warnings.simplefilter("ignore")
        PPO.load(serialized_zip(clean_zip, tmp_path / "h.zip", marker), device="cpu")
    assert marker.exists()
    marker.unlink()
    import io
    import zipfile

    with zipfile.ZipFile(torch_zip(clean_zip, tmp_path / "t.zip", marker)) as zf:
        torch.load(io.BytesIO(zf.read("policy.pth")), weights_only=False)
    assert marker.exists()
    marker.unlink()
    # The former agents/train.py: eval with no builtins, dict and nn in scope.
    eval(escape_string(marker), {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307 - the control
    assert marker.exists()


def test_serialized_zip_entries_never_run(clean_zip: Path, marker: Path, tmp_path: Path) -> None:
    hostile = serialized_zip(clean_zip, tmp_path / "hostile.zip", marker)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no SB3 "could not deserialize" warning: nothing was deserialised
        agent = AgentController.load(hostile)
        clean = AgentController.load(clean_zip)
    assert not marker.exists()
    # It is the real policy: the tensors and spaces are the file's.
    obs = np.random.default_rng(0).normal(size=(16, 9)).astype(np.float32)
    np.testing.assert_array_equal(agent.predict(obs)[0], clean.predict(obs)[0])
    assert agent.model.action_space == clean.model.action_space
    # An entry the loader cannot replace by data is refused, naming it; nothing runs.
    extra = serialized_zip(clean_zip, tmp_path / "extra.zip", marker, extra_key="my_hook")
    with pytest.raises(UntrustedFileError, match="my_hook.*--trust-model"):
        AgentController.load(extra)
    assert not marker.exists()


def test_pickled_tensors_never_run(clean_zip: Path, marker: Path, tmp_path: Path) -> None:
    hostile = torch_zip(clean_zip, tmp_path / "hostile.zip", marker)
    with pytest.raises(UntrustedFileError, match="policy.pth is not a tensor file.*--trust-model"):
        AgentController.load(hostile)
    assert not marker.exists()


def test_a_readable_field_cannot_name_an_arbitrary_class(clean_zip: Path, tmp_path: Path) -> None:
    import zipfile

    with zipfile.ZipFile(clean_zip) as zf:
        data = json.loads(zf.read("data"))
    data["policy_kwargs"] = {":type:": "<class 'dict'>", ":serialized:": "eA==",
                             "activation_fn": "<class 'os.system'>", "net_arch": [8]}
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(clean_zip) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, json.dumps(data) if item.filename == "data" else zin.read(item.filename))
    with pytest.raises(UntrustedFileError, match="'os.system' is not allowed"):
        AgentController.load(bad)


def test_cli_eval_of_hostile_model_files(clean_zip: Path, marker: Path, tmp_path: Path, capsys) -> None:
    scenarios = _scenario_file(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    serialized_zip(clean_zip, run / "model.zip", marker)
    # The zip's pickles are ignored: the model evaluates, nothing runs.
    assert main(["eval", "--controller", str(run / "model.zip"), "--scenarios", str(scenarios),
                 "--no-progress"]) == 0
    assert not marker.exists()
    # A pickled vecnormalize.pkl beside it is refused in one line, naming the file and --trust-model.
    write_pickle(run / "vecnormalize.pkl", marker)
    assert main(["eval", "--controller", str(run), "--scenarios", str(scenarios), "--no-progress"]) == 2
    _one_line_error(capsys, "vecnormalize.pkl", "pickle", "--trust-model")
    assert not marker.exists()
    # A pickled tensor file: one line, exit 2.
    torch_zip(clean_zip, run / "model.zip", marker)
    (run / "vecnormalize.pkl").unlink()
    assert main(["eval", "--controller", str(run), "--scenarios", str(scenarios), "--no-progress"]) == 2
    _one_line_error(capsys, "model.zip", "policy.pth is not a tensor file")
    assert not marker.exists()


def test_trust_model_is_the_only_way_and_it_warns(clean_zip: Path, marker: Path, tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.zip").write_bytes(clean_zip.read_bytes())
    write_pickle(run / "vecnormalize.pkl", marker)
    status = main(["eval", "--controller", str(run), "--scenarios", str(_scenario_file(tmp_path)), "--no-progress",
                   "--trust-model"])
    assert marker.exists()  # the user said they trust it: the pickle ran (and then was not a VecNormalize)
    assert status == 2
    err = capsys.readouterr().err
    warning = [ln for ln in err.splitlines() if ln.startswith("impact-gym: warning: --trust-model")]
    assert warning and "can run any code" in warning[0] and "Traceback" not in err


def test_hostile_yaml_runs_no_shell_command(marker: Path, tmp_path: Path, capsys) -> None:
    from impact_gym.agents.zoo_config import load_hyperparams

    base = load_hyperparams("ppo")
    for field in ("policy_kwargs", "normalize"):
        conf = hostile_yaml(tmp_path / f"{field}.yml", base, impact_gym.ENV_ID, marker, field=field)
        status = main(["train", "--algo", "ppo", "--conf-file", str(conf), "--out", str(tmp_path / "out"),
                       "--timesteps", "64", "--eval-freq", "0", "--no-progress", "--no-tensorboard"])
        assert status == 2
        _one_line_error(capsys, field, "not a literal")
        assert not marker.exists()
        assert not (tmp_path / "out").exists()  # refused before anything was built


def test_literal_parser_reads_every_shipped_hyperparameter_file() -> None:
    """Same values as Python would give for the project's own YAML (the literal grammar covers them)."""
    import yaml

    files = sorted((REPO / "agents").glob("**/*.yml"))
    assert len(files) >= 10
    for path in files:
        hp = next(iter(yaml.safe_load(path.read_text()).values()))
        for field in ("policy_kwargs", "normalize"):
            if isinstance(hp.get(field), str):
                assert parse_kwargs(hp[field], field) == eval(hp[field], {"dict": dict})  # noqa: S307 - ours


@pytest.mark.parametrize("spec, accepted", [
    ("dict(activation_fn=nn.ReLU, net_arch=[64, 64])", True),
    ("dict(optimizer_class=th.optim.AdamW, optimizer_kwargs=dict(eps=1e-5))", True),
    ({"activation_fn": "Tanh", "net_arch": {"pi": [8], "vf": [8]}}, True),
    ("dict(activation_fn=nn.Module)", False),
    ("dict(x=__import__('os'))", False),
    ("dict(x=open('f'))", False),
    ("dict(**{'a': 1})", False),
    ("[1, 2]", False),
    ("dict(x=lambda: 0)", False),
    ({"activation_fn": "os.system"}, False),
])
def test_literal_parser_whitelist(spec, accepted: bool) -> None:
    if accepted:
        import torch.nn as nn

        out = parse_kwargs(spec, "policy_kwargs")
        assert out.get("activation_fn", nn.ReLU) in (nn.ReLU, nn.Tanh)
    else:
        with pytest.raises(LiteralError, match="policy_kwargs"):
            parse_kwargs(spec, "policy_kwargs")


def test_resume_refuses_pickled_files_of_an_older_run(tmp_path: Path, marker: Path, clean_zip: Path) -> None:
    from impact_gym.agents.train import train

    old = tmp_path / "old"
    old.mkdir()
    (old / "model.zip").write_bytes(clean_zip.read_bytes())
    write_pickle(old / "vecnormalize.pkl", marker)
    with pytest.raises(UntrustedFileError, match="vecnormalize.pkl.*--trust-model"):
        train("ppo", 128, seed=0, out=tmp_path / "new", resume=old, eval_freq=0, progress_bar=False,
              tensorboard=False)
    assert not marker.exists()


@pytest.mark.parametrize("name", ["pretrained", "pretrained_ppo", "pretrained_robust"])
def test_shipped_agents_act_as_with_the_pickle_loader(name: str) -> None:
    """Golden inputs/outputs of the policies, recorded with SB3's pickle load and the former vecnormalize.pkl
    (6 episodes of each agent); the data-only loader gives the same actions to the bit."""
    run = REPO / "agents" / name
    assert not list(run.glob("*.pkl"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        agent = AgentController.load(run)
    golden = np.load(GOLDEN)
    raw, _ = agent.model.predict(agent.normalise(golden[f"{name}_stacked"]), deterministic=True)
    assert raw.dtype == golden[f"{name}_raw_action"].dtype
    assert raw.tobytes() == golden[f"{name}_raw_action"].tobytes()


def test_tune_hands_rl_zoo3_only_data(marker: Path, tmp_path: Path, capsys) -> None:
    """``impact-gym tune`` passes the YAML to rl-zoo3, which evaluates its strings and imports the classes it
    names: the file is vetted first (refused in one line before rl-zoo3 starts; nothing runs)."""
    import yaml

    from impact_gym.agents.zoo_config import load_hyperparams

    base = load_hyperparams("ppo")
    tune = ["tune", "--storage", f"sqlite:///{tmp_path / 'db.sqlite'}", "--study-name", "s", "--timesteps", "64",
            "--conf-file"]
    hostile = {
        "policy_kwargs": hostile_yaml(tmp_path / "pk.yml", base, impact_gym.ENV_ID, marker),
        "monitor_kwargs": hostile_yaml(tmp_path / "mk.yml", base, impact_gym.ENV_ID, marker, field="monitor_kwargs"),
    }
    for key, value in (("env_wrapper", [{"os.system": {}}]), ("callback", "subprocess.Popen"),
                       ("policy", "evil.module.Policy"), ("replay_buffer_class", "HerReplayBuffer")):
        hostile[key] = tmp_path / f"{key}.yml"
        hostile[key].write_text(yaml.safe_dump({impact_gym.ENV_ID: {**base, key: value}}))
    hostile["a .py file"] = tmp_path / "conf.py"
    hostile["a .py file"].write_text(f"open({str(marker)!r}, 'w').close()\nhyperparams = {{}}\n")
    for what, conf in hostile.items():
        assert main([*tune, str(conf)]) == 2, what
        _one_line_error(capsys, "--conf-file")
        assert not marker.exists()
        assert not (tmp_path / "db.sqlite").exists()  # refused before rl-zoo3 or Optuna started
    # The project's own files pass.
    from impact_gym.agents.literal_kwargs import check_zoo_section

    for path in sorted((REPO / "agents" / "hyperparams").glob("**/*.yml")):
        check_zoo_section(next(iter(yaml.safe_load(path.read_text()).values())), str(path))
