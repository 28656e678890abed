"""Realism options (``impact_gym.realism``): the ideal profile is the ideal env bit for bit; every sensor, valve,
fault and leakage feature has its intended, measurable effect; seeds reproduce; sub-env i of the vector env
equals a single env seeded seed + i with realism on; every field is validated."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from lockstep import compare_vector_with_singles, make_vec

import impact_gym
from impact_gym import REALISM_PROFILES, RealismParams, decode_observation
from impact_gym.physics import kernel as K
from impact_gym.physics.params import (
    P_ERR_CAP,
    P_FREF,
    P_LEAK_AREA,
    P_MASS1,
    P_T_CONTACT,
    S_M1,
    S_M2,
    S_V1,
    AbsorberParams,
    absorber_row,
    initial_state,
)
from impact_gym.physics.substeps import substep_count
from impact_gym.realism_batch import derive_generator
from impact_gym.sensors import gaussian
from impact_gym.valve import _advance
from impact_gym.vector_env import PARALLEL_MIN_ENVS

DT = 1e-4
A_MAX = AbsorberParams().valve_area_max_m2
NOMINAL = {"scenario": "single-nominal"}
# Observation channel -> the true value in info.
TRUE_KEYS = {"displacement_m": "displacement", "velocity_m_s": "velocity", "acceleration_m_s2": "acceleration",
             "pressure_top_pa": "pressure_top", "pressure_bottom_pa": "pressure_bottom",
             "valve_area_m2": "valve_area", "time_s": "time"}
ZERO9 = (0.0,) * 9


def make(**kwargs) -> gym.Env:
    return gym.make(impact_gym.ENV_ID, **kwargs)


def act(a: float) -> np.ndarray:
    return np.array([a], dtype=np.float32)


def area_of(a: float) -> float:
    return (float(np.float32(a)) + 1.0) * 0.5 * A_MAX


def rollout(env, seed, n_steps, action_seed=0, low=-1.0, high=-0.2, options=None):
    """(obs, reward, terminated, truncated, info) per step from reset, resetting (no seed) at episode ends."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed, options=options)
    steps = [(obs, 0.0, False, False, info)]
    for _ in range(n_steps):
        obs, r, te, tr, info = env.step(act(rng.uniform(low, high)))
        steps.append((obs, r, te, tr, info))
        if te or tr:
            obs, info = env.reset(options=options)
            steps.append((obs, 0.0, False, False, info))
    return steps


def episode(env, actions, seed=0, options=NOMINAL):
    """One episode with ``actions[k]`` at step k (the last one held): reset info + per-step (obs, info)."""
    obs0, info0 = env.reset(seed=seed, options=options)
    obs, infos = [obs0], [info0]
    for k in range(2000):
        o, _, te, tr, info = env.step(act(actions[min(k, len(actions) - 1)]))
        obs.append(o)
        infos.append(info)
        if te or tr:
            break
    return np.array(obs), infos


# ---------------------------------------------------------------------------------------------- ideal
@pytest.mark.parametrize("spec", [
    "ideal",
    {},
    {"profile": "ideal"},
    RealismParams(),
    {"noise_std": (1e-3,) * 9, "noise_scale": (0.0, 0.0)},  # noise switched off by its scale
    {"profile": "ideal", "fault_time_s": (0.0, 0.01), "fault_max_opening_frac": 0.3},  # no fault probability
])
def test_ideal_realism_is_the_ideal_env_bit_for_bit(spec) -> None:
    ref = rollout(make(), 11, 700)
    env = make(realism=spec)
    assert env.unwrapped.simulator.realism is None  # the ideal code path
    got = rollout(env, 11, 700)
    assert len(got) == len(ref) and sum(s[2] or s[3] for s in ref) >= 2  # several episodes
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(ref, got, strict=True):
        assert o1.tobytes() == o2.tobytes()
        assert np.float64(r1).tobytes() == np.float64(r2).tobytes()
        assert (te1, tr1) == (te2, tr2)
        assert i1 == i2  # same keys (no valve_command), same values


