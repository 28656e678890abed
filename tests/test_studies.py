"""The reproducible studies under docs/experiments run end to end and measure what the README reports."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

STUDY = Path(__file__).resolve().parent.parent / "docs" / "experiments" / "eppc_identification.py"


def _load_path(name: str) -> ModuleType:
    """A study script of docs/experiments, loaded as a module."""
    path = STUDY.parent / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _load() -> ModuleType:
    return _load_path(STUDY.stem)


def test_eppc_identification_study_runs_and_its_filters_act(capsys) -> None:
    """The study's table has one row per variant; the collision-triggered filter leaves a single impact alone
    (no collision: the same peak as EPPC) and changes the soft-contact preset (README: 1.07 against 1.20)."""
    study = _load()
    presets = ["single-nominal", "bouncing-10.4ms-contact-high"]
    rows = {r["variant"]: r for r in study.study(["eppc", "collision-ema-2"], presets, episodes=2, seed=0)}
    assert rows["eppc"]["single-nominal"] == rows["collision-ema-2"]["single-nominal"]
    assert rows["collision-ema-2"]["bouncing-10.4ms-contact-high"] < rows["eppc"]["bouncing-10.4ms-contact-high"] - 0.05
    assert study.main(["--variants", "eppc", "--presets", "single-nominal", "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n| eppc |") == 1 and "random single" in out
    with pytest.raises(SystemExit):
        study.main(["--variants", "kalman"])


@pytest.mark.xfail(strict=True, reason="env -v1: with the end stop the oracle's own peak on bouncing-10.4ms-contact-low"
                   " "
                   "includes the stop (3091 N), so EPPC's ratio there is 1.05-1.10, not 2.49; to be revisited with the "
                   "presets of issue 13 item 1")
def test_contact_observer_row_is_within_the_issue_bound() -> None:
    """The study's contact-observer variant keeps the soft-contact preset within 1.15 where EPPC is at 2.49."""
    study = _load()
    rows = {r["variant"]: r for r in study.study(["eppc", "contact-observer"], ["bouncing-10.4ms-contact-low"],
                                                 episodes=0, seed=0)}
    assert rows["eppc"]["bouncing-10.4ms-contact-low"] > 2.0
    assert rows["contact-observer"]["bouncing-10.4ms-contact-low"] <= 1.15


def test_bouncing_suite_file_is_what_the_generator_writes(tmp_path: Path) -> None:
    """docs/scenarios/bouncing_random.json is reproducible: the generator writes the same 40 double impacts, with
    contacts in the documented ranges, and every entry is a valid scenario."""
    import json

    from impact_gym.scenario import Scenario

    gen = _load_path("bouncing_suite")
    out = tmp_path / "suite.json"
    assert gen.main(["--out", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written == json.loads(gen.OUT.read_text())
    assert len(written) == 40
    for entry in written:
        sc = Scenario.from_dict({k: v for k, v in entry.items() if k != "name"})
        assert sc.has_second_impact
        assert 100.0 <= sc.contact_damping <= 5000.0 and 3e5 <= sc.contact_stiffness <= 3e6


@pytest.mark.xfail(strict=True, reason="env -v1: with the end stop the oracle's own peak on bouncing-10.4ms-contact-low"
                   " "
                   "includes the stop (3091 N), so EPPC's ratio there is 1.05-1.10, not 2.49; to be revisited with the "
                   "presets of issue 13 item 1")
def test_observer_sensitivity_study_separates_clean_from_noisy_sensors(capsys) -> None:
    """With ideal sensors the observer identifies object II on the soft-contact presets; with the lab profile's
    noise it makes no estimate and equals EPPC (README: 100 % against 0 %)."""
    sens = _load_path("observer_sensitivity")
    sens.PRESETS = ("bouncing-10.4ms-contact-low",)
    rows = {r["condition"]: r for r in sens.study(["ideal", "noise-1"], seeds=1)}
    assert rows["ideal"]["identified"] == 1.0 and rows["ideal"]["eppc_contact"] < 1.15 < rows["ideal"]["eppc"]
    assert rows["noise-1"]["identified"] == 0.0
    assert rows["noise-1"]["eppc_contact"] == rows["noise-1"]["eppc"]
    assert sens.main(["--conditions", "ideal", "--seeds", "1"]) == 0
    assert "| ideal | 100% |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        sens.main(["--conditions", "nope"])
