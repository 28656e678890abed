"""Behaviour of the EPPC controllers (``baselines/eppc.py``) on the paper's scenarios (sections 5.1-5.2).

References: the realisable optimum of a single impact is the closed-valve force at the point where it meets
the actually optimal force (closed until ``F_abs >= F_opt``, then held: ``shared/reference/facts.md``, 809-810 N
for the nominal case), computed here from the kernel with the valve closed; for the double impact the
project's privileged ``Oracle``.
"""

from __future__ import annotations

import functools
import math
import time

import gymnasium as gym
import numpy as np
import pytest

import impact_gym
from impact_gym import decode_observation
from impact_gym.action import action_to_area
from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.eppc import EPPC, EPPCOptimal
from impact_gym.physics import kernel as K
from impact_gym.physics.params import (
    P_DAMP,
    P_ERR_CAP,
    P_F_EXT,
    P_FREF,
    P_FRICTION,
    P_MASS1,
    P_STIFF,
    P_T_CONTACT,
    AbsorberParams,
    absorber_row,
    initial_state,
)

DT = 1e-4
SINGLES = ("single-nominal", "single-elastic", "single-viscous")
ABSORBER = AbsorberParams()


@functools.cache
def _env() -> gym.Env:
    return gym.make(impact_gym.ENV_ID, control_period_s=DT)


@functools.cache
def _controller(cls: type, **kwargs: object) -> EPPC:
    return cls.from_env(_env(), **kwargs)


@functools.cache
def _episode(cls: type, scenario: str, **kwargs: object) -> dict[str, object]:
    """One episode through ``decide``: per-step arrays (SI) of the measurement, the decision and the info."""
    env = _env()
    ctrl = _controller(cls, **kwargs)
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    memory: dict[str, object] = {}
    rows: dict[str, list] = {k: [] for k in ("u", "v", "f_abs", "f_p", "area", "m_eq", "m_used", "phase")}
    decide_s = 0.0
    while True:
        m = decode_observation(obs)
        t0 = time.perf_counter()
        area = ctrl.decide(m, memory)
        decide_s += time.perf_counter() - t0
        rows["u"].append(m["displacement_m"])
        rows["v"].append(m["velocity_m_s"])
        rows["f_abs"].append(info["force_abs"])
        rows["f_p"].append(info["force_pneumatic"])
        rows["area"].append(area)
        rows["m_eq"].append(memory["equivalent_mass"])
        rows["m_used"].append(memory["equivalent_mass_used"])
        rows["phase"].append(memory["phase"])
        obs, _, terminated, truncated, info = env.step(np.array([ctrl.area_to_action(area)], dtype=np.float32))
        if terminated or truncated:
            break
    out: dict[str, object] = {k: np.array(v) for k, v in rows.items()}
    out["final"] = info
    out["decide_mean_s"] = decide_s / len(rows["u"])
    return out


@functools.cache
def _realisable_optimum_n(scenario: str) -> float:
    """Closed valve until the total force meets the actually optimal force (Eq. 29): the lowest feasible peak."""
    sc = impact_gym.resolve_scenario(scenario)
    row = absorber_row(ABSORBER)
    row[P_MASS1], row[P_STIFF], row[P_DAMP] = sc.mass, sc.stiffness, sc.damping
    row[P_FRICTION], row[P_F_EXT] = sc.friction, sc.external_force
    row[P_T_CONTACT], row[P_FREF], row[P_ERR_CAP] = math.inf, 1.0, 10.0
    state = initial_state(ABSORBER, sc.velocity, 0.0)[None].copy()
    prm, out, area = row[None], np.zeros((1, K.N_OUT)), np.zeros(1)
    for _ in range(100_000):
        K.step_batch(state, prm, area, 2e-6, out)
        if out[0, K.O_FORCE_ABS] >= out[0, K.O_FORCE_OPT]:
            return float(out[0, K.O_FORCE_ABS])
    raise AssertionError("the closed valve never met the optimal force")