def test_ideal_realism_vector_env_is_the_ideal_vector_env_bit_for_bit() -> None:
    a, b = make_vec(3), make_vec(3, realism="ideal")
    oa, ia = a.reset(seed=5)
    ob, ib = b.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(400):
        assert oa.tobytes() == ob.tobytes() and set(ia) == set(ib)
        for key in ia:
            assert np.asarray(ia[key]).tobytes() == np.asarray(ib[key]).tobytes(), key
        actions = rng.uniform(-1.0, -0.2, size=(3, 1)).astype(np.float32)
        oa, ra, ta, tra, ia = a.step(actions)
        ob, rb, tb, trb, ib = b.step(actions)
        assert ra.tobytes() == rb.tobytes() and (ta == tb).all() and (tra == trb).all()


def test_profiles_are_documented_and_valid() -> None:
    assert set(REALISM_PROFILES) == {"ideal", "lab", "harsh"}
    assert REALISM_PROFILES["ideal"] == RealismParams() and RealismParams().is_ideal
    lab, harsh = REALISM_PROFILES["lab"], REALISM_PROFILES["harsh"]
    assert not lab.is_ideal and not harsh.is_ideal
    assert lab.sensor_delay_steps == (1, 1) and harsh.sensor_delay_steps == (2, 2)
    assert 0.15e-3 <= lab.valve_tau_s[0] <= lab.valve_tau_s[1] <= 0.25e-3
    assert 0.4e-3 <= harsh.valve_tau_s[0] <= harsh.valve_tau_s[1] <= 0.6e-3 and harsh.valve_full_stroke_time_s[0] > 0
    assert lab.leak_area_m2[0] > 0 and harsh.leak_area_m2[0] > lab.leak_area_m2[1]
    assert 0.05 <= harsh.p_valve_stuck + harsh.p_valve_reduced <= 0.10
    assert max(harsh.noise_std) > max(lab.noise_std)
    # A dict with a profile base and overrides; a profile name through gym.make.
    p = RealismParams.from_any({"profile": "harsh", "p_valve_stuck": 0.0, "valve_tau_s": [1e-4, 2e-4]})
    assert p.p_valve_stuck == 0.0 and p.valve_tau_s == (1e-4, 2e-4) and p.leak_area_m2 == harsh.leak_area_m2
    assert make(realism="lab").unwrapped.config.realism == lab


def test_fault_probabilities_of_the_harsh_profile() -> None:
    rng = np.random.default_rng(0)
    draws = [REALISM_PROFILES["harsh"].sample(rng) for _ in range(5000)]
    stuck = np.mean([d.fault == "stuck" for d in draws])
    reduced = np.mean([d.fault == "reduced_max" for d in draws])
    assert abs(stuck - 0.04) < 0.01 and abs(reduced - 0.04) < 0.01
    fracs = [d.fault_max_opening_frac for d in draws if d.fault == "reduced_max"]
    assert min(fracs) >= 0.3 and max(fracs) <= 0.7
    assert all(0.0 <= d.fault_time_s <= 0.02 for d in draws if d.fault != "none")


# ---------------------------------------------------------------------------------------------- sensors
def test_sensors_degrade_only_the_observation_info_keeps_the_truth() -> None:
    spec = {"noise_std": {"pressure_top_pa": 2e3, "displacement_m": 1e-4}, "bias": {"velocity_m_s": 0.05},
            "quantization": {"pressure_bottom_pa": 500.0}, "sensor_delay_steps": 2, "accel_filter_tau_s": 2e-4}
    ref, got = rollout(make(), 3, 500), rollout(make(realism=spec), 3, 500)
    differ = 0
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(ref, got, strict=True):
        assert r1 == r2 and (te1, tr1) == (te2, tr2)
        assert i2.pop("valve_command") == i2["valve_area"] or i1["time"] == 0.0  # the ideal valve applies it
        assert i1 == i2  # the true physics and info, bit for bit
        differ += o1.tobytes() != o2.tobytes()
    assert differ == len(ref)


