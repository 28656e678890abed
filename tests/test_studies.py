"""The reproducible studies under docs/experiments run end to end and measure what the README reports."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

STUDY = Path(__file__).resolve().parent.parent / "docs" / "experiments" / "eppc_identification.py"


def _load():
    spec = importlib.util.spec_from_file_location("eppc_identification", STUDY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_eppc_identification_study_runs_and_its_filters_act(capsys) -> None:
    """The study's table has one row per variant; the collision-triggered filter leaves a single impact alone
    (no collision: the same peak as EPPC) and changes the soft-contact preset (README: 1.07 against 1.20)."""
    study = _load()
    presets = ["single-nominal", "double-10.4ms-contact-high"]
    rows = {r["variant"]: r for r in study.study(["eppc", "collision-ema-2"], presets, episodes=2, seed=0)}
    assert rows["eppc"]["single-nominal"] == rows["collision-ema-2"]["single-nominal"]
    assert rows["collision-ema-2"]["double-10.4ms-contact-high"] < rows["eppc"]["double-10.4ms-contact-high"] - 0.05
    assert study.main(["--variants", "eppc", "--presets", "single-nominal", "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n| eppc |") == 1 and "random single" in out
    with pytest.raises(SystemExit):
        study.main(["--variants", "kalman"])
