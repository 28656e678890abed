"""Realism options, the valve and the leak (``impact_gym.valve``, the kernel's ``P_LEAK_AREA``): lag, rate limit,
dead time, minimum opening and the faults have their intended, measurable effect; the leak equalises the chambers,
counts in the sub-step bound and keeps the energy balance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from realism_cases import A_MAX, DT, NOMINAL, act, area_of, episode, make

import impact_gym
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
from impact_gym.valve import _advance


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