def _errors(envs, n_steps, seed=0):
    """Measured minus true value per channel (SI) over a vector run, from the observation and info."""
    obs, info = envs.reset(seed=seed)
    errs = {c: [] for c in TRUE_KEYS}
    rng = np.random.default_rng(seed)
    for _ in range(n_steps):
        meas = decode_observation(obs)
        for c, key in TRUE_KEYS.items():
            errs[c].append(meas[c] - info[key])
        obs, _, _, _, info = envs.step(rng.uniform(-1.0, -0.3, size=(envs.num_envs, 1)).astype(np.float32))
    return {c: np.concatenate(v) for c, v in errs.items()}


def test_noise_std_of_the_observation_error_matches_the_setting() -> None:
    std = {"displacement_m": 1e-4, "velocity_m_s": 0.02, "acceleration_m_s2": 20.0, "pressure_top_pa": 2e3,
           "pressure_bottom_pa": 5e3, "valve_area_m2": 1e-6}
    errs = _errors(make_vec(16, realism={"noise_std": std}), 200)
    n = errs["time_s"].size
    assert n == 16 * 200
    for c, s in std.items():
        e = errs[c]
        assert abs(e.mean()) < 4.0 * s / math.sqrt(n), c  # unbiased
        assert abs(e.std() / s - 1.0) < 0.05, (c, e.std() / s)  # the set standard deviation
    assert np.abs(errs["time_s"]).max() < 1e-9  # a channel without noise stays exact (float32 round-off only)
    # Independent channels: the two pressure errors are uncorrelated.
    assert abs(np.corrcoef(errs["pressure_top_pa"], errs["pressure_bottom_pa"])[0, 1]) < 0.06
    # The noise scale range multiplies the std per episode.
    scaled = _errors(make_vec(16, realism={"noise_std": std, "noise_scale": 2.0}), 100)
    assert abs(scaled["pressure_top_pa"].std() / 4e3 - 1.0) < 0.07


def test_counter_based_gaussian_is_standard_normal() -> None:
    z = np.array([gaussian(np.uint64(12345), n, j) for n in range(4000) for j in range(9)])
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.02
    assert abs(np.mean(z**4) - 3.0) < 0.15  # Gaussian kurtosis
    z2 = np.array([gaussian(np.uint64(12346), n, j) for n in range(4000) for j in range(9)])
    assert abs(np.corrcoef(z, z2)[0, 1]) < 0.03  # neighbouring keys are independent streams


def test_bias_is_constant_within_an_episode_and_drawn_per_episode() -> None:
    bound = {"pressure_top_pa": 1e4, "displacement_m": 1e-3}
    env = make(realism={"bias": bound})
    sim = env.unwrapped.simulator
    biases = []
    for ep in range(4):
        obs, infos = episode(env, [-0.5], seed=None if ep else 0, options=NOMINAL)
        drawn = sim.realism.draws[0].bias
        for c, b in bound.items():
            j = impact_gym.OBS_FIELDS.index(c)
            err = np.array([decode_observation(o)[c] - i[TRUE_KEYS[c]] for o, i in zip(obs, infos, strict=True)])
            assert abs(drawn[j]) <= b and np.allclose(err, drawn[j], rtol=0, atol=1e-6 * (1e6 if "pa" in c else 0.1))
        biases.append(drawn[3])
    assert len(set(biases)) == 4  # a new bias every episode


def test_quantisation_rounds_to_the_step() -> None:
    q = {"pressure_bottom_pa": 1e3, "displacement_m": 1e-4}
    obs, infos = episode(make(realism={"quantization": q}), [-0.5])
    for c, step in q.items():
        meas = np.array([decode_observation(o)[c] for o in obs])
        true = np.array([i[TRUE_KEYS[c]] for i in infos])
        units = meas / step
        assert np.abs(units - np.round(units)).max() < 1e-3  # multiples of the step (float32 obs)
        assert np.abs(meas - true).max() <= 0.5 * step * (1 + 1e-3)
        assert np.unique(np.round(units)).size > 10  # the signal moved over many steps


@pytest.mark.parametrize("k", [1, 3])
def test_sensor_delay_shifts_the_observation_sequence_by_k_steps(k: int) -> None:
    actions = np.random.default_rng(1).uniform(-1.0, -0.3, 400)
    ideal, _ = episode(make(), actions)
    delayed, _ = episode(make(realism={"sensor_delay_steps": k}), actions)
    assert len(ideal) == len(delayed) > 100
    for n in range(len(ideal)):
        assert delayed[n].tobytes() == ideal[max(n - k, 0)].tobytes(), n


