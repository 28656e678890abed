"""The validated envelope (``impact_gym.envelope``, ``AbsorberParams`` ranges) and the kernel's physical guard.

- The crash values and the stiff cases of issue 15 are refused at the boundary, naming the field and its range.
- Just inside every bound an episode integrates with the energy balance held (checked from ``info``, not by
  the guard); just outside it is refused, with the field named. The same for the absorber's fields.
- Seeded in-envelope draws (``envelope_fuzz``) run without a guard trip, with positive gas and the balance held;
  draws outside are all refused.
- The guard itself: a parameter row pushed outside the envelope behind the boundary's back (finite garbage:
  the -1.3e9 K, the 4 % and the 49 % of the issue) is refused by the kernel, and the refused step leaves the
  state as it was.
"""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from envelope_fuzz import ABSORBER, GAS_ENERGY0_J, MASS_MIN_KG, OUTSIDE, case, draw_outside, run_checked, valve

import impact_gym
from impact_gym import PhysicsGuardError  # the public name catches the kernel's refusals
from impact_gym import envelope as E
from impact_gym.config import EnvConfig
from impact_gym.physics import guard, substeps
from impact_gym.physics import kernel as K
from impact_gym.physics.params import ABSORBER_RANGES, P_DAMP, P_E0, P_EACC, P_ETOL, P_MASS1, P_STIFF

CONFIG = EnvConfig.build()

ISSUE_CRASHES = [  # accepted before, then crashed in the kernel or the reward's normalisation
    ({"mass": 5.0, "velocity": 1e-170}, "velocity"),  # ZeroDivisionError
    ({"mass": 5.0, "velocity": 1e300}, "velocity"),  # OverflowError
    ({"mass": 1e-80, "velocity": 5.0}, "mass"),  # FloatingPointError "This is a bug"
]
ISSUE_STIFF = [  # accepted before, integrated into finite garbage
    ({"mass": 0.01, "velocity": 1.0, "damping": 8e5}, "damping"),  # past the cap: -1.3e9 K (and too light: below)
    ({"mass": 0.05, "velocity": 1.0, "damping": 8e5}, "damping"),  # the same damper on the lightest object allowed
    ({"mass": 5.0, "velocity": 5.0, "damping": 1e6}, "damping"),  # 4 % of the impact energy lost
    ({"mass": 0.05, "velocity": 1.0, "stiffness": 1e9}, "stiffness"),  # 49 % lost (0.01 kg in the issue)
]


def _env(**kw):
    return gym.make(impact_gym.ENV_ID, **kw)


