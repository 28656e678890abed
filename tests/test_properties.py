"""Property tests (hypothesis): random scenarios, far outside the default ranges too, and random valve signals.

For every example: observations, rewards and info stay finite and inside the observation space, the gas
mass is conserved (Eq. 19) and the total energy balance (Eq. 21 with the disturbance and contact work
accumulators) holds within a stated tolerance.

Stated energy tolerances (relative to the energy in play: kinetic energy of both objects, the gas's
internal energy and the work the external force can do over the stroke):

- ``ENERGY_TOL_WIDE`` = 1e-3 over the extreme ranges (masses 0.1-100 kg, velocities 0.1-30 m/s, stiff
  disturbances, hard or very damped contacts, control periods 20 us to 10 ms), each draw moved onto the
  validated envelope (``impact_gym.envelope``) where it lies beyond one of its bounds, so the bounds are drawn
  often. Before the envelope (RK4 at rate * h = 1 for any disturbance) the hardest examples (a 0.2 kg object
  meeting a 15 kg one through a 7500 N s/m contact) lost ~1 % and needed 2e-2; the kernel's own guard now
  refuses more than 1e-3 of the energy in play (``guard.ENERGY_TOLERANCE``). Garbage (the 1e190 J of a
  diverged integration) fails it by far.
- ``ENERGY_TOL_NOMINAL`` = 5e-5 at the default control period over a widened default range (1-20 kg,
  1-10 m/s, the paper's disturbances, contacts of the default kind, moved onto the envelope where beyond it);
  typically 1e-9, 7e-6 for a valve slammed from closed to wide open on 10 MPa, and 2.09e-5 for 10 kg at
  10 m/s with a random valve (a hard bottom-out into the end stop; the same on main before the envelope,
  whose draws had not reached it: the explicit example below).

The explicit ``@example`` cases are regressions of kernel bugs this suite found (see each comment).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import impact_gym
from impact_gym import envelope as E
from impact_gym.physics.params import S_M1, S_M2, S_T1, S_T2, S_U1, S_W_CONTACT, S_W_DIST

ABSORBER = impact_gym.AbsorberParams()
AREA = math.pi * ABSORBER.piston_diameter_m**2 / 4.0
GAS_ENERGY0 = ABSORBER.pressure0_pa * (ABSORBER.top_volume0_m3 + ABSORBER.bottom_volume0_m3) / (ABSORBER.kappa - 1)
M_GAS0 = sum(ABSORBER.initial_gas_mass_kg)
ENERGY_TOL_WIDE = 1e-3
ENERGY_TOL_NOMINAL = 5e-5
MASS_TOL = 1e-11


def within_envelope(scenario: dict) -> dict:
    """``scenario`` with each value beyond a bound of the envelope (``impact_gym.envelope``) moved onto it."""
    sc, m = dict(scenario), scenario["mass"]
    caps = {"stiffness": E.DISTURBANCE_RATE_1_S**2 * m, "damping": E.DISTURBANCE_RATE_1_S * m,
            "friction": E.CAP_RATE_1_S * E.FRICTION_VELOCITY_M_S * m}
    if "second_mass" in sc:
        sc["second_mass"] = min(sc["second_mass"], E.MASS_RATIO_LIMIT * m)
        mu = m * sc["second_mass"] / (m + sc["second_mass"])
        caps.update(contact_stiffness=E.DISTURBANCE_RATE_1_S**2 * mu, contact_damping=E.CONTACT_DAMPING_RATE_1_S * mu)
    for name, cap in caps.items():
        if name in sc:
            sc[name] = min(sc[name], cap)
    if "external_force" in sc:
        a = E.EXTERNAL_ACCELERATION_LIMIT_M_S2 * m
        sc["external_force"] = min(max(sc["external_force"], -a), a)
    return sc


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda x: float(10.0**x))


def maybe(strategy: st.SearchStrategy[float]) -> st.SearchStrategy[float]:
    return st.one_of(st.just(0.0), strategy)


second_impact_wide = st.fixed_dictionaries(
    {
        "second_mass": log_uniform(0.1, 100.0),
        "second_velocity": log_uniform(0.1, 30.0),
        "second_time": log_uniform(1e-4, 0.039),  # before the 0.04 s time limit (env rejects later ones)
        "contact_stiffness": log_uniform(1e4, 1e8),
        "contact_damping": maybe(log_uniform(10.0, 2e4)),
    }
)
scenarios_wide = st.builds(
    lambda base, second: {**base, **(second or {})},
    st.fixed_dictionaries(
        {
            "mass": log_uniform(0.1, 100.0),
            "velocity": log_uniform(0.1, 30.0),
            "stiffness": maybe(log_uniform(10.0, 1e5)),
            "damping": maybe(log_uniform(1.0, 2000.0)),
            "friction": maybe(log_uniform(0.1, 500.0)),
            "external_force": maybe(st.floats(-500.0, 3000.0)),
        }
    ),
    st.one_of(st.none(), second_impact_wide),
)
scenarios_nominal = st.builds(
    lambda base, second: {**base, **(second or {})},
    st.fixed_dictionaries(
        {
            "mass": st.floats(1.0, 20.0),
            "velocity": st.floats(1.0, 10.0),
            "stiffness": maybe(st.floats(0.0, 4000.0)),
            "damping": maybe(st.floats(0.0, 80.0)),
            "friction": maybe(st.floats(0.0, 30.0)),
            "external_force": maybe(st.floats(0.0, 100.0)),
        }
    ),
    st.one_of(
        st.none(),
        st.fixed_dictionaries(
            {
                "second_mass": st.floats(0.5, 5.0),
                "second_velocity": st.floats(2.0, 8.0),
                "second_time": st.floats(2e-3, 20e-3),
                "contact_damping": st.floats(150.0, 5000.0),
            }
        ),
    ),
)
# A valve signal: (kind, seed, parameter). Piecewise constant per control step, a function of the step index.
valve_signals = st.tuples(
    st.sampled_from(["constant", "random", "bang-bang", "sine", "closed-then-open"]),
    st.integers(0, 2**31 - 1),
    st.floats(-1.0, 1.0),
)


def valve_action(signal, k: int, rng: np.random.Generator) -> float:
    kind, _, p = signal
    if kind == "constant":
        return p
    if kind == "random":
        return float(rng.uniform(-1.0, 1.0))
    if kind == "bang-bang":
        return 1.0 if rng.random() < 0.5 else -1.0
    if kind == "sine":
        return float(np.sin(0.05 * k * (1.5 + p)))
    return -1.0 if k < 20 + 100 * (p + 1.0) else 1.0


def check_episode(scenario: dict, signal, control_period_s: float, max_time_s: float, energy_tol: float) -> float:
    """Run one episode, asserting the properties at every step; returns the largest relative energy residual."""
    env = gym.make(impact_gym.ENV_ID, control_period_s=control_period_s, max_episode_time_s=max_time_s)
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    sim = env.unwrapped.simulator
    sc = env.unwrapped.scenario
    e_start = info["kinetic_energy"] + GAS_ENERGY0
    scale = e_start + abs(sc.external_force) * ABSORBER.stroke_m
    rng = np.random.default_rng(signal[1])
    space = env.observation_space
    k = 0
    worst = 0.0
    while True:
        a = np.array([valve_action(signal, k, rng)], dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(a)
        k += 1
        assert obs.dtype == np.float32 and space.contains(obs), obs
        assert math.isfinite(reward)
        for key, value in info.items():
            if isinstance(value, float):
                assert math.isfinite(value), key
        y = sim.state[0]
        assert abs(y[S_M1] + y[S_M2] - M_GAS0) <= MASS_TOL * M_GAS0
        assert y[S_M1] > 0.0 and y[S_M2] > 0.0 and y[S_T1] > 0.0 and y[S_T2] > 0.0
        u = y[S_U1]
        vol1, vol2 = ABSORBER.top_volume0_m3 + AREA * u, ABSORBER.bottom_volume0_m3 - AREA * u
        assert vol1 > 0.0 and vol2 > 0.0  # the piston stays inside the cylinder
        e_gas = (info["pressure_top"] * vol1 + info["pressure_bottom"] * vol2) / (ABSORBER.kappa - 1.0)
        residual = e_start - (info["kinetic_energy"] + e_gas + y[S_W_DIST] + y[S_W_CONTACT])
        assert abs(residual) <= energy_tol * scale, (residual, scale, k)
        worst = max(worst, abs(residual) / scale)
        if terminated or truncated:
            break
    assert k <= round(max_time_s / control_period_s) + 1
    assert math.isfinite(info["peak_force"]) and info["peak_force"] >= 0.0
    assert info["reward_bottom_out"] == (-5.0 if info["bottomed_out"] else 0.0)
    assert info["reward_residual_energy"] == pytest.approx(-5.0 * info["kinetic_energy"] / info["impact_energy"])
    return worst


# Regressions (kernel bugs found here, fixed in impact_gym/physics/kernel.py):
# pulled out past the top of the cylinder by a negative external force with the valve open (T1 was -1.6e12 K);
_PULLED_OUT = {"mass": 0.726, "velocity": 0.565, "stiffness": 3403.0, "external_force": -423.0, "second_mass": 26.8,
               "second_velocity": 4.67, "second_time": 4.55e-3, "contact_stiffness": 17905.0, "contact_damping": 0.0}
# a 10 ms control period with the valve wide open (RK4 diverged to 1e190 J at the old 2000 sub-step cap);
_LONG_PERIOD = {"mass": 0.669, "velocity": 11.54, "stiffness": 10196.0, "friction": 1.136, "second_mass": 0.796,
                "second_velocity": 15.83, "second_time": 0.0266, "contact_stiffness": 183225.0, "contact_damping": 0.0}
# the worst case of the former tolerance: a light object meeting a heavy one through a very damped contact (now
# moved onto the envelope's contact damping, 1e4 mu = 2211 N s/m).
_DAMPED_CONTACT = {"mass": 0.2243, "velocity": 20.91, "stiffness": 13609.0, "second_mass": 15.42,
                   "second_velocity": 0.994, "second_time": 1.415e-4, "contact_stiffness": 27811.0,
                   "contact_damping": 7500.0}


@example(scenario=_PULLED_OUT, signal=("constant", 0, 1.0), control_period_s=1e-5)
@example(scenario={"mass": 35.0, "velocity": 27.0}, signal=("constant", 0, -1.0), control_period_s=1e-4)  # p2 1e19
@example(scenario=_LONG_PERIOD, signal=("constant", 0, 1.0), control_period_s=1e-2)
@example(scenario=_DAMPED_CONTACT, signal=("constant", 0, -1.0), control_period_s=1e-4)
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(
    scenario=scenarios_wide,
    signal=valve_signals,
    control_period_s=st.sampled_from([2e-5, 1e-4, 1e-3, 1e-2]),
)
def test_extreme_scenarios_stay_finite_conserve_mass_and_energy(scenario, signal, control_period_s) -> None:
    check_episode(within_envelope(scenario), signal, control_period_s, max(0.04, control_period_s), ENERGY_TOL_WIDE)


@example(scenario={"mass": 10.0, "velocity": 10.0}, signal=("random", 1, 0.0))  # 2.09e-5
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(scenario=scenarios_nominal, signal=valve_signals)
def test_energy_balance_is_tight_at_the_default_control_period(scenario, signal) -> None:
    check_episode(within_envelope(scenario), signal, 1e-4, 0.06, ENERGY_TOL_NOMINAL)