def test_harsh_observation_is_two_periods_old() -> None:
    obs, infos = episode(make(realism="harsh"), [-0.5])
    t_obs = np.array([decode_observation(o)["time_s"] for o in obs])
    t_true = np.array([i["time"] for i in infos])
    assert np.allclose(t_obs[2:], t_true[:-2], atol=1e-9) and (t_obs[:3] == 0.0).all()


def test_accelerometer_low_pass() -> None:
    tau = 3e-4
    obs, infos = episode(make(realism={"accel_filter_tau_s": tau}), [-0.6])
    measured = np.array([decode_observation(o)["acceleration_m_s2"] for o in obs])
    true = np.array([i["acceleration"] for i in infos])
    alpha = 1.0 - math.exp(-DT / tau)
    y = np.empty_like(true)
    y[0] = true[0]
    for n in range(1, len(true)):
        y[n] = y[n - 1] + alpha * (true[n] - y[n - 1])
    assert np.allclose(measured, y, rtol=0, atol=1e-4 * 1000.0)
    assert np.abs(measured).max() < np.abs(true).max()  # the peak is smoothed
    assert np.abs(measured - true).max() > 10.0  # and the lag is visible


# ---------------------------------------------------------------------------------------------- valve
def test_valve_lag_slows_the_opening_as_exp_minus_t_over_tau() -> None:
    tau = 3e-4
    env = make(realism={"valve_tau_s": tau})
    env.reset(seed=0, options=NOMINAL)
    valve = env.unwrapped.simulator.realism.valve
    target = area_of(0.0)
    applied, ends = [], []
    for _ in range(30):
        *_, info = env.step(act(0.0))
        applied.append(info["valve_area"])
        ends.append(valve.opening[0])
        assert info["valve_command"] == target
    n = np.arange(30)
    e = math.exp(-DT / tau)
    np.testing.assert_allclose(ends, target * (1.0 - np.exp(-(n + 1) * DT / tau)), rtol=1e-12)
    # The kernel holds the mean opening over each step: gap_n = A* e^(-n dt / tau) (tau / dt)(1 - e^(-dt / tau)).
    gap = target - np.array(applied)
    np.testing.assert_allclose(gap, target * np.exp(-n * DT / tau) * tau / DT * (1.0 - e), rtol=1e-9)
    np.testing.assert_allclose(gap[1:] / gap[:-1], e, rtol=1e-9)


def test_valve_lag_changes_the_physics() -> None:
    ideal, lagged = make(), make(realism={"valve_tau_s": 5e-4})
    _, i_ideal = episode(ideal, [0.0])
    _, i_lag = episode(lagged, [0.0])
    # Early on the lagging valve is more closed than commanded, so the force builds faster; the peaks differ.
    assert all(i_lag[k]["force_abs"] > i_ideal[k]["force_abs"] for k in range(1, 6))
    # (the gas force's peaks: at 15 mm^2 both hit the end stop at the end, and its spike would dominate)
    face = impact_gym.AbsorberParams().stop_position_m

    def gas_peak(infos):
        return max(i["force_abs"] for i in infos if i["displacement"] < face)

    assert abs(gas_peak(i_lag) / gas_peak(i_ideal) - 1.0) > 0.02


