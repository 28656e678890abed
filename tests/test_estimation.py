"""The state estimator (baselines.estimation): recovery of known mass, biases, leak, valve lag and a stuck valve
on synthetic episodes, innovation consistency on ``lab``, parameter validation."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

import impact_gym
from impact_gym.baselines.eppc import EPPC
from impact_gym.baselines.estimation import EstimatorParams, StateEstimator
from impact_gym.observation import OBS_SCALES


def run(realism, scenario="single-nominal", seed: int = 0, steps: int | None = None, **overrides):
    """One EPPC episode with the estimator alongside (fed EPPC's commands); the estimator and the draw."""
    env = gym.make(impact_gym.ENV_ID, realism=realism)
    base = env.unwrapped
    est = StateEstimator(EstimatorParams.from_realism(realism, **overrides), base.absorber, base.valve_area_max,
                         base.control_period_s)
    ctrl = EPPC.from_env(env)
    obs, _ = env.reset(seed=seed, options={"scenario": scenario})
    draw = base.simulator.realism.draws[0] if base.simulator.realism is not None else None
    nis, k = [], 0
    while True:
        est.update(obs.astype(np.float64) * OBS_SCALES)
        nis.append(est.estimate_dict()["nis"])
        action, _ = ctrl.predict(obs)
        est.command((float(action[0]) + 1.0) / 2.0 * base.valve_area_max)
        obs, _, term, trunc, _ = env.step(action)
        k += 1
        if term or trunc or (steps is not None and k >= steps):
            break
    env.close()
    return est, draw, np.array(nis)


def test_recovers_the_mass_and_the_motion_biases() -> None:
    """lab sensors on a 5 kg single impact: 1/M within 5 %, the accelerometer's bias within 0.3 m/s^2 (bound 1),
    the displacement's within 1e-5 m."""
    est, draw, _ = run("lab", seed=3, steps=200)
    e = est.estimate_dict()
    assert 1.0 / e["inverse_mass_per_kg"] == pytest.approx(5.0, rel=0.05)
    assert e["bias_acceleration_m_s2"] == pytest.approx(draw.bias[2], abs=0.3)
    assert e["bias_displacement_m"] == pytest.approx(draw.bias[0], abs=1e-5)


def test_recovers_a_known_leak_area() -> None:
    """1 mm^2 of leak, otherwise ideal: the bottom chamber's mass deficit gives it within 5 %."""
    est, _, _ = run({"leak_area_m2": 1e-6})
    assert est.estimate_dict()["leak_area_m2"] == pytest.approx(1e-6, rel=0.05)


@pytest.mark.parametrize("tau_s", [0.1e-3, 0.35e-3])
def test_recovers_a_known_valve_lag(tau_s: float) -> None:
    """A first-order valve lag, lab's sensors on the valve channel: identified within 15 % from the bank."""
    realism = {"profile": "lab", "valve_tau_s": tau_s}
    est, _, _ = run(realism, valve_tau_range_s=(0.0, 0.3e-3))
    assert est.estimate_dict()["valve_tau_s"] == pytest.approx(tau_s, rel=0.15)


def test_detects_a_stuck_valve() -> None:
    """A valve stuck 3 ms after the first contact: detected as stuck, at the opening where it stuck."""
    realism = {"profile": "lab", "p_valve_stuck": 1.0, "fault_time_s": 3e-3}
    est, _, _ = run(realism, scenario="double-10.4ms")
    e = est.estimate_dict()
    assert e["valve_fault"] == "stuck"
    healthy, _, _ = run("lab", scenario="double-10.4ms")
    assert healthy.estimate_dict()["valve_fault"] == "none"


def test_detects_a_weakened_valve() -> None:
    """A valve whose maximum drops to 20 % of A_max (6 mm^2) at the first contact: reduced, maximum near 6 mm^2."""
    realism = {"profile": "lab", "p_valve_reduced": 1.0, "fault_time_s": 0.0, "fault_max_opening_frac": 0.2}
    est, _, _ = run(realism)
    e = est.estimate_dict()
    assert e["valve_fault"] == "reduced_max"
    assert e["valve_max_opening_m2"] == pytest.approx(6e-6, abs=0.7e-6)


def test_innovations_match_the_covariance_on_lab() -> None:
    """NIS of the motion channels (3 per sample) over whole lab episodes (the end stop included: the motion model
    carries its nominal force) with the profile's nominal noise (scale 1): the mean within the two-sided 99 %
    chi-square band of its sample count; the drawn scale (0.5-1.5) gives the ensemble mean within 25 % of 3.
    (Over the steps before the stop alone the mean is 2.81, just under the band: the filter is slightly
    conservative there; docs/robust_control.md.)"""
    nominal = {"profile": "lab", "noise_scale": 1.0}
    samples = np.concatenate([run(nominal, seed=s)[2][1:] for s in range(4)])
    n = samples.size
    lo, hi = stats.chi2.ppf([0.005, 0.995], 3 * n) / n
    assert lo <= samples.mean() <= hi, (samples.mean(), lo, hi)
    drawn = np.concatenate([run("lab", seed=s)[2][1:] for s in range(4)])
    assert drawn.mean() == pytest.approx(3.0, rel=0.25)


def test_estimates_stay_finite_under_harsh_sensors() -> None:
    est, _, _ = run("harsh", scenario="double-6.8ms", seed=1)
    assert all(math.isfinite(v) for k, v in est.estimate_dict().items() if k != "valve_fault")


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("noise_std_a", -1.0, ">= 0"),
        ("valve_tau_range_s", (0.3, 0.1), "low <= high"),
        ("valve_max_dead_steps", 11, "[0, 10]"),
        ("prior_mass_kg", 0.0, "(0, 1000]"),
        ("change_gate", float("nan"), "finite"),
        ("fault_steps", 1.5, "integer"),
        ("transient_velocity_walk_m_s2", -1.0, "[0, 1e4]"),
    ],
)
def test_bad_parameters_name_the_field(field: str, value, words: str) -> None:
    with pytest.raises(ValueError, match=rf"EstimatorParams\.{field} must be .*{__import__('re').escape(words)}"):
        EstimatorParams(**{field: value})