def _total_variation(area: np.ndarray) -> float:
    return float(np.abs(np.diff(area)).sum())


@pytest.mark.parametrize("scenario", SINGLES)
def test_single_impact_stops_in_stroke_near_realisable_optimum(scenario: str) -> None:
    ep = _episode(EPPC, scenario)
    info = ep["final"]
    e_imp = impact_gym.resolve_scenario(scenario).impact_energy_j
    assert not info["bottomed_out"]
    assert info["max_displacement"] < ABSORBER.stroke_m
    assert info["residual_energy"] < 0.01 * e_imp  # the impact energy is absorbed
    ref = _realisable_optimum_n(scenario)
    if scenario == "single-nominal":
        assert 838.0 < ref < 843.0  # facts.md: 809-810 N over the whole 94 mm; 840.4 N over the 92 mm to the stop
    # Measured 1.0006 / 1.0015 / 1.0063 at 0.1 ms.
    assert info["peak_force"] / ref < 1.015
    assert info["peak_force"] / ref > 0.995  # nothing beats the physical limit


@pytest.mark.parametrize("scenario", SINGLES)
def test_hold_phase_force_is_flat(scenario: str) -> None:
    ep = _episode(EPPC, scenario)
    phase, u, f = ep["phase"], ep["u"], ep["f_abs"]
    first_track = int(np.flatnonzero(phase == "track")[0])
    assert np.all(phase[:first_track] == "build")  # the closed-valve phase comes first (paper Fig. 3e-f)
    hold = (np.arange(len(f)) > first_track + 10) & (u < ABSORBER.stop_position_m - 1e-3)
    assert hold.sum() > 150
    spread = (f[hold].max() - f[hold].min()) / f[hold].mean()
    assert spread < 0.015  # measured 0.4 %


def test_equivalent_mass_follows_eq73() -> None:
    # Nominal: no disturbance, M_eq is the true mass throughout.
    nominal = _episode(EPPC, "single-nominal")
    m = nominal["m_eq"][nominal["f_p"] > 10.0]
    assert np.all(np.abs(m - 5.0) < 0.01)
    # Elastic (k u vanishes at first contact): M_eq starts near the mass and decreases (paper Fig. 4a) to
    # Eq. (73), M (1 - F_dist / F_total), at the end.
    elastic = _episode(EPPC, "single-elastic")
    m, f_p, f_abs, u = elastic["m_eq"], elastic["f_p"], elastic["f_abs"], elastic["u"]
    ok = f_p > 10.0
    assert abs(m[ok][0] - 5.0) < 0.3
    assert m[ok][-1] < m[ok][0] - 0.5
    expected_end = 5.0 * (1.0 - 2000.0 * u[ok][-1] / f_abs[ok][-1])
    assert abs(m[ok][-1] - expected_end) < 0.02 * expected_end
    # Viscous (c v is largest at first contact): M_eq starts near 0 and grows to the mass (paper Fig. 4b).
    viscous = _episode(EPPC, "single-viscous")
    m = viscous["m_eq"]
    assert abs(m[0]) < 0.05
    assert abs(m[-1] - 5.0) < 0.25
    assert np.all(np.diff(m[viscous["f_p"] > 10.0]) > -0.05)  # increasing, up to round-off