def test_valve_rate_limit_bounds_the_opening_change() -> None:
    t_full = 2e-3
    rate_step = A_MAX / t_full * DT  # largest change of the opening per control step [m^2]
    env = make(realism={"valve_full_stroke_time_s": t_full})
    # Fully open from closed: a ramp at the rate limit, the step means half a step behind.
    _, infos = episode(env, [1.0])
    applied = np.array([i["valve_area"] for i in infos[1:]])
    ramp = int(round(t_full / DT))
    np.testing.assert_allclose(applied[:ramp], rate_step * (np.arange(ramp) + 0.5), rtol=1e-9)
    assert applied[ramp + 1] == A_MAX
    # Random commands: neither the mean nor the opening ever moves more than the rate allows.
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, 500)
    env.reset(seed=0, options=NOMINAL)
    valve = env.unwrapped.simulator.realism.valve
    prev_mean, prev_x, limited = 0.0, 0.0, 0
    for a in actions:
        _, _, te, tr, info = env.step(act(a))
        assert abs(info["valve_area"] - prev_mean) <= rate_step * (1 + 1e-9)
        assert abs(valve.opening[0] - prev_x) <= rate_step * (1 + 1e-9)
        limited += abs(info["valve_command"] - info["valve_area"]) > 1e-9
        prev_mean, prev_x = info["valve_area"], valve.opening[0]
        if te or tr:
            break
    assert limited > 10


@pytest.mark.parametrize(("x0", "target", "tau", "rate"), [
    (0.0, 15e-6, 3e-4, 0.0), (0.0, 30e-6, 2e-4, 0.02), (20e-6, 1e-6, 1e-4, 0.005), (5e-6, 6e-6, 5e-4, 0.01),
    (0.0, 30e-6, 0.0, 0.1), (30e-6, 0.0, 0.0, 0.5),
])
def test_exact_valve_step_against_fine_integration(x0, target, tau, rate) -> None:
    # dx/dt = clip((A* - x) / tau, -r, r) by explicit Euler with 2e5 sub-steps.
    h = DT / 200_000
    x, integral = x0, 0.0
    for _ in range(200_000):
        v = (target - x) / tau if tau > 0 else math.copysign(math.inf, target - x) if target != x else 0.0
        if rate > 0:
            v = min(max(v, -rate), rate)
        x_new = x + v * h
        if (target - x) * (target - x_new) < 0:
            x_new = target
        integral += 0.5 * (x + x_new) * h
        x = x_new
    x_end, mean = _advance(x0, target, tau, rate, DT)
    assert x_end == pytest.approx(x, rel=1e-4, abs=1e-12)
    assert mean == pytest.approx(integral / DT, rel=1e-4, abs=1e-12)


def test_valve_dead_time_delays_the_command() -> None:
    k = 3
    actions = np.random.default_rng(2).uniform(-1.0, 0.0, 300)
    _, infos = episode(make(realism={"valve_dead_steps": k}), actions)
    command = np.array([i["valve_command"] for i in infos[1:301]])
    applied = np.array([i["valve_area"] for i in infos[1:301]])
    assert len(command) == 300
    np.testing.assert_array_equal(command, [area_of(a) for a in actions])
    assert (applied[:k] == 0.0).all()
    np.testing.assert_array_equal(applied[k:], command[:-k])


def test_valve_minimum_opening_leaks_through_the_closed_valve() -> None:
    frac = 0.05
    env = make(realism={"valve_min_opening_frac": frac})
    _, infos = episode(env, [-1.0])
    assert infos[0]["valve_area"] == frac * A_MAX  # the closed valve at reset
    assert all(i["valve_area"] == frac * A_MAX and i["valve_command"] == 0.0 for i in infos[1:])
    ideal = make()
    ideal.reset(seed=0, options=NOMINAL)
    env.reset(seed=0, options=NOMINAL)
    m0 = env.unwrapped.simulator.state[0, S_M1]
    for _ in range(50):
        ideal.step(act(-1.0))
        env.step(act(-1.0))
    assert ideal.unwrapped.simulator.state[0, S_M1] == m0  # closed: no flow
    assert env.unwrapped.simulator.state[0, S_M1] > 1.1 * m0  # the top chamber fills through the leak


def test_stuck_valve_freezes_its_opening() -> None:
    env = make(realism={"p_valve_stuck": 1.0, "fault_time_s": 2.05e-3})
    actions = np.random.default_rng(3).uniform(-1.0, 0.0, 200)
    _, infos = episode(env, actions)
    assert env.unwrapped.simulator.realism.draws[0].fault == "stuck"
    command = np.array([i["valve_command"] for i in infos[1:201]])
    applied = np.array([i["valve_area"] for i in infos[1:201]])
    np.testing.assert_array_equal(applied[:21], command[:21])  # steps starting before 2.05 ms
    assert (applied[21:] == applied[20]).all() and len(applied) > 60
    assert np.unique(command[21:]).size == command[21:].size  # the commands kept changing