@pytest.mark.parametrize("scenario, field", ISSUE_CRASHES + ISSUE_STIFF)
def test_issue_values_are_refused_naming_the_field(scenario, field) -> None:
    pattern = rf"scenario\.{field} must be in \["
    with pytest.raises(ValueError, match=pattern):
        _env().reset(options={"scenario": scenario})
    with pytest.raises(ValueError, match=pattern):
        _env(scenario=scenario)
    venv = gym.make_vec(impact_gym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    before = venv.unwrapped.simulator.state.copy()
    with pytest.raises(ValueError, match=pattern):
        venv.reset(options={"scenarios": ["single-nominal", scenario]})
    assert venv.unwrapped.simulator.state.tobytes() == before.tobytes()  # refused before any sub-env changed


def test_every_error_is_one_line() -> None:
    for scenario, _ in ISSUE_CRASHES + ISSUE_STIFF:
        with pytest.raises(ValueError) as err:
            _env(scenario=scenario)
        assert "\n" not in str(err.value)


# ------------------------------------------------------------------------------------------ bounds, both sides
def _bounds():
    """(scenario just inside, the same just outside, field): every bound of the envelope."""
    base = {"mass": 5.0, "velocity": 5.0}
    light = {"mass": MASS_MIN_KG, "velocity": 5.0}
    out = []
    for name, limits in OUTSIDE.items():
        for sc in (base,) if name == "mass" else (base, light):  # light: the velocity's bound is the energy floor
            lo, hi = limits(sc)
            if name in ("mass", "velocity"):
                out.append(({**sc, name: lo * (1 + 1e-9)}, {**sc, name: lo * (1 - 1e-6)}, name))
            if name == "external_force":
                out.append(({**sc, name: lo * (1 - 1e-9)}, {**sc, name: lo * (1 + 1e-6)}, name))
            out.append(({**sc, name: hi * (1 - 1e-9)}, {**sc, name: hi * (1 + 1e-6)}, name))
    double = {**base, "mass": 4.0, "velocity": 4.5, "second_mass": 2.0, "second_velocity": 5.0, "second_time": 4e-3}
    mu = 4.0 * 2.0 / 6.0
    soft = {**double, "contact_stiffness": 1e3, "contact_damping": 1.0}  # inside for a 10 g object II too
    for name, lo, hi in (("second_mass", E.MASS_RANGE_KG[0], E.MASS_RATIO_LIMIT * 4.0),  # 400 kg for 4 kg
                         ("second_velocity", *E.VELOCITY_RANGE_M_S)):
        out.append(({**soft, name: lo * (1 + 1e-9)}, {**soft, name: lo * (1 - 1e-6)}, name))
        out.append(({**soft, name: hi * (1 - 1e-9)}, {**soft, name: hi * (1 + 1e-6)}, name))
    k_max, c_max = E.DISTURBANCE_RATE_1_S**2 * mu, E.CONTACT_DAMPING_RATE_1_S * mu
    for name, hi, extra in (("contact_stiffness", k_max, {}), ("contact_damping", c_max, {}),
                            ("contact_stiffness", k_max, {"contact_bonded": True})):
        out.append(({**double, **extra, name: hi * (1 - 1e-9)}, {**double, **extra, name: hi * (1 + 1e-6)}, name))
    return out


BOUNDS = _bounds()


@pytest.mark.parametrize("inside, outside, field", BOUNDS, ids=[f"{b[2]}-{i}" for i, b in enumerate(BOUNDS)])
def test_just_inside_integrates_just_outside_is_refused(inside, outside, field) -> None:
    with pytest.raises(ValueError, match=rf"scenario\.{field} must be in \[") as err:
        _env().reset(options={"scenario": outside})
    assert "\n" not in str(err.value)
    for signal in ("closed", "open", "random"):
        ep = run_checked(inside, signal, 1e-4, 0.05, seed=3)
        assert ep.worst_tolerance <= 1.0 and ep.worst_in_play <= 1e-4, (field, signal, ep)  # issue 15's goal


def test_hunt_crossley_contact_rate_is_bounded_by_the_cap() -> None:
    sc = {"mass": 4.0, "velocity": 4.5, "second_mass": 2.0, "second_velocity": 5.0, "second_time": 4e-3,
          "contact_law": "hunt-crossley", "contact_exponent": 1.5, "contact_stiffness": 1e8}
    mu = 4.0 / 3.0
    depth = (2.5 * 0.5 * mu * 19.0**2 / 1e8) ** (1.0 / 2.5)  # the deepest overlap at the bound's closing speed
    c_max = E.CAP_RATE_1_S * mu / depth**1.5  # where the damping rate c delta^n / mu reaches the cap
    assert E.hunt_crossley_rate_1_s(1e8, c_max, 1.5, mu, 19.0) == pytest.approx(E.CAP_RATE_1_S)
    with pytest.raises(ValueError, match=r"scenario\.contact_stiffness and contact_damping \(Hunt-Crossley\)"):
        impact_gym.Scenario.from_dict({**sc, "contact_damping": c_max * 1.001})
    ep = run_checked({**sc, "contact_damping": c_max * 0.999}, "random", 1e-4, 0.05, seed=4)
    assert ep.worst_tolerance <= 1.0
    for name in ("double-10.4ms-contact-high", "double-10.4ms-contact-low"):  # the paper's contacts are well inside
        s = impact_gym.PRESETS[name]
        rate = E.hunt_crossley_rate_1_s(s.contact_stiffness, s.contact_damping, 1.5, mu, 19.0)
        assert rate < 0.1 * E.CAP_RATE_1_S


def test_the_paper_presets_and_the_default_randomization_are_inside() -> None:
    for sc in [*impact_gym.PRESETS.values(), *impact_gym.BOUNCING_PRESETS.values()]:
        _env().reset(options={"scenario": sc})
    E.check_randomization.cache_clear()
    E.check_randomization(impact_gym.RandomizationSpec(), ABSORBER, 0.15)  # every corner of its ranges


@pytest.mark.parametrize(
    "randomization, field",
    [({"mass_kg": (0.015, 5.0), "p_second_impact": 0.0}, "mass"), ({"damping_rel": (0.0, 500.0)}, "damping"),
     ({"velocity_m_s": (1.0, 80.0)}, "velocity"), ({"second_mass_kg": (1e-3, 1.0)}, "second_mass"),
     ({"contact_damping_n_s_m": (1500.0, 5e4)}, "contact_damping")],
)
def test_a_randomization_that_can_leave_the_envelope_is_refused(randomization, field) -> None:
    with pytest.raises(ValueError, match=rf"randomization can draw .* scenario\.{field} must be in \["):
        _env(randomization=randomization)


SLOW_LIGHT = {"mass_kg": (0.0237, 0.0237), "velocity_m_s": (0.04, 0.04), "p_elastic": 0.0, "p_viscous": 0.0,
              "p_friction": 0.0}


@pytest.mark.parametrize("randomization", [
    # Object II's energy lifts the drawn scenario over the energy floor, but only when it is drawn (p = 0.5).
    {**SLOW_LIGHT, "p_external": 0.0, "p_second_impact": 0.5, "second_mass_kg": (1.0, 1.0),
     "second_velocity_m_s": (1.0, 1.0), "second_time_s": (1e-3, 1e-3), "contact_stiffness_n_m": (3e5, 3e5),
     "contact_damping_n_s_m": (50.0, 50.0)},
    # The external force's work lifts it at both ends of its range, not at 0 in between (always present).
    {**SLOW_LIGHT, "p_second_impact": 0.0, "p_external": 1.0, "external_force_rel": (-0.5, 0.5)},
])
def test_a_randomization_that_can_draw_below_the_energy_floor_is_refused(randomization) -> None:
    """The least energy in play of a randomization is at its absent disturbances and second impact, and at an
    external force of 0 inside its range: below the floor there, the spec is refused naming the velocity (the
    same scenario given explicitly is refused too)."""
    with pytest.raises(ValueError, match=r"randomization can draw .* scenario\.velocity must be in \[0\.0488"):
        _env(randomization=randomization)
    with pytest.raises(ValueError, match=r"scenario\.velocity must be in \[0\.0488"):
        CONFIG.check_scenario({"mass": 0.0237, "velocity": 0.04})
    # At the floor's velocity the same randomization is accepted.
    _env(randomization={**randomization, "velocity_m_s": (0.0489, 0.0489)})


# ------------------------------------------------------------------------------------------------- absorber
@pytest.mark.parametrize("field", list(ABSORBER_RANGES))
def test_absorber_fields_outside_their_range_are_refused(field) -> None:
    lo, hi, _ = ABSORBER_RANGES[field]
    for bad in (lo * 0.5 if lo > 0 else -1.0, hi * 2.0):
        with pytest.raises(ValueError, match=rf"AbsorberParams\.{field} must be in \[") as err:
            impact_gym.AbsorberParams(**{field: bad})
        assert "\n" not in str(err.value)


def test_an_absorber_at_the_edges_of_its_ranges_integrates() -> None:
    """Two absorbers far from Table 2's (small and stiff, large and soft), inside the ranges: sound episodes."""
    small = {"piston_diameter_m": 0.01, "top_volume0_m3": 1e-6, "bottom_volume0_m3": 2e-6, "stroke_m": 0.02,
             "pressure0_pa": 1e7, "temperature0_k": 1000.0, "valve_area_max_m2": 1e-6, "end_margin_m": 1e-3,
             "stop_stiffness_n_m": 1e11, "stop_damping_n_s_m2": 1e10}
    large = {"piston_diameter_m": 0.5, "top_volume0_m3": 0.05, "bottom_volume0_m3": 0.2, "stroke_m": 1.0,
             "pressure0_pa": 1e4, "temperature0_k": 100.0, "gas_constant_j_kgk": 5000.0, "kappa": 5.0 / 3.0,
             "discharge_coefficient": 0.1, "valve_area_max_m2": 0.19, "stop_stiffness_n_m": 1e7}
    for absorber, scenario in ((small, {"mass": 2.0, "velocity": 3.0}), (large, {"mass": 500.0, "velocity": 2.0})):
        env = _env(absorber=absorber, scenario=scenario, max_episode_time_s=0.2)
        for action in (-1.0, 1.0):
            env.reset()
            sim = env.unwrapped.simulator
            while True:  # the guard is on: a broken balance or a negative gas would raise
                *_, terminated, truncated, info = env.step(np.array([action], dtype=np.float32))
                assert 0.0 <= abs(sim.out[0, K.O_ENERGY_RESIDUAL]) <= sim.prm[0, P_ETOL]
                if terminated or truncated:
                    break


def test_too_light_an_object_for_the_end_stop_is_refused() -> None:
    assert pytest.approx(0.0237, rel=1e-3) == MASS_MIN_KG  # Table 2's absorber with our end stop
    with pytest.raises(ValueError, match=r"scenario\.mass must be in \[0\.0236\d*, 1000\] kg for this absorber"):
        _env().reset(options={"scenario": {"mass": 0.02, "velocity": 1.0}})
    soft = dataclasses.replace(ABSORBER, stop_damping_n_s_m2=3.7e8)  # a tenth of the damping: lighter objects
    _env(absorber=soft).reset(options={"scenario": {"mass": 0.01, "velocity": 1.0}})


# --------------------------------------------------------------------------------------------------- fuzzing
@pytest.mark.parametrize("seed", range(40))
def test_fuzzed_scenarios_inside_the_envelope_are_sound(seed) -> None:
    scenario, signal, dt, max_time = case(seed)
    ep = run_checked(scenario, signal, dt, max_time, seed)
    assert ep.worst_tolerance <= 1.0 and ep.worst_in_play <= 1e-4, (scenario, signal, dt, ep)


def test_fuzzed_scenarios_outside_the_envelope_are_all_refused() -> None:
    rng = np.random.default_rng(2026)
    for _ in range(300):
        scenario, field = draw_outside(rng)
        with pytest.raises(ValueError, match=rf"scenario\.{field} must be in \["):
            CONFIG.check_scenario(scenario)


# ------------------------------------------------------------------------------------------------ the guard
def _nominal_then(column: int, value: float, mass: float | None = None, refine: bool = False):
    """An env reset on the nominal case whose kernel row is then pushed outside the envelope (as a bug in the
    boundary would), with the guard's initial energy, tolerance and accuracy target made consistent with the new
    row; ``refine=False``: no accuracy-driven refinement (target 0), the guard alone."""
    env = _env()
    env.reset(options={"scenario": "single-nominal"})
    sim = env.unwrapped.simulator
    prm = sim.prm[0]
    prm[column] = value
    if mass is not None:
        prm[P_MASS1] = mass
    prm[P_E0] = guard.energy_total(sim.state[0], prm)
    prm[P_ETOL] = guard.ENERGY_TOLERANCE * 0.5 * prm[P_MASS1] * 5.0**2 + guard.GAS_ENERGY_TOLERANCE * GAS_ENERGY0_J
    prm[P_EACC] = substeps.ENERGY_ACCURACY_TARGET * 0.5 * prm[P_MASS1] * 5.0**2 if refine else 0.0
    return env, sim


@pytest.mark.parametrize(
    "column, value, mass, reason, refined",
    [
        (P_DAMP, 8e5, 0.01, "must stay positive", "refused"),  # past the cap: the -1.3e9 K of the issue
        (P_DAMP, 1e6, None, "the energy balance is off", "accurate"),  # 4 % of the impact energy, finite
        (P_STIFF, 1e9, 0.01, "the energy balance is off", "accurate"),  # 49 %, finite
    ],
)
def test_the_guard_refuses_finite_garbage_and_rolls_back(column, value, mass, reason, refined) -> None:
    env, sim = _nominal_then(column, value, mass)
    before = sim.state.copy()
    with pytest.raises(PhysicsGuardError, match=reason) as err:
        for _ in range(50):
            env.step(np.array([1.0], dtype=np.float32))
            before = sim.state.copy()
    assert "\n" not in str(err.value)
    assert sim.state.tobytes() == before.tobytes()  # the refused step changed nothing
    assert isinstance(err.value, FloatingPointError)  # callers of the non-finite guard catch it too
    # With the refinement on: past the cap, 16x the sub-steps are still too few (refused, the cap named); below it,
    # they resolve the stiff mode and the balance holds to the target all episode (never garbage either way).
    env, sim = _nominal_then(column, value, mass, refine=True)
    if refined == "refused":
        with pytest.raises(PhysicsGuardError, match="more RK4 sub-steps than the cap"):
            for _ in range(50):
                env.step(np.array([1.0], dtype=np.float32))
        return
    worst, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        *_, terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
        worst = max(worst, abs(sim.out[0, K.O_ENERGY_RESIDUAL]))
    assert 0.0 < worst <= 1e-4 * 0.5 * sim.prm[0, P_MASS1] * 5.0**2


def test_the_guard_flags_a_state_past_the_substep_cap() -> None:
    env, sim = _nominal_then(P_DAMP, 0.0)
    y, prm = sim.state[0].copy(), sim.prm[0].copy()
    prm[P_DAMP] = 1e12  # a rate of 2e11 1/s: 2e7 sub-steps wanted in 0.1 ms
    assert substeps.substeps_needed(y, prm, 0.0, 1e-4, False)[0] > substeps.substep_cap(1e-4)
    out = np.zeros(K.N_OUT)
    K.step_one(y, prm, 0.0, 1e-4, out)
    assert int(out[K.O_GUARD]) & guard.GUARD_SUBSTEP_CAP


def test_the_guard_is_quiet_on_valid_episodes_and_off_for_rows_without_a_tolerance() -> None:
    env = _env(scenario="double-10.4ms-contact-low")
    env.reset()
    sim = env.unwrapped.simulator
    worst = 0.0
    while True:
        *_, terminated, truncated, _ = env.step(np.array([0.3], dtype=np.float32))
        assert sim.out[0, K.O_GUARD] == 0.0
        worst = max(worst, abs(sim.out[0, K.O_ENERGY_RESIDUAL]) / sim.prm[0, P_ETOL])
        if terminated or truncated:
            break
    assert 0.0 < worst < 0.01  # the balance is really computed, and far inside the tolerance
    y, prm = sim.state[0].copy(), sim.prm[0].copy()
    prm[P_ETOL] = 0.0  # e.g. a controller's prediction row with an estimated mass: no energy check
    prm[P_MASS1] *= 3.0
    out = np.zeros(K.N_OUT)
    K.step_one(y, prm, 0.0, 1e-4, out)
    assert out[K.O_GUARD] == 0.0 and math.isfinite(out[K.O_ENERGY_RESIDUAL])




def test_cli_refuses_a_bad_scenario_file_and_reports_a_guard_refusal_in_one_line(tmp_path, monkeypatch,
                                                                                 capsys) -> None:
    from baselines.cli import main
    from impact_gym.absorber_batch import AbsorberBatch

    bad = tmp_path / "bad.json"
    bad.write_text('[{"mass": 5.0, "velocity": 1e-170}]')
    assert main(["eval", "--controller", "passive", "--scenarios", str(bad), "--no-progress"]) == 2
    assert "scenario.velocity must be in [0.01, 30] m/s" in capsys.readouterr().err

    def refuse(self, area_m2):
        raise PhysicsGuardError("impact-gym kernel: physical guard refused the step of env(s) [0] (test)")

    monkeypatch.setattr(AbsorberBatch, "step", refuse)
    good = tmp_path / "good.json"
    good.write_text('[{"mass": 5.0, "velocity": 5.0}]')
    status = main(["eval", "--controller", "passive", "--scenarios", str(good), "--no-progress"])
    err = capsys.readouterr().err
    assert status == 3 and err.startswith("impact-gym: error: impact-gym kernel: physical guard refused")
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_step_the_old_count_resolved_is_integrated_as_before() -> None:
    # The envelope's new sub-step estimates alone asked for fewer sub-steps here (722 against 3200: a pulling
    # external force within a 10 ms step) and changed the result of a valid scenario; the kernel takes the larger
    # of the new count and -v1's first one, so this reproduces the kernel before the envelope (main 60bcee2:
    # reward -71.14739576141191, top pressure 29526741.23268604 Pa, measured there) to the last digits.
    env = gym.make(impact_gym.ENV_ID, control_period_s=1e-2)
    env.reset(seed=0, options={"scenario": {"mass": 5.0, "velocity": 5.0, "external_force": -20000.0}})
    _, reward, terminated, truncated, info = env.step(np.array([-1.0], np.float32))
    assert info["substeps"] == 3200
    assert reward == pytest.approx(-71.14739576141191, rel=1e-12)
    assert info["pressure_top"] == pytest.approx(29526741.23268604, rel=1e-12)


def test_a_refused_default_says_it_is_the_default() -> None:
    # A light object I with a heavy object II is refused for the default contact damping, which the user may
    # never have set: the message says that it is the default.
    with pytest.raises(ValueError, match=r"scenario\.contact_damping must be in \[0, 980\.392\] N s/m .*got 4000\.0 "
                                         r"\(4000 N s/m is the default"):
        impact_gym.Scenario.from_dict({"mass": 0.1, "velocity": 3.0, "second_mass": 5.0, "second_velocity": 3.0,
                                       "second_time": 5e-3})


# ------------------------------------------------------------------ the accuracy-driven refinement and its floor
# Issue 15's fuzz trip (seed 2268 before the refinement): a 0.68 kg object on a 5e6 N/m spring hit by 0.05 kg through
# a very stiff Hunt-Crossley contact. At the rate-based sub-step count the collision's control step left the balance
# 1.7e-4 J off (7.4e-3 of the 0.023 J in play, over the guard's 1.2e-4 J); 2x the sub-steps: 7.9e-6 J, 4x: 5.7e-7 J.
TRIP = {"mass": 0.6844441176474708, "velocity": 0.05466107245805387, "stiffness": 4998324.835830225,
        "second_mass": 0.05104635892433941, "second_velocity": 0.921994971703359,
        "second_time": 0.0021928404711910703, "contact_law": "hunt-crossley", "contact_exponent": 1.1488482265423408,
        "contact_stiffness": 10951751688.14584, "contact_damping": 190550006.78332675}


def test_the_refinement_meets_the_energy_goal_where_the_rate_rule_did_not() -> None:
    ep = run_checked(TRIP, "random", 1e-4, 0.05, seed=2268)
    assert ep.worst_in_play <= 1e-4 and ep.refined_steps >= 1, ep  # 2.5e-5 measured, 2 steps refined
    assert ep.integrated_substeps <= 2 * ep.unrefined_substeps  # the cost: the refined steps only
    # The same episode without the refinement (accuracy target 0, as the controllers' prediction rows): the guard
    # refuses the collision's step, as it did before.
    env = _env()
    env.reset(seed=2268, options={"scenario": TRIP})
    sim = env.unwrapped.simulator
    sim.prm[0, P_EACC] = 0.0
    rng = np.random.default_rng(2268)
    with pytest.raises(PhysicsGuardError, match="the energy balance is off"):
        for _ in range(30):
            env.step(np.array([valve("random", rng)], dtype=np.float32))


def test_the_refinement_goes_on_where_a_doubling_gains_little() -> None:
    # Held-out fuzz seed 7834: a Hunt-Crossley contact of exponent 1.06 (stiff, its force not smooth at the touch).
    # The collision's step gains only 1.4x from 1x to 2x the sub-steps, then 10x from 2x to 4x; a rule that stopped
    # unless a doubling halved the step's error left the episode at 8.2e-5 of the energy in play, 19 steps refined.
    sc = {"mass": 3.179471682075302, "velocity": 0.013081406825235623, "stiffness": 6899965.300044535,
          "damping": 35.2458720910192, "second_mass": 3.651951074328347, "second_velocity": 1.0342934109040813,
          "second_time": 0.000457102189077993, "contact_law": "hunt-crossley", "contact_exponent": 1.0642006528883245,
          "contact_stiffness": 15535754097.311544, "contact_damping": 4528521562.46448}
    ep = run_checked(sc, "open", 1e-4, 0.05, seed=7834)
    assert ep.worst_in_play <= substeps.ENERGY_ACCURACY_TARGET and ep.refined_steps <= 5, ep  # 3.4e-5, 3 steps


def test_a_step_within_the_target_is_not_redone_and_one_beyond_it_is() -> None:
    env = _env(scenario="double-10.4ms-contact-low")
    env.reset()
    sim = env.unwrapped.simulator
    for _ in range(106):  # object II arrived at 10.4 ms: the contact's step has an energy error of 3.6e-9 J
        env.step(np.array([0.3], dtype=np.float32))
    y, prm = sim.state[0].copy(), sim.prm[0].copy()
    results = {}
    for name, target in (("env", prm[P_EACC]), ("none", 0.0), ("tight", 1e-30)):
        row, state, out = prm.copy(), y.copy(), np.zeros(K.N_OUT)
        row[P_EACC] = target
        K.step_one(state, row, 7e-6, 1e-4, out)
        results[name] = (state, out)
    n0 = K.unrefined_substeps(y, prm, 7e-6, 1e-4)
    assert prm[P_EACC] > 0.0 and results["env"][1][K.O_N_SUBSTEPS] == n0  # within the target: the step as before
    assert results["env"][0].tobytes() == results["none"][0].tobytes()
    assert results["env"][1].tobytes() == results["none"][1].tobytes()
    # The rule's boundary: a target just above the unrefined step's residual leaves it alone, just below redoes it.
    residual = abs(results["none"][1][K.O_ENERGY_RESIDUAL])
    r_start = guard.energy_total(y, prm)
    own0 = abs(guard.energy_total(results["none"][0], prm) - r_start)  # the unrefined step's own energy error
    for factor, refined in ((1.0 + 1e-9, False), (1.0 - 1e-9, True)):
        row, state, out = prm.copy(), y.copy(), np.zeros(K.N_OUT)
        row[P_EACC] = residual * factor
        K.step_one(state, row, 7e-6, 1e-4, out)
        assert (out[K.O_N_SUBSTEPS] > n0) == refined
        assert (abs(guard.energy_total(state, prm) - r_start) < 0.5 * own0) == refined
    # An unreachable target: redone at 2, 4, 8, 16 x while each doubling lowers the step's own error, never more.
    tight_state, tight_out = results["tight"]
    assert tight_out[K.O_N_SUBSTEPS] in [n0 * 2**j for j in range(2, substeps.REFINE_DOUBLINGS + 1)]
    own = abs(guard.energy_total(tight_state, prm) - r_start)
    assert own < 0.01 * own0  # RK4's h^4: 3.6e-9 J at 5 sub-steps, 1.7e-13 J at 80 (measured)


def test_a_doubling_that_gains_nothing_keeps_the_integration_before_it() -> None:
    """Just above the energy floor with friction at its bound (1e5 sub-steps in a 10 ms step), round-off
    dominates: 2x the sub-steps ends 2.9x further off (-1.0e-9 J against 3.5e-10 J at 1x). With a target below
    the 1x residual the step is redone once, gains nothing, and returns the 1x integration to the bit."""
    m = E.lightest_mass_kg(ABSORBER)
    v = math.sqrt(2.0 * E.least_energy_in_play_j(ABSORBER) / m) * (1 + 1e-9)
    friction = E.CAP_RATE_1_S * E.FRICTION_VELOCITY_M_S * m
    env = gym.make(impact_gym.ENV_ID, control_period_s=1e-2, max_episode_time_s=0.05)
    env.reset(seed=1, options={"scenario": {"mass": m, "velocity": v, "friction": friction}})
    sim = env.unwrapped.simulator
    y, prm = sim.state[0].copy(), sim.prm[0].copy()
    ends = {}
    for name, target in (("none", 0.0), ("below", 1e-10)):
        row, state, out = prm.copy(), y.copy(), np.zeros(K.N_OUT)
        row[P_EACC] = target
        K.step_one(state, row, 0.0, 1e-2, out)
        ends[name] = (state, out)
    assert abs(guard.energy_total(ends["none"][0], prm) - prm[P_E0]) > 1e-10  # the target is beyond reach
    assert ends["below"][0].tobytes() == ends["none"][0].tobytes()
    assert ends["below"][1].tobytes() == ends["none"][1].tobytes()


def test_the_energy_floor_is_refused_naming_the_velocity_with_the_other_energy_counted() -> None:
    least = E.least_energy_in_play_j(ABSORBER)
    assert least == pytest.approx(3e-7 * GAS_ENERGY0_J) and least == pytest.approx(2.83e-5, rel=1e-3)
    v_min = math.sqrt(2.0 * least / MASS_MIN_KG)  # 4.9 cm/s for the lightest object
    with pytest.raises(ValueError, match=rf"scenario\.velocity must be in \[{v_min:.6g}, 30\] m/s for mass") as err:
        CONFIG.check_scenario({"mass": MASS_MIN_KG, "velocity": v_min * (1 - 1e-6)})
    assert "\n" not in str(err.value) and "internal energy" in str(err.value)
    # Object II's energy and the external force's work count: the same slow object is then accepted.
    CONFIG.check_scenario({"mass": MASS_MIN_KG, "velocity": 0.01, "external_force": 1e-3})
    CONFIG.check_scenario({"mass": MASS_MIN_KG, "velocity": 0.01, "second_mass": 0.05, "second_velocity": 0.05,
                           "second_time": 1e-3, "contact_stiffness": 1e3, "contact_damping": 1.0})
    with pytest.raises(ValueError, match=r"scenario\.velocity must be in \[0\.0\d+, 30\] m/s"):
        CONFIG.check_scenario({"mass": MASS_MIN_KG, "velocity": 0.01, "second_mass": 0.05, "second_velocity": 0.02,
                               "second_time": 1e-3, "contact_stiffness": 1e3, "contact_damping": 1.0})
    # The floor is the gas's: a gas of 1/10 the pressure has 1/10 the floor.
    soft = dataclasses.replace(ABSORBER, pressure0_pa=3e4)
    assert E.least_energy_in_play_j(soft) == pytest.approx(0.1 * least)
    # Just above it, with friction at its bound (1e5 sub-steps in a 10 ms step, where the round-off grows), the
    # balance holds to the goal.
    friction = E.CAP_RATE_1_S * E.FRICTION_VELOCITY_M_S * MASS_MIN_KG
    ep = run_checked({"mass": MASS_MIN_KG, "velocity": v_min * (1 + 1e-9), "friction": friction}, "closed", 1e-2,
                     0.05, seed=1)
    assert ep.max_substeps >= 100000 and ep.worst_in_play <= 1e-4, ep