def test_double_impact_mass_tends_to_sum_without_bottoming() -> None:
    ep = _episode(EPPC, "double-6.8ms")
    info = ep["final"]
    assert not info["bottomed_out"]
    assert info["residual_energy"] < 0.01 * impact_gym.resolve_scenario("double-6.8ms").impact_energy_j
    u, m, phase, area = ep["u"], ep["m_eq"], ep["phase"], ep["area"]
    assert np.all(np.isfinite(area)) and np.all((area >= 0.0) & (area <= _env().unwrapped.valve_area_max))
    # The second impact: object I's acceleration changes sign, M_eq passes through infinity (Fig. 6); the
    # capped mass closes the valve, which then re-opens to hold the joint force.
    t_c = 6.8e-3
    after = np.arange(len(u)) * DT > t_c
    assert np.any(after & ((m < 0.0) | (m > 50.0)))
    assert np.any(after & (phase == "build"))
    late = (u > 0.07) & (phase == "track")  # (not the final full opening at the stop)
    assert late.sum() > 50
    assert np.all(np.abs(m[late] - 6.0) < 0.1)  # M_I + M_II (Eq. 73 without disturbance)
    from impact_gym.baselines.oracle import Oracle

    env = _env()
    oracle = Oracle.from_env(env)
    obs, _ = env.reset(seed=0, options={"scenario": "double-6.8ms"})
    while True:
        action, _ = oracle.predict(obs)
        obs, _, terminated, truncated, oinfo = env.step(action)
        if terminated or truncated:
            break
    # Measured 1.005 with the 2-step horizon (1.16 with the paper's 1-step horizon).
    assert info["peak_force"] / oinfo["peak_force"] < 1.03


def test_one_step_horizon_chatters_after_second_impact() -> None:
    # The reason for the default 2-step horizon (module docstring): with the paper's one-step horizon the
    # valve oscillates at half the control frequency once object II rides on object I.
    one = _episode(EPPC, "double-6.8ms", horizon_steps=1.0)
    two = _episode(EPPC, "double-6.8ms")
    assert _total_variation(one["area"]) > 10.0 * _total_variation(two["area"])
    assert two["final"]["peak_force"] < one["final"]["peak_force"]


@pytest.mark.parametrize("scenario", ("single-nominal", "single-elastic"))
def test_eppc_valve_is_smoother_than_optimal_strategy(scenario: str) -> None:
    smooth = _episode(EPPC, scenario)
    chatter = _episode(EPPCOptimal, scenario)
    assert not chatter["final"]["bottomed_out"]
    # Paper Fig. 3: nearly the same force, a much rougher valve signal for the optimal strategy.
    assert abs(chatter["final"]["peak_force"] / smooth["final"]["peak_force"] - 1.0) < 0.02
    # Compared where the force is tracked (before the final full opening, which both make once at the stop).
    tracked_s = smooth["u"] < ABSORBER.stop_position_m - 1e-3
    tracked_c = chatter["u"] < ABSORBER.stop_position_m - 1e-3
    # v1 measured 0.70 (single-elastic) and below 0.5 (single-nominal)
    assert _total_variation(smooth["area"][tracked_s]) < 0.75 * _total_variation(chatter["area"][tracked_c])


def _profile_episode(scenario: str, valve_period_s: float = DT / 8) -> tuple[np.ndarray, np.ndarray, dict]:
    """``eppc-optimal-profile`` (0.1 ms identification) on a finer env: applied openings [m^2], displacement [m]
    per valve period, and the final info."""
    env = gym.make(impact_gym.ENV_ID, control_period_s=valve_period_s)
    ctrl = make_controller("eppc-optimal-profile", env)
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    areas, u = [], []
    while True:
        action, _ = ctrl.predict(obs)
        areas.append(float(action_to_area(action[0], env.unwrapped.valve_area_max)))
        u.append(decode_observation(obs)["displacement_m"])
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return np.array(areas), np.array(u), info