def test_reduced_maximum_opening_fault() -> None:
    env = make(realism={"p_valve_reduced": 1.0, "fault_time_s": 0.0, "fault_max_opening_frac": 0.4})
    actions = np.random.default_rng(4).uniform(-1.0, 1.0, 200)
    _, infos = episode(env, actions)
    command = np.array([i["valve_command"] for i in infos[1:]])
    applied = np.array([i["valve_area"] for i in infos[1:]])
    np.testing.assert_array_equal(applied, np.minimum(command, 0.4 * A_MAX))
    assert (command > 0.4 * A_MAX).any()


# ---------------------------------------------------------------------------------------------- leakage
def _held_piston(leak_m2: float, n_steps: int):
    """Kernel rows with the piston held (huge mass at rest) and p2 = 2 p1, valve closed: pressures over time."""
    absorber = AbsorberParams()
    prm = absorber_row(absorber)[None, :].copy()
    prm[0, P_MASS1] = 1e9
    prm[0, P_LEAK_AREA] = leak_m2
    prm[0, P_FREF], prm[0, P_ERR_CAP], prm[0, P_T_CONTACT] = 1.0, 10.0, math.inf  # reward scales, no object II
    state = initial_state(absorber, 0.0, 0.0)[None, :].copy()
    state[0, S_M2] *= 2.0
    out = np.zeros((1, K.N_OUT))
    p = []
    for _ in range(n_steps):
        K.step_batch(state, prm, np.zeros(1), DT, out)
        p.append((out[0, K.O_P1], out[0, K.O_P2]))
    assert abs(state[0, S_V1]) < 1e-6
    return np.array(p), state


def test_leakage_equalises_the_pressures_with_the_valve_closed() -> None:
    closed, st = _held_piston(0.0, 100)
    m1, m2 = AbsorberParams().initial_gas_mass_kg
    assert st[0, S_M1] == m1 and closed[-1, 1] / closed[-1, 0] == pytest.approx(2.0, rel=1e-6)  # no leak: no flow
    leaky, state = _held_piston(1e-6, 300)
    dp = leaky[:, 1] - leaky[:, 0]
    assert dp[0] > 2e5 and abs(dp[-1]) < 0.01 * dp[0]  # equalised within 30 ms
    assert (np.diff(dp[:50]) < 0).all()  # monotonically, no overshoot while it matters
    m_total = state[0, S_M1] + state[0, S_M2]
    assert m_total == pytest.approx(m1 + 2.0 * m2, rel=1e-12)  # the leak moves gas, it creates none
    faster, _ = _held_piston(4e-6, 300)
    assert np.argmax(faster[:, 1] - faster[:, 0] < 0.1 * dp[0]) < np.argmax(dp < 0.1 * dp[0])


def test_leak_counts_in_the_substep_bound() -> None:
    absorber = AbsorberParams()
    y = initial_state(absorber, 5.0, 0.0)
    y[0] = 0.09  # near the stroke end: a small bottom chamber, the stiffest equalisation
    open_row, leak_row = absorber_row(absorber), absorber_row(absorber)
    open_row[P_MASS1] = leak_row[P_MASS1] = 5.0
    leak_row[P_LEAK_AREA] = 30e-6
    assert substep_count(y, leak_row, 0.0, DT, False) == substep_count(y, open_row, 30e-6, DT, False)
    assert substep_count(y, leak_row, 0.0, DT, False) > substep_count(y, open_row, 0.0, DT, False)


