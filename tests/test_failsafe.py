"""The fail-safe opening bound of eppc-robust (baselines/failsafe.py): a stuck valve that bottoms out without it
does not with it; the rollout agrees with the kernel and is monotone in the opening; on where valves stick only;
bad parameters name the field; each robust residual map builds its prior with the bound it was trained on."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import impact_gym
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.episode import run_episode
from impact_gym.baselines.eppc_robust import EPPCRobust, stuck_window_s
from impact_gym.baselines.failsafe import NO_SAFE, refresh_bound, stuck_stops
from impact_gym.physics.forces import stop_face
from impact_gym.physics.kernel import N_OUT, step_one
from impact_gym.physics.params import N_ODE, S_U1, S_V1


def stuck_at(t_s: float) -> dict:
    """Ideal sensors and valve, except that the valve sticks at ``t_s`` after first contact in every episode."""
    return {"profile": "ideal", "p_valve_stuck": 1.0, "fault_time_s": (t_s, t_s)}


@pytest.mark.parametrize("t_f", [0.012, 0.016])
def test_a_stuck_valve_bottoms_out_without_the_bound_and_not_with_it(t_f: float) -> None:
    """single-nominal (5 kg, 5 m/s), valve stuck mid-stroke: EPPC's opening then (13 mm^2) lets the object hit the
    end stop (about 30 kN); with the bound (on, as the profile says valves stick until t_f) it stops short of it."""
    env = gym.make(impact_gym.ENV_ID, realism=stuck_at(t_f))
    off = run_episode(env, make_controller("eppc-robust", env, failsafe_until_s=0.0), "single-nominal", seed=1).record
    ctrl = make_controller("eppc-robust", env)
    assert ctrl.failsafe_until_s == t_f
    on = run_episode(env, ctrl, "single-nominal", seed=1).record
    assert off["bottomed_out"] and off["peak_force"] > 20e3
    assert not on["bottomed_out"]
    assert on["peak_force"] < 0.3 * off["peak_force"]


@pytest.mark.parametrize("t_f", [0.012, 0.016])
@pytest.mark.parametrize("variant", [{"failsafe_plan": True}, {"failsafe_shrink_m": 0.005}])
def test_the_planned_variants_keep_the_guarantee(t_f: float, variant: dict) -> None:
    """The two planned forms of the hedge (hold the force reached when the bound binds; a shorter planned stroke
    while the valve may stick) only lower EPPC's wanted opening under the same bound: the stuck valve still stops
    the object short of the end stop."""
    env = gym.make(impact_gym.ENV_ID, realism=stuck_at(t_f))
    rec = run_episode(env, make_controller("eppc-robust", env, **variant), "single-nominal", seed=1).record
    assert not rec["bottomed_out"]
    assert rec["peak_force"] < 6e3  # about 30 kN when it bottoms out


def test_on_only_where_the_profile_draws_stuck_valves() -> None:
    """Its window is the profile's latest fault time where valves stick (harsh: 20 ms), else none: on ideal and lab
    no bound is kept and no rollout is played in a whole episode; on harsh both, and the rollout count restarts
    with each episode (the same episode twice counts the same)."""
    assert stuck_window_s("ideal") == stuck_window_s("lab") == 0.0
    assert stuck_window_s("harsh") == pytest.approx(0.02)
    for profile in ("ideal", "lab", "harsh"):
        env = gym.make(impact_gym.ENV_ID, realism=profile)
        ctrl = make_controller("eppc-robust", env)
        counts = []
        for _ in range(2):
            run_episode(env, ctrl, "single-nominal", seed=4)
            counts.append(ctrl.memory(0)["failsafe_rollouts"])
        if profile == "harsh":
            assert ctrl.failsafe_until_s == pytest.approx(0.02)
            assert "failsafe_bound" in ctrl.memory(0)
            assert counts[0] > 0 and counts[1] == counts[0]
        else:
            assert ctrl.failsafe_until_s == 0.0
            assert "failsafe_bound" not in ctrl.memory(0)
            assert counts == [0, 0]


def _estimate_mid_stroke(steps: int = 100):
    """eppc-robust's estimator after ``steps`` decisions of single-nominal on ideal sensors: (kernel state, row)."""
    env = gym.make(impact_gym.ENV_ID, realism=stuck_at(1.0))
    ctrl = make_controller("eppc-robust", env, failsafe_until_s=0.0)
    obs, _ = env.reset(seed=1, options={"scenario": "single-nominal"})
    for _ in range(steps):
        action, _ = ctrl.predict(obs)
        obs, *_ = env.step(action)
    arrays = ctrl._estimator_for(0).arrays
    return arrays[13].copy(), arrays[14].copy(), env.unwrapped.valve_area_max