def test_estimator_rejects_a_bad_control_period() -> None:
    with pytest.raises(ValueError, match="control_period_s must be > 0 s"):
        StateEstimator(EstimatorParams(), None, 30e-6, 0.0)


@pytest.mark.parametrize("scenario", ["single-viscous", "bouncing-10.4ms-contact-low"])
def test_on_ideal_sensors_the_estimate_is_the_measurement(scenario: str) -> None:
    """No realism (noise at its floor, no delay): displacement, velocity, deceleration and pressures estimated
    equal the measured ones, through a second impact's transient too (the filter's constraints stay consistent)."""
    env = gym.make(impact_gym.ENV_ID)
    base = env.unwrapped
    est = StateEstimator(EstimatorParams.from_realism("ideal"), base.absorber, base.valve_area_max,
                         base.control_period_s)
    ctrl = EPPC.from_env(env)
    obs, _ = env.reset(seed=0, options={"scenario": scenario})
    while True:
        z = obs.astype(np.float64) * OBS_SCALES
        e = est.update(z)
        # within a few noise floors (1e-8 m, 1e-6 m/s, 1e-3 m/s^2, 0.1 Pa) of the measurement
        assert np.all(np.abs(e[:5] - z[:5]) <= np.array([1e-6, 1e-4, 1e-2, 10.0, 10.0])), (e[:5], z[:5])
        action, _ = ctrl.predict(obs)
        est.command((float(action[0]) + 1.0) / 2.0 * base.valve_area_max)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break


def test_velocity_follows_a_second_impact_on_lab() -> None:
    """Object II's collision changes object I's velocity within a few samples; during the collision's transient
    the velocity walks too (``transient_velocity_walk_m_s2``), so 0.5-3 ms after the arrival the estimate is
    within 11 mm/s of the truth (about two lab noise stds; mean over 3 draws of the largest error: 7.4 mm/s),
    half the error without the walk (14.3 mm/s)."""

    def worst_error(seed: int, walk: float) -> float:
        env = gym.make(impact_gym.ENV_ID, realism="lab")
        base = env.unwrapped
        est = StateEstimator(EstimatorParams.from_realism("lab", transient_velocity_walk_m_s2=walk), base.absorber,
                             base.valve_area_max, base.control_period_s)
        ctrl = EPPC.from_env(env)
        obs, info = env.reset(seed=seed, options={"scenario": "double-6.8ms"})
        errors, arrival = [], math.inf
        while True:
            e = est.update(obs.astype(np.float64) * OBS_SCALES)  # the state at this decision, delay compensated
            if info["force_contact"] > 0.0:
                arrival = min(arrival, info["time"])
            errors.append((info["time"], e[1] - info["velocity"]))
            action, _ = ctrl.predict(obs)
            est.command((float(action[0]) + 1.0) / 2.0 * base.valve_area_max)
            obs, _, term, trunc, info = env.step(action)
            if term or trunc:
                break
        r = np.array(errors)
        after = (r[:, 0] >= arrival + 0.5e-3) & (r[:, 0] <= arrival + 3e-3)
        return float(np.abs(r[after, 1]).max())

    walking = np.mean([worst_error(seed, 30.0) for seed in range(3)])
    still = np.mean([worst_error(seed, 0.0) for seed in range(3)])
    assert walking <= 0.011, walking
    assert still >= 1.5 * walking, (still, walking)


def test_a_controllers_estimator_overrides_hold_on_every_construction_path() -> None:
    # hpc-robust runs without the collision velocity walk (it made its lab track worse): built from an env or
    # directly, with no estimator given, it gets the same override.
    from impact_gym.baselines.eppc_robust import EPPCRobust
    from impact_gym.baselines.hpc_robust import HPCAnalogRobust

    env = gym.make(impact_gym.ENV_ID)
    direct = HPCAnalogRobust(env.unwrapped.valve_area_max, env.unwrapped.control_period_s)
    assert direct.estimator_params.transient_velocity_walk_m_s2 == 0.0
    assert HPCAnalogRobust.from_env(env).estimator_params.transient_velocity_walk_m_s2 == 0.0
    assert EPPCRobust(env.unwrapped.valve_area_max, env.unwrapped.control_period_s).estimator_params \
        .transient_velocity_walk_m_s2 > 0.0