def test_leakage_in_the_env_and_its_energy_balance() -> None:
    from impact_gym.physics.params import P_EIMP, S_W_CONTACT, S_W_DIST

    env = make(realism={"leak_area_m2": 2e-6})
    env.reset(seed=0, options=NOMINAL)
    sim = env.unwrapped.simulator
    assert sim.prm[0, P_LEAK_AREA] == 2e-6
    a = AbsorberParams()
    u0 = a.pressure0_pa * (a.top_volume0_m3 + a.bottom_volume0_m3) / (a.kappa - 1.0)
    m0 = sim.state[0, S_M1]
    while True:
        *_, te, tr, info = env.step(act(-1.0))
        if te or tr:
            break
    assert sim.state[0, S_M1] > m0  # gas went through the leak with the valve closed
    out, st = sim.out[0], sim.state[0]
    left = out[K.O_KINETIC] + out[K.O_GAS_ENERGY] - u0 + st[S_W_DIST] + st[S_W_CONTACT]
    assert left == pytest.approx(sim.prm[0, P_EIMP], rel=1e-5)


# ---------------------------------------------------------------------------------------------- seeds
def test_realism_is_reproducible_from_the_seed_and_keeps_the_scenarios() -> None:
    kw = {"realism": "harsh", "max_episode_time_s": 0.02}
    a = rollout(make(**kw), 21, 600, low=-1.0, high=0.0)
    b = rollout(make(**kw), 21, 600, low=-1.0, high=0.0)
    assert all(x[0].tobytes() == y[0].tobytes() and x[1] == y[1] and x[4] == y[4] for x, y in zip(a, b, strict=True))
    c = rollout(make(**kw), 22, 600, low=-1.0, high=0.0)
    assert a[0][0].tobytes() != c[0][0].tobytes()
    # Same seed with and without realism: the same scenario sequence (realism draws from its own child stream).
    ideal = rollout(make(max_episode_time_s=0.02), 21, 600, low=-1.0, high=0.0)
    resets_a = [s[4]["scenario"] for s in a if s[4]["time"] == 0.0]
    resets_i = [s[4]["scenario"] for s in ideal if s[4]["time"] == 0.0]
    n = min(len(resets_a), len(resets_i))
    assert n >= 3 and resets_a[:n] == resets_i[:n]


def test_reseeding_restarts_the_realism_stream() -> None:
    env = make(realism="harsh")
    first = rollout(env, 8, 50)
    env.reset()  # an unseeded reset moves on ...
    again = rollout(env, 8, 50)  # ... and reseeding replays
    assert all(x[0].tobytes() == y[0].tobytes() for x, y in zip(first, again, strict=True))
    d = derive_generator(np.random.default_rng(8)).random(3)
    assert (d == derive_generator(np.random.default_rng(8)).random(3)).all()


def test_env_with_realism_pickles_mid_episode() -> None:
    env = make(realism="harsh")
    env.reset(seed=4, options=NOMINAL)
    for _ in range(20):
        env.step(act(-0.5))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        o1, r1, *_ = env.step(act(-0.4))
        o2, r2, *_ = clone.step(act(-0.4))
        assert o1.tobytes() == o2.tobytes() and r1 == r2


REALISM_INFO_KEYS = ("displacement", "pressure_bottom", "valve_area", "valve_command", "reward_tracking")
CHAOS = {"profile": "harsh", "sensor_delay_steps": (0, 3), "valve_dead_steps": (0, 2), "p_valve_stuck": 0.3,
         "p_valve_reduced": 0.3, "fault_time_s": (0.0, 0.01), "valve_min_opening_frac": (0.0, 0.05)}


@pytest.mark.parametrize("realism", ["lab", "harsh", CHAOS])
def test_vector_sub_env_i_equals_a_single_env_seeded_seed_plus_i_with_realism(realism) -> None:
    ended = compare_vector_with_singles(4, 700, seed=42, action_range=(-1.0, 0.0), info_keys=REALISM_INFO_KEYS,
                                        realism=realism, max_episode_time_s=0.02)
    assert ended >= 4 * 3


def test_parallel_vector_env_with_realism_equals_single_envs() -> None:
    n = PARALLEL_MIN_ENVS + 8
    ended = compare_vector_with_singles(n, 300, seed=9, rows=[0, 37, n - 1], action_range=(-1.0, 0.0),
                                        info_keys=REALISM_INFO_KEYS, realism=CHAOS, max_episode_time_s=0.02)
    assert ended >= 3


