"""The physics against an independent reference (``tests/reference.py``) and against closed-form results.

(a) the kernel's right-hand side equals the reference one at random states; (b) the closed valve against
the analytic adiabatic stop (Eqs. 20-21, facts.md); (c) invariants: mass (Eq. 19), the isentropic upstream
chamber (Eq. 20a), the total energy balance (Eq. 21) with the valve open and disturbances; (d) whole
episodes of the env against ``solve_ivp`` at rtol 1e-9 (peak force within 0.5 %, trajectories close);
(e) the orifice flow law.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import reference as ref

import impact_gym
from impact_gym.absorber_batch import AbsorberBatch
from impact_gym.physics import kernel as K
from impact_gym.physics.flow import flow_function, laminar_conductance, mass_flow
from impact_gym.physics.params import N_ODE, S_M1, S_M2, S_W_CONTACT, S_W_DIST, AbsorberParams
from impact_gym.scenario import PRESETS, Scenario

ABSORBER = AbsorberParams()
DT = 1e-4  # default control period [s]
A_MAX = ABSORBER.valve_area_max_m2
KAPPA, GAS_R, CD, R_LAM = ABSORBER.kappa, ABSORBER.gas_constant_j_kgk, ABSORBER.discharge_coefficient, 0.99


# ---------------------------------------------------------------------------------------------- helpers
def area_to_action(area_m2: float) -> np.ndarray:
    return np.array([2.0 * area_m2 / A_MAX - 1.0], dtype=np.float32)


def run_env(scenario, areas_m2, max_steps: int = 1500, **kwargs):
    """One episode of the registered env with ``areas_m2[k]`` at step k (held after the end of the list).

    Returns (per-step info list, final info, per-step copies of the kernel state).
    """
    env = gym.make(impact_gym.ENV_ID, **kwargs)
    env.reset(seed=0, options={"scenario": scenario})
    sim = env.unwrapped.simulator
    infos, states = [], []
    for k in range(max_steps):
        area = areas_m2[min(k, len(areas_m2) - 1)]
        _, _, terminated, truncated, info = env.step(area_to_action(area))
        infos.append(info)
        states.append(sim.state[0].copy())
        if terminated or truncated:
            break
    env.close()
    return infos, info, np.array(states)


def varying_areas(n: int, seed: int, mean: float = 4e-6, swing: float = 3e-6) -> np.ndarray:
    """Deterministic valve signal, piecewise constant per control step: a slow sine plus seeded noise."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    return np.clip(mean + swing * np.sin(2 * np.pi * k / 37.0) + 2e-6 * (rng.random(n) - 0.5), 0.0, A_MAX)


def kernel_row(scenario: Scenario) -> np.ndarray:
    batch = AbsorberBatch(1, ABSORBER, DT, 0.15, impact_gym.RewardParams())
    batch.begin_episode(0, scenario)
    return batch.prm[0].copy()