@pytest.mark.parametrize("scenario", ("single-elastic", "single-viscous"))
def test_within_step_profile_switches_intensively_on_disturbed_cases(scenario: str) -> None:
    # Paper section 5.1, Fig. 3: the optimal strategy opens or closes the valve at the start of each step to
    # meet the new actually optimal force, then holds the force: intensive switching under the elastic and
    # viscous disturbances, with a force almost identical to the sub-optimal strategy's (Fig. 3a-b).
    areas, u, info = _profile_episode(scenario)
    smooth = _episode(EPPC, scenario)
    assert not info["bottomed_out"]
    assert abs(info["peak_force"] / smooth["final"]["peak_force"] - 1.0) < 0.015
    amax = _env().unwrapped.valve_area_max
    tracked = u[1:] < ABSORBER.stop_position_m - 1e-3
    jumps = np.abs(np.diff(areas))[tracked] > 0.05 * amax
    t_jump_ms = (np.nonzero(tracked)[0][jumps] + 1) * DT / 8 * 1e3
    # measured (v1): 267 jumps over 30 ms, the last at 21 ms (elastic); 390, 25 ms (viscous); EPPC: 2-3, by 8 ms
    assert jumps.sum() > 150 and t_jump_ms.max() > 15.0
    tracked_s = smooth["u"] < ABSORBER.stop_position_m - 1e-3
    assert np.abs(np.diff(areas))[tracked].sum() > 20.0 * _total_variation(smooth["area"][tracked_s])


def test_within_step_profile_is_smooth_without_disturbance() -> None:
    # The switching of the profile comes from the disturbance moving F* between identifications: undisturbed,
    # the force reached stays on F* and the opening is as smooth as EPPC's (measured 0.8 A_max total variation).
    areas, u, info = _profile_episode("single-nominal")
    smooth = _episode(EPPC, "single-nominal")
    assert abs(info["peak_force"] / smooth["final"]["peak_force"] - 1.0) < 0.005
    tracked = u[1:] < ABSORBER.stop_position_m - 1e-3
    tracked_s = smooth["u"] < ABSORBER.stop_position_m - 1e-3
    assert np.abs(np.diff(areas))[tracked].sum() < 2.0 * _total_variation(smooth["area"][tracked_s])


def test_profile_period_must_be_a_multiple_of_the_control_period() -> None:
    with pytest.raises(ValueError, match=r"profile_period_s must be a whole multiple \(1 to 1000\) of the control"):
        EPPCOptimal.from_env(_env(), profile_period_s=1.5e-4)
    with pytest.raises(ValueError, match="profile_period_s"):
        EPPCOptimal.from_env(_env(), profile_period_s=math.nan)


def test_optimal_strategy_with_integral_objective_matches_eppc() -> None:
    # Eq. (53) over constant openings with EPPC's horizon: the numerical prediction through the kernel and
    # EPPC's analytical one agree, and so do the decisions.
    ana = _episode(EPPC, "single-elastic")
    num = _episode(EPPCOptimal, "single-elastic", objective="integral", horizon_steps=2.0)
    assert abs(num["final"]["peak_force"] / ana["final"]["peak_force"] - 1.0) < 0.002
    n = min(len(ana["area"]), len(num["area"]))
    assert np.max(np.abs(ana["area"][:n] - num["area"][:n])) < 0.5e-6


def test_predict_batch_equals_rows() -> None:
    env = _env()
    observations = []
    for scenario in ("single-viscous", "double-10.4ms"):
        obs, _ = env.reset(seed=0, options={"scenario": scenario})
        for k in range(400):
            if k % 13 == 0:
                observations.append(obs.copy())
            obs, _, terminated, truncated, _ = env.step(np.array([-0.6], dtype=np.float32))
            if terminated or truncated:
                break
    batch = np.stack(observations)
    for cls in (EPPC, EPPCOptimal):
        ctrl = cls.from_env(env)
        actions, _ = ctrl.predict(batch)
        assert actions.shape == (len(batch), 1) and actions.dtype == np.float32
        assert np.all(np.isfinite(actions)) and np.all(np.abs(actions) <= 1.0)
        rows = np.stack([cls.from_env(env).predict(o)[0] for o in batch])
        np.testing.assert_array_equal(actions, rows)


