"""The peak-force reward term (agents/peak_reward.py) sums to -w P / F_ref over every episode."""

from __future__ import annotations

import numpy as np
import pytest

from impact_gym.agents.peak_reward import VecPeakReward
from impact_gym.agents.vec_adapter import NativeVecEnv
from impact_gym.physics.params import AbsorberParams


def test_peak_term_telescopes_to_the_episode_peak_over_the_reference_force() -> None:
    n, w = 3, 2.0
    plain = NativeVecEnv(n, seed=21)
    native = NativeVecEnv(n, seed=21)
    shaped = VecPeakReward(native, native.venv.unwrapped.simulator, w)
    plain.reset()
    shaped.reset()
    rng = np.random.default_rng(3)
    stroke = AbsorberParams().stroke_m
    extra = np.zeros(n)
    checked = 0
    for _ in range(20_000):
        a = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
        plain.step_async(a)
        shaped.step_async(a)
        _, r0, d0, i0 = plain.step_wait()
        _, r1, d1, i1 = shaped.step_wait()
        assert np.array_equal(d0, d1)
        extra += r1.astype(np.float64) - r0
        assert np.all(r1 <= r0 + 1e-6)  # a penalty: never a bonus
        for i in np.flatnonzero(d1):
            f_ref = i1[i]["impact_energy"] / stroke
            assert extra[i] == pytest.approx(-w * i1[i]["peak_force"] / f_ref, rel=1e-4)
            extra[i] = 0.0
            checked += 1
        if checked >= 2 * n:
            break
    assert checked >= 2 * n  # a first and a later (autoreset) episode of several sub-envs


def test_bad_weight_is_refused() -> None:
    venv = NativeVecEnv(1, seed=0)
    with pytest.raises(ValueError, match="peak_reward"):
        VecPeakReward(venv, venv.venv.unwrapped.simulator, -1.0)