# ---------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize(("spec", "message"), [
    ({"noise_std": (1.0,) * 8}, "realism.noise_std must be 9 numbers"),
    ({"noise_std": {"pressure_top_pa": -1.0}}, r"realism.noise_std\[pressure_top_pa\] must be >= 0"),
    ({"noise_std": {"pressure": 1.0}}, r"realism.noise_std: unknown channel\(s\) \['pressure'\]"),
    ({"bias": (math.nan,) * 9}, r"realism.bias\[displacement_m\] must be finite"),
    ({"quantization": "fine"}, "realism.quantization must be 9 numbers"),
    ({"noise_scale": (2.0, 1.0)}, r"realism.noise_scale must be .* within \[0, 10\] with low <= high"),
    ({"noise_scale": 11.0}, r"within \[0, 10\]"),
    ({"sensor_delay_steps": 1.5}, r"realism.sensor_delay_steps must be an integer .* within \[0, 100\]"),
    ({"sensor_delay_steps": (0, 101)}, r"realism.sensor_delay_steps .* \[0, 100\] control periods"),
    ({"accel_filter_tau_s": 0.2}, r"realism.accel_filter_tau_s must be .* \[0, 0.1\] s"),
    ({"valve_tau_s": -1e-4}, r"realism.valve_tau_s must be .* \[0, 0.1\] s"),
    ({"valve_tau_s": (1e-4, 2e-4, 3e-4)}, "realism.valve_tau_s must be"),
    ({"valve_full_stroke_time_s": 2.0}, r"realism.valve_full_stroke_time_s must be .* \[0, 1\] s"),
    ({"valve_dead_steps": -1}, r"realism.valve_dead_steps must be .* \[0, 100\]"),
    ({"valve_dead_steps": True}, "realism.valve_dead_steps must be an integer"),
    ({"valve_min_opening_frac": 1.5}, r"realism.valve_min_opening_frac must be .* \[0, 1\] \(fraction of A_max\)"),
    ({"leak_area_m2": 1e-3}, r"realism.leak_area_m2 must be .* \[0, 0.0001\] m\^2"),
    ({"p_valve_stuck": 1.5}, r"realism.p_valve_stuck must be a probability in \[0, 1\]"),
    ({"p_valve_reduced": "often"}, "realism.p_valve_reduced must be a number"),
    ({"p_valve_stuck": 0.6, "p_valve_reduced": 0.6}, r"realism.p_valve_reduced must be in \[0, 1 - p_valve_stuck\]"),
    ({"fault_time_s": (-1.0, 0.0)}, r"realism.fault_time_s must be .* \[0, 10\] s"),
    ({"fault_max_opening_frac": 2.0}, r"realism.fault_max_opening_frac must be .* \[0, 1\]"),
    ({"nois_std": (0.0,) * 9}, r"realism: unknown key\(s\) \['nois_std'\]; accepted keys are"),
    ({"profile": "field"}, r"unknown realism profile 'field'; profiles are \['harsh', 'ideal', 'lab'\]"),
    ("field", "unknown realism profile 'field'"),
    (3, "realism must be a profile name"),
])
def test_every_realism_field_is_validated(spec, message) -> None:
    with pytest.raises(ValueError, match=message):
        RealismParams.from_any(spec)
    with pytest.raises(ValueError, match=message):
        make(realism=spec)


def test_vector_env_validates_realism_too() -> None:
    with pytest.raises(ValueError, match="realism.valve_tau_s"):
        make_vec(2, realism={"valve_tau_s": 1.0})


def test_info_reports_command_and_actual_area_only_with_realism() -> None:
    _, info = make().reset(seed=0)
    assert "valve_command" not in info
    env = make(realism="lab")
    _, info = env.reset(seed=0)
    assert info["valve_command"] == 0.0 and info["valve_area"] == 0.0
    *_, info = env.step(act(0.0))
    assert info["valve_command"] == area_of(0.0) and 0.0 < info["valve_area"] < info["valve_command"]  # the lag
    envs = make_vec(2, realism="lab")
    envs.reset(seed=0)
    *_, info = envs.step(np.zeros((2, 1), dtype=np.float32))
    assert info["valve_command"].shape == (2,) and (info["valve_area"] < info["valve_command"]).all()