def _measurement(**kw: float) -> dict[str, float]:
    m = {
        "displacement_m": 0.03,
        "velocity_m_s": 4.0,
        "acceleration_m_s2": -100.0,
        "pressure_top_pa": 200e3,
        "pressure_bottom_pa": 600e3,
        "temperature_top_k": 280.0,
        "temperature_bottom_k": 360.0,
        "valve_area_m2": 10e-6,
        "time_s": 0.01,
    }
    m.update(kw)
    return m


def test_decision_rules_at_the_edges() -> None:
    ctrl = _controller(EPPC)
    a_max = ctrl.valve_area_max_m2
    p0 = ABSORBER.pressure0_pa
    mem: dict[str, object] = {}
    # First contact: no pressure difference, no deceleration: closed, M_eq undefined.
    start = _measurement(displacement_m=0.0, velocity_m_s=5.0, acceleration_m_s2=0.0, pressure_top_pa=p0,
                         pressure_bottom_pa=p0, temperature_top_k=293.15, temperature_bottom_k=293.15,
                         valve_area_m2=0.0, time_s=0.0)
    assert ctrl.decide(start, mem) == 0.0 and mem["phase"] == "build" and math.isnan(mem["equivalent_mass"])
    # Pushed but accelerating (second impact): M_eq negative, the capped mass closes the valve.
    assert ctrl.decide(_measurement(acceleration_m_s2=50.0), mem) == 0.0
    assert mem["equivalent_mass"] < 0.0 and mem["equivalent_mass_used"] == pytest.approx(100.0)
    # Rebound direction while still moving in (p1 > p2): closed, compression builds the force.
    assert ctrl.decide(_measurement(pressure_top_pa=400e3, pressure_bottom_pa=350e3, acceleration_m_s2=10.0),
                       mem) == 0.0
    # No pneumatic force but a disturbance decelerating faster than needed: fully open.
    assert ctrl.decide(_measurement(pressure_top_pa=300e3, pressure_bottom_pa=300e3, acceleration_m_s2=-900.0),
                       mem) == a_max
    # Stopped: full opening (termination block of Fig. 2).
    assert ctrl.decide(_measurement(velocity_m_s=0.0), mem) == a_max and mem["phase"] == "end"
    # On the optimal path (-a = v^2 / (2 (d - u)), 129 m/s^2 with d the stop's face, so F* = F_p): an opening
    # strictly inside the range, M_eq = -F_p / a.
    a_opt = 4.0**2 / (2.0 * (ABSORBER.stop_position_m - 0.03))
    area = ctrl.decide(_measurement(acceleration_m_s2=-a_opt), mem)
    f_p = ABSORBER.piston_area_m2 * 400e3
    assert mem["equivalent_mass"] == pytest.approx(f_p / a_opt)
    assert mem["target_force"] == pytest.approx(f_p, rel=1e-6)
    assert 0.0 < area < a_max and mem["phase"] == "track"
    # More deceleration than needed asks for a lower force: a wider opening.
    assert ctrl.decide(_measurement(acceleration_m_s2=-a_opt - 3.0), mem) > area


def test_valve_rate_limit() -> None:
    limit = 2e-6 / DT  # 2 mm^2 per control step
    ep = _episode(EPPC, "single-nominal", valve_rate_limit_m2_s=limit)
    assert not ep["final"]["bottomed_out"]
    assert np.max(np.abs(np.diff(ep["area"]))) <= limit * DT * (1.0 + 1e-4) + 1e-11
    assert ep["final"]["peak_force"] / _realisable_optimum_n("single-nominal") < 1.03


def test_decide_is_fast() -> None:
    # Target: under 50 us mean at a 10 kHz valve loop (measured about 8 us); loose bound for shared machines.
    assert _episode(EPPC, "single-nominal")["decide_mean_s"] < 2e-4


