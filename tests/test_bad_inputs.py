"""Every bad env input of ``benchmarks/bad_inputs.py`` (169: scenario, absorber, env arguments, realism,
randomization, actions, the vector env's actions and reset mask, reset seeds and options) is refused with a
one-line error naming its field; and the two found there: a non-numeric action and a non-boolean reset mask."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import impact_gym

_PATH = Path(__file__).resolve().parent.parent / "benchmarks" / "bad_inputs.py"
_spec = importlib.util.spec_from_file_location("impact_gym_bad_inputs", _PATH)
bad_inputs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bad_inputs)


def test_every_bad_input_is_refused_in_one_line_naming_its_field() -> None:
    verdicts = [(label, *bad_inputs.classify(field, call)) for label, field, call in bad_inputs.cases()]
    assert len(verdicts) >= 150
    assert [v for v in verdicts if v[1] != "clear"] == []


def test_the_classifier_tells_a_silent_acceptance_and_a_vague_error() -> None:
    """The benchmark's verdicts can fail: an accepted input, and an error that does not name the field."""
    assert bad_inputs.classify("action", lambda: None)[0] == "accepted"
    assert bad_inputs.classify("mass", lambda: float("x"))[0] == "unclear"


def test_a_non_numeric_action_names_the_action() -> None:
    env = gym.make(impact_gym.ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action must be numbers of shape \(1,\) or \(\), got str 'x'$"):
        env.step("x")


def test_a_reset_mask_that_is_not_boolean_is_refused() -> None:
    venv = gym.make_vec(impact_gym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"reset_mask must be booleans of shape \(4,\), got dtype float64"):
        venv.reset(options={"reset_mask": np.array([1.0, 0.5, 0.0, 2.0])})
    venv.reset(options={"reset_mask": np.array([True, False, False, True])})  # booleans as before
