"""Packaging: the project adds one top-level import name, ``impact_gym``.

The folders ``baselines/`` and ``agents/`` install as ``impact_gym.baselines`` and ``impact_gym.agents``
(setuptools ``package-dir``), so ``import agents`` (the OpenAI Agents SDK's name) and ``import baselines``
(OpenAI Baselines') never find ours, and a user's own ``agents/`` folder cannot shadow them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

_PROBE = """
import importlib.util, json
out = {}
for name in ("agents", "baselines", "impact_gym.agents", "impact_gym.baselines", "impact_gym.agents.policy",
             "impact_gym.baselines.cli"):
    try:
        spec = importlib.util.find_spec(name)
    except ModuleNotFoundError:
        spec = None
    out[name] = None if spec is None else spec.origin
print(json.dumps(out))
"""


def _probe(cwd: Path) -> dict[str, str | None]:
    res = subprocess.run([sys.executable, "-c", _PROBE], cwd=cwd, capture_output=True, text=True, check=True)
    return json.loads(res.stdout)


def _ours(origin: str | None) -> bool:
    return origin is not None and Path(origin).resolve().is_relative_to(REPO)


def test_agents_and_baselines_are_not_top_level_names_outside_the_repository(tmp_path: Path) -> None:
    found = _probe(tmp_path)
    assert not _ours(found["agents"]), found
    assert not _ours(found["baselines"]), found
    # The same folders, under the one import name.
    assert found["impact_gym.agents"] is not None
    assert Path(found["impact_gym.agents"]).parent.name == "agents"
    assert Path(found["impact_gym.baselines"]).parent.name == "baselines"
    assert found["impact_gym.agents.policy"] is not None and found["impact_gym.baselines.cli"] is not None


def test_a_local_agents_folder_does_not_shadow_ours(tmp_path: Path) -> None:
    # A user's working directory with its own ``agents`` package (as the Agents SDK's examples have).
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "__init__.py").write_text("")
    found = _probe(tmp_path)
    assert Path(found["agents"]).resolve() == (tmp_path / "agents" / "__init__.py").resolve()
    assert Path(found["impact_gym.agents"]).parent.name == "agents"
    assert not Path(found["impact_gym.agents"]).resolve().is_relative_to(tmp_path.resolve())


def test_the_console_script_runs_outside_the_repository(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "impact_gym.baselines", "--help"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "train" in res.stdout  # the agents' subcommand is found through impact_gym.agents


def test_version_comes_from_the_package_metadata(capsys) -> None:
    import importlib.metadata

    import pytest

    import impact_gym
    from impact_gym.baselines.cli import main

    assert impact_gym.__version__ == importlib.metadata.version("impact-gym")
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"impact-gym {impact_gym.__version__}"


def test_run_files_record_the_installed_version() -> None:
    import impact_gym
    from impact_gym.baselines.evaluate import evaluate
    from impact_gym.baselines.suites import paper_suite

    run = evaluate(["passive"], paper_suite()[:1], progress=False, keep_traces=False)
    assert run.meta["impact_gym_version"] == impact_gym.__version__


def test_distribution_metadata() -> None:
    """SPDX license, typed, classifiers, and torch as a floor (the exact build is in constraints.txt)."""
    import importlib.metadata

    md = importlib.metadata.metadata("impact-gym")
    assert md["License-Expression"] == "MIT"
    assert "Typing :: Typed" in md.get_all("Classifier")
    assert (REPO / "impact_gym" / "py.typed").is_file()
    torch = [r.split(";")[0] for r in importlib.metadata.requires("impact-gym") if r.startswith("torch")]
    assert torch and all("==" not in r and ">=" in r for r in torch), torch
    assert "torch==" in (REPO / "constraints.txt").read_text()
    assert "-c constraints.txt" in (REPO / "Makefile").read_text()


def test_every_package_folder_is_installed() -> None:
    """pyproject.toml lists the packages (package-dir maps the folders): a new subpackage must be listed too, or a
    wheel installs without it while the editable install still finds it."""
    import tomllib

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = set()
    for package, folder in config["package-dir"].items():
        for init in (REPO / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(REPO / folder).parts
            found.add(".".join([package, *rel]))
    assert found <= listed, f"packages missing from pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"