def test_invalid_settings_are_rejected() -> None:
    env = _env()
    for kwargs in ({"equivalent_mass_cap_kg": 0.0}, {"force_threshold_n": -1.0}, {"stroke_margin_m": 0.06},
                   {"valve_rate_limit_m2_s": 0.0}, {"horizon_steps": 0.5}):
        with pytest.raises(ValueError):
            EPPC.from_env(env, **kwargs)
    for kwargs in ({"objective": "median"}, {"n_evaluations": 2}, {"n_substeps": 3}):
        with pytest.raises(ValueError):
            EPPCOptimal.from_env(env, **kwargs)


@pytest.mark.parametrize("cls", [EPPC, EPPCOptimal])
def test_zero_sensor_readings_give_finite_actions(cls: type) -> None:
    # A failed or noisy sensor may read zero pressure or temperature (the observation is clipped at 0): the
    # prediction divides by both, so they are floored; the decision must stay a finite action in [-1, 1].
    ctrl = cls.from_env(_env())
    channels = ("pressure_top_pa", "pressure_bottom_pa", "temperature_top_k", "temperature_bottom_k")
    cases = [channels, channels[2:], channels[3:], channels[2:3], (channels[0], channels[2]), channels[:1],
             (channels[1],)]
    for zeros in cases:
        for acc in (-100.0, 50.0):
            m = _measurement(acceleration_m_s2=acc, **dict.fromkeys(zeros, 0.0))
            obs = impact_gym.encode_observation(np.array([m[k] for k in impact_gym.OBS_FIELDS]))
            assert all(decode_observation(obs)[k] == 0.0 for k in zeros)
            ctrl.reset()
            action, _ = ctrl.predict(obs)
            assert action.shape == (1,) and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0), zeros
            assert ctrl.memory(0)["phase"] in ("build", "track", "open", "end")


@pytest.mark.parametrize("cls", [EPPC, EPPCOptimal])
def test_noisy_sensors_full_episode_gives_finite_actions(cls: type) -> None:
    env = gym.make(impact_gym.ENV_ID, control_period_s=DT, realism="harsh")
    ctrl = cls.from_env(env)
    for seed, scenario in ((0, "single-nominal"), (1, "double-10.4ms"), (2, "single-elastic")):
        ctrl.reset()
        obs, _ = env.reset(seed=seed, options={"scenario": scenario})
        start = np.ones((1,), dtype=bool)
        n = 0
        while True:
            action, _ = ctrl.predict(obs, episode_start=start)
            start = np.zeros((1,), dtype=bool)
            assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0), (scenario, n)
            assert math.isfinite(ctrl.memory(0)["target_force"]) or ctrl.memory(0)["phase"] == "build"
            obs, _, terminated, truncated, info = env.step(action)
            n += 1
            if terminated or truncated:
                break
        assert n > 50 and math.isfinite(info["peak_force"])
    env.close()


def test_batched_openings_equal_the_decisions_row_by_row() -> None:
    """``EPPC.areas`` (the agents' residual base) gives, for a batch of observations, the openings ``decide``
    gives one at a time: EPPC keeps no state between steps."""
    from impact_gym.observation import OBS_SCALES

    env = gym.make(impact_gym.ENV_ID)
    ctrl = EPPC.from_env(env)
    obs, _ = env.reset(seed=0, options={"scenario": "double-6.8ms"})
    rows = []
    for _ in range(300):
        action, _ = ctrl.predict(obs)
        rows.append(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    rows = np.array(rows)
    one_by_one = np.array([ctrl.decide(decode_observation(r), {}) for r in rows])
    assert np.count_nonzero((one_by_one > 0.0) & (one_by_one < ctrl.valve_area_max_m2)) > 50
    np.testing.assert_array_equal(ctrl.areas(rows.astype(np.float64) * OBS_SCALES), one_by_one)
    optimal = EPPCOptimal.from_env(env)
    some = rows[::40]
    np.testing.assert_array_equal(optimal.areas(some.astype(np.float64) * OBS_SCALES),
                                  [optimal.decide(decode_observation(r), {}) for r in some])