# ---------------------------------------------------------------------------------------------- (a) rhs
def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """States spread over every flow regime: choked, unchoked, laminar, both directions, equal pressures."""
    m = ref.Model.build(ABSORBER, PRESETS["single-nominal"])
    y = np.zeros((n, N_ODE))
    y[:, 0] = rng.uniform(0.0, 0.093, n)
    y[:, 1] = rng.uniform(-8.0, 12.0, n)
    y[:, 2] = y[:, 0] + rng.uniform(-2e-3, 2e-3, n)  # overlap of object II both signs
    y[:, 3] = y[:, 1] + rng.uniform(-3.0, 3.0, n)
    t1, t2 = rng.uniform(120.0, 1500.0, n), rng.uniform(120.0, 1500.0, n)
    p2 = 10 ** rng.uniform(4.0, 7.5, n)
    ratio = np.concatenate(
        [
            10 ** rng.uniform(-2.0, 2.0, n - n // 2),  # broad: choked and unchoked, both directions
            1.0 + rng.uniform(-0.02, 0.02, n // 2),  # around the laminar segment and equal pressures
        ]
    )
    ratio[:5] = 1.0
    p1 = p2 * ratio
    vol1 = m.v1_0 + m.area * y[:, 0]
    vol2 = m.v2_0 - m.area * y[:, 0]
    y[:, 4] = p1 * vol1 / (GAS_R * t1)
    y[:, 5] = p2 * vol2 / (GAS_R * t2)
    y[:, 6], y[:, 7] = t1, t2
    y[:, 8] = rng.uniform(-50.0, 50.0, n)
    y[:, 9] = rng.uniform(0.0, 50.0, n)
    return y


@pytest.mark.parametrize("law", ["linear", "hunt-crossley"])
def test_kernel_rhs_equals_reference_rhs_at_random_states(law: str) -> None:
    # Every disturbance and a second object present, so every term of the right-hand side is exercised.
    contact = {"contact_damping": 1500.0} if law == "linear" else {
        "contact_law": law, "contact_stiffness": 1e8, "contact_damping": 2e8, "contact_exponent": 1.5}
    scenario = Scenario(mass=4.0, velocity=4.5, stiffness=2000.0, damping=40.0, friction=15.0, external_force=30.0,
                        second_mass=2.0, second_velocity=5.0, second_time=5e-3, **contact)
    prm = kernel_row(scenario)
    model = ref.Model.build(ABSORBER, scenario)
    rng = np.random.default_rng(20231128)
    states = random_states(rng, 600)
    areas = np.where(rng.random(len(states)) < 0.15, 0.0, rng.uniform(0.0, A_MAX, len(states)))
    active = rng.random(len(states)) < 0.5
    got = np.empty_like(states)
    want = np.empty_like(states)
    for i, (y, area, act) in enumerate(zip(states, areas, active, strict=True)):
        K.rhs(y.copy(), prm, float(area), 1.0 if act else 0.0, got[i])
        want[i] = ref.rhs(model, y, float(area), bool(act))
    # Relative to each component's magnitude over the sample (the temperature rates are differences of
    # large terms, so a pure per-entry rtol would flag round-off).
    scale = np.abs(want).max(axis=0)
    assert (scale > 0).all()
    err = np.abs(got - want) - 1e-10 * np.abs(want)
    assert (err <= 1e-12 * scale).all(), np.unravel_index(np.argmax(err / scale), err.shape)
    # The sample does reach the regimes it claims to (or the comparison proves little).
    p1 = states[:, 4] * GAS_R * states[:, 6] / (model.v1_0 + model.area * states[:, 0])
    p2 = states[:, 5] * GAS_R * states[:, 7] / (model.v2_0 - model.area * states[:, 0])
    r = np.minimum(p1, p2) / np.maximum(p1, p2)
    r_c = ref.critical_ratio(KAPPA)
    assert (r < r_c).sum() > 20 and ((r > r_c) & (r < R_LAM)).sum() > 20 and (r > R_LAM).sum() > 20
    assert (p1 > p2).sum() > 50 and (p2 > p1).sum() > 50
    f_c = np.array([ref.contact(model, y, bool(a)) for y, a in zip(states, active, strict=True)])
    assert (f_c > 0).sum() > 20 and ((f_c == 0) & active).sum() > 20


def test_reference_rhs_catches_a_wrong_equation() -> None:
    # Guard against a vacuous comparison: a kernel with the enthalpy of the receiving chamber instead of the
    # upstream one (a classic slip) would differ from the reference by far more than the tolerance above.
    model = ref.Model.build(ABSORBER, PRESETS["single-nominal"])
    y = random_states(np.random.default_rng(1), 8)[5]
    y[6], y[7] = 250.0, 600.0
    good = ref.rhs(model, y, 10e-6, False)
    vol1, vol2, p1, p2 = ref.gas(model, y)
    q = ref.mass_flow(model, 10e-6, p1, y[6], p2, y[7])
    wrong_dt1 = (q * (model.cp * y[6] - model.cv * y[6]) - p1 * model.area * y[1]) / (model.cv * y[4])
    assert abs(wrong_dt1 - good[6]) > 1e-6 * abs(good[6])


# ---------------------------------------------------------------------------------------------- (b) closed valve
def test_analytic_closed_valve_stop_matches_facts() -> None:
    stop = ref.closed_valve_stop(ABSORBER, 5.0, 5.0)
    assert stop.displacement_m == pytest.approx(0.0707, abs=0.05e-3)
    assert stop.peak_force_n == pytest.approx(2642.0, abs=1.0)
    assert stop.time_s == pytest.approx(0.0207, abs=0.05e-3)
    assert stop.p2_pa == pytest.approx(2.1e6, rel=0.01)
    assert stop.t2_k == pytest.approx(512.0, abs=1.0)


def test_reference_closed_valve_matches_analytic_solution() -> None:
    stop = ref.closed_valve_stop(ABSORBER, 5.0, 5.0)
    n = int(math.ceil(stop.time_s / DT)) + 2
    traj = ref.simulate(ABSORBER, PRESETS["single-nominal"], np.zeros(n), DT, samples_per_step=40)
    assert traj.peak_force == pytest.approx(stop.peak_force_n, rel=1e-7)
    # Closed valve: masses constant and both chambers isentropic (Eq. 20 with m constant).
    np.testing.assert_allclose(traj.y[:, ref.IM1], traj.y[0, ref.IM1], rtol=0)
    m = ref.Model.build(ABSORBER, PRESETS["single-nominal"])
    vol2 = m.v2_0 - m.area * traj.y[:, ref.IU1]
    np.testing.assert_allclose(traj.p2, m.p0 * (m.v2_0 / vol2) ** m.kappa, rtol=1e-8)
    # The velocity changes sign between the two step ends around the analytic stop time.
    k = int(np.searchsorted(traj.t, stop.time_s))
    assert traj.y[k - 1, ref.IV1] > 0.0 > traj.y[k, ref.IV1]


def test_env_closed_valve_matches_analytic_stop() -> None:
    stop = ref.closed_valve_stop(ABSORBER, 5.0, 5.0)
    infos, final, states = run_env("single-nominal", [0.0])
    assert final["bottomed_out"] is False
    # Terminated at the end of the step after the first control step ending after the stop.
    assert stop.time_s + DT <= final["time"] < stop.time_s + 2 * DT
    assert final["max_displacement"] == pytest.approx(stop.displacement_m, abs=5e-6)
    assert final["peak_force"] == pytest.approx(stop.peak_force_n, rel=1e-4)
    assert max(i["pressure_bottom"] for i in infos) == pytest.approx(stop.p2_pa, rel=1e-4)
    assert states[:, 7].max() == pytest.approx(stop.t2_k, rel=1e-4)


# ---------------------------------------------------------------------------------------------- (c) invariants
def energy_residual(states: np.ndarray, infos: list[dict], e_start: float) -> np.ndarray:
    """KE0 + E_gas0 - (KE + E_gas + W_dist + W_contact) at every step end [J] (Eq. 21 with the accumulators)."""
    sim_gas = []
    m = ref.Model.build(ABSORBER, PRESETS["single-nominal"])
    for y in states:
        sim_gas.append(ref.gas_energy(m, y))
    ke = np.array([i["kinetic_energy"] for i in infos])
    return e_start - (ke + np.array(sim_gas) + states[:, S_W_DIST] + states[:, S_W_CONTACT])


def initial_energy(scenario: Scenario) -> float:
    m = ref.Model.build(ABSORBER, scenario)
    y0 = m.initial_state()
    return ref.kinetic_energy(m, y0) + ref.gas_energy(m, y0)


def test_mass_is_conserved_to_round_off_with_a_varying_valve() -> None:
    infos, final, states = run_env("double-10.4ms", varying_areas(2000, seed=3, mean=8e-6, swing=8e-6))
    assert len(infos) > 100
    m0 = sum(ABSORBER.initial_gas_mass_kg)
    total = states[:, S_M1] + states[:, S_M2]
    assert np.abs(total - m0).max() <= 1e-13 * m0  # Eq. (19)
    assert np.ptp(states[:, S_M1]) > 0.3 * ABSORBER.initial_gas_mass_kg[0]  # gas did flow


def test_upstream_bottom_chamber_is_isentropic_with_the_valve_open() -> None:
    # Eq. (20a): p2 V2^kappa / m2^kappa is constant while the bottom chamber is upstream (it only loses gas);
    # the top chamber, receiving hot gas and mixing, is not isentropic: the test can tell them apart.
    infos, final, states = run_env("single-nominal", [7.3e-6])
    p1 = np.array([i["pressure_top"] for i in infos])
    p2 = np.array([i["pressure_bottom"] for i in infos])
    upstream = np.cumprod(p2 > p1).astype(bool)  # prefix of steps with the bottom chamber upstream throughout
    assert upstream.sum() > 150
    m = ref.Model.build(ABSORBER, PRESETS["single-nominal"])
    u = states[upstream, 0]
    vol1, vol2 = m.v1_0 + m.area * u, m.v2_0 - m.area * u
    m1, m2 = states[upstream, S_M1], states[upstream, S_M2]
    m1_0, m2_0 = ABSORBER.initial_gas_mass_kg
    inv_bottom = p2[upstream] * (vol2 / m2) ** KAPPA
    inv_top = p1[upstream] * (vol1 / m1) ** KAPPA
    c_bottom = m.p0 * (m.v2_0 / m2_0) ** KAPPA
    c_top = m.p0 * (m.v1_0 / m1_0) ** KAPPA
    assert np.abs(inv_bottom / c_bottom - 1.0).max() < 1e-8  # RK4 truncation (5e-11 measured)
    assert np.abs(inv_top / c_top - 1.0).max() > 1e-2


@pytest.mark.parametrize(
    "scenario, areas",
    [
        ("single-nominal", [7.3e-6]),
        (Scenario(mass=5.0, velocity=5.0, stiffness=2000.0, damping=40.0, friction=20.0, external_force=50.0),
         varying_areas(2000, seed=5)),
        ("bouncing-10.4ms-contact-low", varying_areas(2000, seed=7, mean=6e-6)),
        ("double-10.4ms-contact-low", varying_areas(2000, seed=7, mean=6e-6)),
        (Scenario(mass=4.0, velocity=4.5, second_mass=2.0, second_velocity=5.0, second_time=10.4e-3,
                  contact_damping=150.0, contact_bonded=True), varying_areas(2000, seed=7, mean=6e-6)),
    ],
    ids=["open-7.3mm2", "all-disturbances-varying", "double-impact-soft-contact", "double-impact-hunt-crossley",
         "double-impact-bonded"],
)
def test_energy_balance_eq21_holds_with_the_accumulators(scenario, areas) -> None:
    sc = impact_gym.resolve_scenario(scenario)
    infos, final, states = run_env(sc, areas)
    e0 = initial_energy(sc)
    res = energy_residual(states, infos, e0)
    e_imp = sc.impact_energy_j
    assert np.abs(res).max() < 1e-7 * e_imp  # RK4 truncation only (about 1e-9 measured)
    # The accumulators carry real energy in the disturbed cases, so the balance would fail without them.
    external_work = states[-1, S_W_DIST] + states[-1, S_W_CONTACT]
    if sc.stiffness or sc.damping or sc.friction or sc.has_second_impact:
        assert abs(external_work) > 0.01 * e_imp


# ---------------------------------------------------------------------------------------------- (d) env vs solve_ivp
ENV_CASES = {
    "nominal-closed": ("single-nominal", [0.0]),
    "nominal-fixed-7.3mm2": ("single-nominal", [7.3e-6]),
    "nominal-fixed-13mm2-bottoms-out": ("single-nominal", [13e-6]),
    "nominal-open-hits-the-stop": ("single-nominal", [A_MAX]),
    "double-10.4ms-open-hits-the-stop": ("double-10.4ms", [A_MAX]),
    "nominal-slow-touch-of-the-stop": ("single-nominal", [7.6e-6]),
    "elastic-fixed-7.3mm2": ("single-elastic", [7.3e-6]),
    "viscous-fixed-13mm2-heavy": ({"mass": 9.0, "velocity": 4.0, "damping": 40.0}, [13e-6]),
    "elastic-varying": ("single-elastic", varying_areas(2000, seed=11)),
    "viscous-varying": ("single-viscous", varying_areas(2000, seed=12, mean=5e-6)),
    "double-10.4ms-closed": ("double-10.4ms", [0.0]),
    "double-10.4ms-fixed-5mm2": ("double-10.4ms", [5e-6]),
    "double-10.4ms-varying": ("double-10.4ms", varying_areas(2000, seed=13)),
    "double-mid-step-arrival-varying": (
        {"mass": 4.0, "velocity": 4.5, "second_mass": 2.0, "second_velocity": 5.0, "second_time": 7.35e-3,
         "contact_damping": 400.0},
        varying_areas(2000, seed=14),
    ),
    "double-hunt-crossley-low-varying": ("double-10.4ms-contact-low", varying_areas(2000, seed=16)),
    "double-hunt-crossley-high-fixed-5mm2": ("double-10.4ms-contact-high", [5e-6]),
    "double-bonded-soft-contact-varying": (
        {"mass": 4.0, "velocity": 4.5, "second_mass": 2.0, "second_velocity": 5.0, "second_time": 10.4e-3,
         "contact_damping": 150.0, "contact_bonded": True},
        varying_areas(2000, seed=15),
    ),
}


@pytest.mark.parametrize("case", list(ENV_CASES))
def test_env_matches_solve_ivp_reference(case: str) -> None:
    spec, areas = ENV_CASES[case]
    scenario = impact_gym.resolve_scenario(spec)
    infos, final, states = run_env(scenario, areas)
    applied = np.array([i["valve_area"] for i in infos])  # exactly what the env held (float32 action -> area)
    traj = ref.simulate(ABSORBER, scenario, applied, DT)
    assert final["peak_force"] == pytest.approx(traj.peak_force, rel=5e-3)  # the acceptance criterion
    # Trajectories: state at every control-step end both reached (the env stops at the stroke end a sub-step
    # after the reference's exact event).
    n = min(len(traj.t), len(infos))
    assert n >= len(infos) - 1
    t_env = np.array([i["time"] for i in infos[:n]])
    np.testing.assert_allclose(t_env, traj.t[:n], atol=1e-12)
    u = np.array([i["displacement"] for i in infos[:n]])
    v = np.array([i["velocity"] for i in infos[:n]])
    force = np.array([i["force_abs"] for i in infos[:n]])
    p2 = np.array([i["pressure_bottom"] for i in infos[:n]])
    assert np.abs(u - traj.y[:n, ref.IU1]).max() < 1e-6  # m (stroke 94 mm)
    assert np.abs(v - traj.y[:n, ref.IV1]).max() < 1e-4 * scenario.velocity
    # The end stop multiplies a position difference by its stiffness (a 20 nm drift after 75 ms of creeping is
    # 0.4 N at a slow touch): its share of the force is held to 0.1 um of penetration, the rest to 1e-4 of the peak.
    model = ref.Model.build(ABSORBER, scenario)
    f_stop = np.array([i["force_stop"] for i in infos[:n]])
    f_stop_ref = np.array([ref.end_stop(model, y[ref.IU1], y[ref.IV1]) for y in traj.y[:n]])
    assert np.abs((force - f_stop) - (traj.force[:n] - f_stop_ref)).max() < 1e-4 * traj.peak_force
    depth = np.maximum(traj.y[:n, ref.IU1] - model.stop_face, 0.0)
    k_tangent = 1.5 * model.stop_k * np.sqrt(depth) * (1.0 + model.stop_alpha * np.abs(traj.y[:n, ref.IV1]))
    assert (np.abs(f_stop - f_stop_ref) <= k_tangent * 1e-7 + 1e-4 * traj.peak_force).all()
    assert np.abs(p2 - traj.p2[:n]).max() < 1e-4 * traj.p2.max()
    np.testing.assert_allclose(states[:n, S_M1], traj.y[:n, ref.IM1], rtol=1e-4)
    if scenario.has_second_impact:
        np.testing.assert_allclose(states[:n, 3], traj.y[:n, ref.IV2], atol=1e-3)
        assert max(i["force_contact"] for i in infos) > 100.0  # object II did hit
    # Ending: the env ends where object I has stopped or rebounds (v <= 0), and so does the reference there; the
    # stop's force is in the peak when the case reaches it.
    assert traj.reached_end_time is None and len(traj.t) == len(infos)
    assert final["velocity"] <= 0.0 and traj.y[-1, ref.IV1] <= 1e-6 * scenario.velocity
    face = ABSORBER.stop_position_m
    if final["max_displacement"] > face:
        assert max(i["force_stop"] for i in infos) > 0.0


# ---------------------------------------------------------------------------------------------- (e) flow law
def test_flow_function_equals_reference_flow_law() -> None:
    r = np.concatenate([np.linspace(0.0, 1.0, 2001), [ref.critical_ratio(KAPPA), R_LAM, 1.0 - 1e-12]])
    got = np.array([flow_function(x, KAPPA, R_LAM) for x in r])
    want = np.array([ref.psi(x, KAPPA, R_LAM) for x in r])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    # facts.md's Saint-Venant-Wantzel forms, literally.
    k = KAPPA
    choked = math.sqrt(k * (2 / (k + 1)) ** ((k + 1) / (k - 1)))
    assert flow_function(0.3, k, R_LAM) == pytest.approx(choked, rel=1e-14)
    x = 0.8
    assert flow_function(x, k, R_LAM) == pytest.approx(
        math.sqrt(2 * k / (k - 1) * (x ** (2 / k) - x ** ((k + 1) / k))), rel=1e-14
    )


def test_flow_is_continuous_at_the_critical_ratio() -> None:
    r_c = ref.critical_ratio(KAPPA)
    assert r_c == pytest.approx(0.528, abs=5e-4)
    below, above = flow_function(r_c * (1 - 1e-9), KAPPA, R_LAM), flow_function(r_c * (1 + 1e-9), KAPPA, R_LAM)
    assert above == pytest.approx(below, rel=1e-12)
    # Smooth as well: the unchoked branch has its maximum (zero slope) at r_c.
    h = 1e-5
    slope = (flow_function(r_c + 2 * h, KAPPA, R_LAM) - flow_function(r_c + h, KAPPA, R_LAM)) / h
    assert abs(slope) < 1e-3


def test_laminar_segment_is_continuous_and_linear() -> None:
    psi_lam = ref.psi_isentropic(R_LAM, KAPPA)
    assert flow_function(R_LAM - 1e-12, KAPPA, R_LAM) == pytest.approx(psi_lam, rel=1e-9)
    assert flow_function(R_LAM, KAPPA, R_LAM) == pytest.approx(psi_lam, rel=1e-12)
    assert flow_function(1.0, KAPPA, R_LAM) == 0.0
    assert flow_function(0.5 * (1 + R_LAM), KAPPA, R_LAM) == pytest.approx(0.5 * psi_lam, rel=1e-12)
    # Below the isentropic value (which has an infinite slope at r = 1) but never by more than it.
    for x in np.linspace(R_LAM, 1.0, 11)[1:-1]:
        assert 0.0 < flow_function(x, KAPPA, R_LAM) < ref.psi_isentropic(x, KAPPA)
    # The conductance the sub-step count uses is the real slope dQ / d(p_up - p_down) of the segment.
    p_up, t_up, area = 1e6, 400.0, 10e-6
    dp = 1e3  # 0.1 %: inside the segment
    q = mass_flow(area, p_up - dp, 300.0, p_up, t_up, KAPPA, GAS_R, CD, R_LAM)[0]
    assert laminar_conductance(area, t_up, KAPPA, GAS_R, CD, R_LAM) == pytest.approx(q / dp, rel=1e-9)


def test_flow_function_is_monotone_and_bounded() -> None:
    r = np.linspace(0.0, 1.0, 5001)
    vals = np.array([flow_function(x, KAPPA, R_LAM) for x in r])
    assert (np.diff(vals) <= 1e-15).all()
    assert vals[0] == pytest.approx(vals.max()) and vals[-1] == 0.0
    # Ratios outside [0, 1] (round-off at equal pressures) are clipped, never NaN.
    assert flow_function(1.0 + 1e-9, KAPPA, R_LAM) == 0.0
    assert flow_function(-1e-9, KAPPA, R_LAM) == pytest.approx(vals[0])


@pytest.mark.parametrize("p_hi, p_lo", [(2e6, 3e5), (6e5, 4e5), (3.01e5, 3e5), (3e5, 3e5)])
def test_reversed_flow_is_the_mirror_image(p_hi: float, p_lo: float) -> None:
    area, t_hot, t_cold = 12e-6, 480.0, 260.0
    q_fwd, t_up_fwd = mass_flow(area, p_lo, t_cold, p_hi, t_hot, KAPPA, GAS_R, CD, R_LAM)  # bottom upstream
    q_rev, t_up_rev = mass_flow(area, p_hi, t_hot, p_lo, t_cold, KAPPA, GAS_R, CD, R_LAM)  # top upstream
    assert q_rev == -q_fwd
    assert t_up_fwd == t_hot and (t_up_rev == t_hot or p_hi == p_lo)
    if p_hi > p_lo:
        assert q_fwd > 0.0
        # The magnitude is Cd A p_up psi(r) / sqrt(R T_up) with the upstream chamber's own state.
        expect = CD * area * p_hi * ref.psi(p_lo / p_hi, KAPPA, R_LAM) / math.sqrt(GAS_R * t_hot)
        assert q_fwd == pytest.approx(expect, rel=1e-13)
    else:
        assert q_fwd == 0.0
    assert mass_flow(0.0, p_lo, t_cold, p_hi, t_hot, KAPPA, GAS_R, CD, R_LAM)[0] == 0.0


# ---------------------------------------------------------------------------------------------- cylinder ends
def test_fast_bottom_out_crushes_the_stop_with_physical_values() -> None:
    # 35 kg at 27 m/s into a closed absorber: far more energy than the gas and the end stop can store; the stop
    # is crushed (80 % of its 2 mm) and the episode ends there. Before the fix of v0 a sub-step carried the
    # piston past u = d and the last step reported p2 ~ 1e19 Pa, v1 ~ -2e5 m/s.
    scenario = Scenario(mass=35.0, velocity=27.0)
    infos, final, states = run_env(scenario, [0.0])
    crush = ABSORBER.stop_position_m + 0.8 * ABSORBER.end_margin_m
    quarter = 0.25 * ABSORBER.end_margin_m  # the largest sub-step advance near the stop
    assert final["bottomed_out"] and crush <= final["displacement"] < crush + quarter
    assert final["peak_force"] > 1e6  # the crushed stop's force
    assert 0.0 < final["velocity"] <= 27.0
    assert final["kinetic_energy"] <= scenario.impact_energy_j
    res = energy_residual(states, infos, initial_energy(scenario))
    assert np.abs(res).max() < 1e-4 * scenario.impact_energy_j  # the crushing step: 1.8e-5 measured
    assert np.abs(res[:-1]).max() < 1e-6 * scenario.impact_energy_j
    assert final["reward_residual_energy"] >= -5.0


def test_piston_pulled_back_past_the_top_stops_at_the_top_end() -> None:
    # A pulling external force and an open valve drive the piston back to the top of the cylinder while
    # object II is still to come; the top chamber (6 mm of cylinder) empties. Before the fix V1 went to
    # its 1e-12 m^3 floor and T1 to -1.6e12 K; now the episode ends at the top end, like at the stroke end.
    scenario = Scenario(mass=0.726, velocity=0.565, external_force=-423.0, second_mass=26.8, second_velocity=4.67,
                        second_time=10e-3)
    infos, final, states = run_env(scenario, [A_MAX])
    top_margin = 0.25e-3  # the top chamber down to 0.25 mm of cylinder (forces.top_position)
    top_pos = top_margin - ABSORBER.top_volume0_m3 / (math.pi * ABSORBER.piston_diameter_m**2 / 4)
    assert final["displacement"] <= top_pos < final["displacement"] + 0.5 * top_margin
    assert final["time"] < scenario.second_time and final["bottomed_out"]
    assert (states[:, 6] > 0.0).all() and (states[:, S_M1] > 0.0).all()
    res = energy_residual(states, infos, initial_energy(scenario))
    assert np.abs(res).max() < 1e-6 * (scenario.impact_energy_j + 100.0)


def test_bonded_contact_pulls_and_keeps_the_objects_joined() -> None:
    """Unilateral contact: object II bounces off a soft contact and the force never pulls; bonded: the same
    spring-damper pulls (negative force) and the gap never opens beyond the spring's stretch under that pull."""
    base = {"mass": 4.0, "velocity": 4.5, "second_mass": 2.0, "second_velocity": 5.0, "second_time": 10.4e-3,
            "contact_damping": 150.0}
    areas = [6e-6]
    uni, _, uni_states = run_env(impact_gym.resolve_scenario(base), areas)
    bond, _, bond_states = run_env(impact_gym.resolve_scenario({**base, "contact_bonded": True}), areas)
    f_uni = np.array([i["force_contact"] for i in uni])
    f_bond = np.array([i["force_contact"] for i in bond])
    assert f_uni.min() >= 0.0 and f_uni.max() > 100.0
    assert f_bond.min() < -50.0  # it pulls

    def gap_after_arrival(infos, states) -> np.ndarray:
        """u1 - u2 [m] (> 0 once object II lags behind) after object II's arrival."""
        arrived = np.array([i["time"] for i in infos]) > 10.5e-3
        return (states[:, 0] - states[:, 2])[arrived]

    bounce = gap_after_arrival(uni, uni_states).max()
    stretch = gap_after_arrival(bond, bond_states).max()
    assert bounce > 1.5e-3  # separated by millimetres: a real bounce (2.35 mm measured)
    # Joined: only the spring's stretch under the pull (0.90 mm measured, |F_min| / k = 0.91 mm).
    k_contact = impact_gym.resolve_scenario(base).contact_stiffness
    assert stretch < min(0.5 * bounce, 1.2 * -f_bond.min() / k_contact)


# ---------------------------------------------------------------------------------------------- end stop (env v1)
def test_bottoming_out_shows_as_the_stop_spike_in_the_peak_force() -> None:
    """A fully open valve on the nominal case hits the end stop: its spike is the peak force, far above the closed
    valve's 3.3 times the realisable optimum (840.4 N, the oracle's), and the episode is a bottom-out; the
    closed valve stops in the gas and never touches the stop."""
    optimum = 840.4
    _, closed, _ = run_env("single-nominal", [0.0])
    infos, wide, _ = run_env("single-nominal", [A_MAX])
    assert not closed["bottomed_out"] and closed["max_displacement"] < ABSORBER.stop_position_m
    assert 3.0 < closed["peak_force"] / optimum < 3.3
    assert wide["bottomed_out"] and wide["peak_force"] / optimum > 30.0  # 163 measured
    stop = np.array([i["force_stop"] for i in infos])
    assert stop.max() > 0.9 * max(i["force_abs"] for i in infos)  # the spike is the stop's
    # The episode ends when object I rebounds from the stop, not at a margin before it.
    assert wide["velocity"] < 0.0 and wide["max_displacement"] > ABSORBER.stop_position_m


def test_bottomed_out_is_arrival_at_the_stop_with_more_than_2_percent() -> None:
    """The flag is the kinetic energy on arriving at the stop (kept in the state), against 2 % of the impact
    energy: a slow touch (7.6 mm^2 fixed: 0.2 % left) is not a bottom-out, a 13 mm^2 orifice's arrival is."""
    from impact_gym.physics.params import S_STOP_KE

    e_imp = 62.5
    touch, final_t, st_t = run_env("single-nominal", [7.6e-6])
    hard, final_h, st_h = run_env("single-nominal", [13e-6])
    assert max(i["force_stop"] for i in touch) > 0.0 and not final_t["bottomed_out"]
    assert 0.0 < st_t[-1, S_STOP_KE] < 0.02 * e_imp
    assert final_h["bottomed_out"] and st_h[-1, S_STOP_KE] > 0.02 * e_imp
    assert final_h["reward_bottom_out"] == -5.0 and final_t["reward_bottom_out"] == 0.0


def test_eppc_plays_its_final_full_opening() -> None:
    """EPPC's termination block (Fig. 2: full opening once stopped or at the stroke end) is played before the
    episode ends, which is when the object has stopped, with almost nothing left."""
    from impact_gym.baselines.eppc import EPPC

    env = gym.make(impact_gym.ENV_ID)
    ctrl = EPPC.from_env(env)
    obs, info = env.reset(seed=0, options={"scenario": "single-nominal"})
    phases = []
    while True:
        action, _ = ctrl.predict(obs)
        phases.append(ctrl.memory(0)["phase"])
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert terminated and phases[-1] == "end" and info["valve_area"] == pytest.approx(A_MAX, rel=1e-6)
    assert info["residual_energy"] < 1e-4 * 62.5 and not info["bottomed_out"]