def test_rollout_agrees_with_the_kernel_and_is_monotone_in_the_opening() -> None:
    """From a mid-stroke estimate: ``stuck_stops`` says safe exactly below one opening, ``refresh_bound`` finds
    it within its tolerance from any start, and the kernel (``step_one`` at 0.1 ms with its sub-steps) agrees:
    at the bound less a tolerance the object stops before the stop's face, at the bound plus two it reaches it."""
    state, prm, a_max = _estimate_mid_stroke()
    face = stop_face(prm)
    work, k, tmp = np.empty_like(state), np.empty((4, N_ODE)), np.empty(N_ODE)
    grid = np.linspace(0.0, a_max, 31)
    safe = [stuck_stops(state, prm, a, face, 0.0, work, k, tmp) for a in grid]
    assert safe[0] and not safe[-1]
    switch = safe.index(False)
    assert all(safe[:switch]) and not any(safe[switch:])  # monotone
    tol = a_max / 64
    for previous in (-2.0, NO_SAFE, 0.0, 0.5 * a_max, a_max):
        bound, rollouts = refresh_bound(state, prm, face, 0.0, a_max, tol, previous)
        assert grid[switch - 1] <= bound + tol and bound < grid[switch] and rollouts >= 1

    def reaches_face(area: float) -> bool:
        y, out = state.copy(), np.zeros(N_OUT)
        for _ in range(2000):
            step_one(y, prm, area, 1e-4, out)
            if y[S_U1] >= face:
                return True
            if y[S_V1] <= 0.0:
                return False
        return False

    bound, _ = refresh_bound(state, prm, face, 0.0, a_max, tol, -2.0)
    assert not reaches_face(bound - tol)
    assert reaches_face(bound + 2.0 * tol)


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [("failsafe_until_s", -1e-3, "in [0, 10] s"), ("failsafe_until_s", "20 ms", "in [0, 10] s"),
     ("failsafe_every", 0, "an integer in [1, 1000] decisions"), ("failsafe_every", 2.0, "an integer in [1, 1000]"),
     ("failsafe_every", True, "an integer in [1, 1000]"), ("failsafe_every", np.bool_(True), "an integer in [1, 1000]"),
     ("failsafe_every", np.int64(0), "an integer in [1, 1000]"), ("failsafe_every", np.float64(10.0), "an integer in"),
     ("failsafe_margin_sigmas", float("nan"), "in [0, 1000]"),
     ("failsafe_arrival_energy", 1.0, "in [0, 1)"), ("failsafe_plan", 1, "True or False"),
     ("failsafe_shrink_m", -1e-3, "in [0, stroke / 2) m"), ("failsafe_shrink_m", 0.05, "in [0, stroke / 2) m")],
)
def test_bad_failsafe_parameters_name_the_field(field: str, value, words: str) -> None:
    env = gym.make(impact_gym.ENV_ID)
    with pytest.raises(ValueError, match=rf"{field} must be {re.escape(words)}"):
        EPPCRobust.from_env(env, **{field: value})


@pytest.mark.parametrize("every", [np.int64(10), np.int32(5)])
def test_numpy_integer_refresh_periods_are_accepted(every) -> None:
    """A numpy integer (a value read from an array or a sweep) is an integer: accepted and stored as a Python int
    making the same decisions as the Python int."""
    env = gym.make(impact_gym.ENV_ID, realism="harsh")
    ctrl = EPPCRobust.from_env(env, failsafe_every=every)
    assert type(ctrl.failsafe_every) is int and ctrl.failsafe_every == int(every)
    rec = run_episode(env, ctrl, "single-nominal", seed=2).record
    ref = run_episode(env, EPPCRobust.from_env(env, failsafe_every=int(every)), "single-nominal", seed=2).record
    assert rec["peak_force"] == ref["peak_force"] and rec["valve_travel"] == ref["valve_travel"]


@pytest.mark.parametrize("bounded", [False, True])
def test_the_robust_residual_priors_have_the_bound_of_their_map(bounded: bool) -> None:
    """The ``eppc-robust-residual`` map (checkpoints trained before the bound) builds its prior with the bound
    off, harsh too; the bounded map (the shipped ``pretrained-robust``) as the harness builds eppc-robust."""
    from impact_gym.agents.robust_prior import RobustPrior

    env = gym.make(impact_gym.ENV_ID, realism="harsh")
    harness = make_controller("eppc-robust", env).failsafe_until_s
    assert harness > 0.0
    prior = RobustPrior(env.unwrapped.absorber, env.unwrapped.control_period_s, bounded=bounded)
    prior.resize(1)
    prior.begin(0, "harsh")
    assert prior._rows[0].failsafe_until_s == (harness if bounded else 0.0)
    assert make_controller("pretrained-robust", env).valve_action == "eppc-robust-bounded-residual"
