"""Seeded draws of scenarios inside (and outside) the validated envelope, and one checked episode of each.

Shared by ``tests/test_envelope.py`` (a few dozen draws) and ``benchmarks/envelope_fuzz.py`` (the figure of
``docs/envelope.md``). Plain seeded numpy draws: every draw is reproducible from its seed alone.

Inside draws hug the bounds: each bounded value is at its bound with probability 1/4, else log-uniform over
four decades below it; masses and velocities log-uniform over their whole ranges, at an end with probability 1/10.
The episode check is independent of the kernel's guard: the energy balance of Eq. (21) from the env's ``info``
(pressures and volumes, not the kernel's temperatures) and the raw state, positivity of gas masses and
temperatures, mass conservation, and finiteness of everything the env returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import impact_gym
from impact_gym import envelope as E
from impact_gym.physics import kernel as K
from impact_gym.physics.params import S_M1, S_M2, S_T1, S_T2, S_U1, S_W_CONTACT, S_W_DIST
from impact_gym.physics.substeps import REFINE_DOUBLINGS

ABSORBER = impact_gym.AbsorberParams()
#: The lightest object I of the default absorber (``envelope.check_with_absorber``), 23.7 g.
MASS_MIN_KG = E.lightest_mass_kg(ABSORBER)
GAS_ENERGY0_J = ABSORBER.gas_energy0_j
CYLINDER_M = ABSORBER.cylinder_length_m
CONTROL_PERIODS_S = (1e-5, 1e-4, 1e-4, 1e-4, 1e-3, 1e-2)
SIGNALS = ("closed", "open", "half", "random", "bang-bang")


def _log(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(10 ** rng.uniform(math.log10(lo), math.log10(hi)))


def _up_to(rng: np.random.Generator, bound: float) -> float:
    return bound if rng.random() < 0.25 else bound * _log(rng, 1e-4, 1.0)


def _range(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.choice([lo, hi])) if rng.random() < 0.1 else _log(rng, lo, hi)


def slowest_velocity_m_s(mass_kg: float) -> float:
    """Object I's slowest velocity [m/s] for ``mass_kg`` alone (no other energy in play) with the default absorber:
    its impact energy at least ``envelope.least_energy_in_play_j``."""
    return max(E.VELOCITY_RANGE_M_S[0], math.sqrt(2.0 * E.least_energy_in_play_j(ABSORBER) / mass_kg))


def draw_inside(rng: np.random.Generator, max_time_s: float) -> dict:
    """A scenario dict inside the envelope of the default absorber, bounds included."""
    m = _range(rng, MASS_MIN_KG, E.MASS_RANGE_KG[1])
    v = _range(rng, slowest_velocity_m_s(m), E.VELOCITY_RANGE_M_S[1])
    sc: dict = {"mass": m, "velocity": v}
    if rng.random() < 0.5:
        sc["stiffness"] = _up_to(rng, E.DISTURBANCE_RATE_1_S**2 * m)
    if rng.random() < 0.5:
        sc["damping"] = _up_to(rng, E.DISTURBANCE_RATE_1_S * m)
    if rng.random() < 0.3:
        sc["friction"] = _up_to(rng, E.CAP_RATE_1_S * E.FRICTION_VELOCITY_M_S * m)
    if rng.random() < 0.3:
        sc["external_force"] = float(rng.choice([-1.0, 1.0])) * _up_to(rng, E.EXTERNAL_ACCELERATION_LIMIT_M_S2 * m)
    if rng.random() < 0.4:
        m2 = _range(rng, E.MASS_RANGE_KG[0], min(E.MASS_RANGE_KG[1], E.MASS_RATIO_LIMIT * m))
        v2 = _range(rng, *E.VELOCITY_RANGE_M_S)
        mu = m * m2 / (m + m2)
        sc.update(second_mass=m2, second_velocity=v2, second_time=_log(rng, 1e-4, 0.9 * max_time_s))
        if rng.random() < 0.7:
            sc["contact_stiffness"] = _up_to(rng, E.DISTURBANCE_RATE_1_S**2 * mu)
            sc["contact_damping"] = _up_to(rng, E.CONTACT_DAMPING_RATE_1_S * mu) if rng.random() < 0.8 else 0.0
            sc["contact_bonded"] = bool(rng.random() < 0.2)
        else:
            n, k = float(rng.uniform(1.0, 3.0)), _log(rng, 1e4, 1e11)
            c = _log(rng, 1e-2, 20.0) * k  # alpha = c / k [s/m]
            rate = E.hunt_crossley_rate_1_s(k, c, n, mu, 2.0 * (v + v2))
            # Both rates grow as (k, c) * s grow as s^(1 / (n + 1)): this scale puts a faster contact on the bound.
            scale = min(1.0, E.CAP_RATE_1_S / rate) ** (n + 1.0) * (1.0 - 1e-9)
            sc.update(contact_law="hunt-crossley", contact_exponent=n, contact_stiffness=k * scale,
                      contact_damping=c * scale)
    return sc


#: Fields of a single impact with their bound as a function of the other fields, and the factor that leaves it.
OUTSIDE = {
    "mass": lambda sc: (MASS_MIN_KG, E.MASS_RANGE_KG[1]),
    "velocity": lambda sc: (slowest_velocity_m_s(sc["mass"]), E.VELOCITY_RANGE_M_S[1]),
    "stiffness": lambda sc: (0.0, E.DISTURBANCE_RATE_1_S**2 * sc["mass"]),
    "damping": lambda sc: (0.0, E.DISTURBANCE_RATE_1_S * sc["mass"]),
    "friction": lambda sc: (0.0, E.CAP_RATE_1_S * E.FRICTION_VELOCITY_M_S * sc["mass"]),
    "external_force": lambda sc: (-E.EXTERNAL_ACCELERATION_LIMIT_M_S2 * sc["mass"],
                                  E.EXTERNAL_ACCELERATION_LIMIT_M_S2 * sc["mass"]),
}


def draw_outside(rng: np.random.Generator) -> tuple[dict, str]:
    """A scenario with one field outside its range (far or just), and that field's name."""
    m = _range(rng, MASS_MIN_KG, 1e3)
    sc = {"mass": m, "velocity": _range(rng, slowest_velocity_m_s(m), E.VELOCITY_RANGE_M_S[1])}
    name = str(rng.choice(list(OUTSIDE)))
    lo, hi = OUTSIDE[name](sc)
    factor = 1.0 + 1e-6 if rng.random() < 0.3 else _log(rng, 2.0, 1e30)
    if name in ("mass", "velocity") and rng.random() < 0.5:
        sc[name] = lo / factor
    elif name == "external_force" and rng.random() < 0.5:
        sc[name] = lo * factor
    else:
        sc[name] = hi * factor
    return sc, name


@dataclass
class Episode:
    """What one checked episode found."""

    steps: int
    worst_in_play: float  # largest |energy residual| / (E_imp + |F_ext| L)
    worst_gas: float  # largest |energy residual| / the gas's initial internal energy
    worst_tolerance: float  # largest |energy residual| / the guard's tolerance
    max_substeps: int
    refined_steps: int = 0  # control steps the kernel integrated again with more sub-steps (accuracy-driven)
    unrefined_substeps: int = 0  # sub-steps the episode's steps started with
    integrated_substeps: int = 0  # sub-steps integrated, a refined step's discarded integrations included


def valve(signal: str, rng: np.random.Generator) -> float:
    fixed = {"closed": -1.0, "open": 1.0, "half": 0.0}
    if signal in fixed:
        return fixed[signal]
    return float(rng.uniform(-1.0, 1.0)) if signal == "random" else (1.0 if rng.random() < 0.5 else -1.0)


def run_checked(scenario: dict, signal: str, control_period_s: float, max_time_s: float, seed: int) -> Episode:
    """One episode, asserting finiteness, positivity and mass conservation at every step; the energy residual
    from ``info`` and the state. The kernel's guard stays on: a refused step raises (``PhysicsGuardError``)."""
    from impact_gym.guard_errors import energy_tolerance_j

    env = gym.make(impact_gym.ENV_ID, control_period_s=control_period_s, max_episode_time_s=max_time_s)
    _, info = env.reset(seed=seed, options={"scenario": scenario})
    sim, sc = env.unwrapped.simulator, env.unwrapped.scenario
    e0 = info["kinetic_energy"] + GAS_ENERGY0_J
    in_play = sc.impact_energy_j + abs(sc.external_force) * CYLINDER_M
    tol = energy_tolerance_j(ABSORBER, sc)
    m_gas0 = sum(ABSORBER.initial_gas_mass_kg)
    rng = np.random.default_rng(seed)
    area = ABSORBER.piston_area_m2
    worst = 0.0
    steps = max_sub = refined = total_unrefined = integrated = 0
    while True:
        before = sim.state[0].copy()
        obs, reward, terminated, truncated, info = env.step(np.array([valve(signal, rng)], dtype=np.float32))
        steps += 1
        unrefined = K.unrefined_substeps(before, sim.prm[0], sim.area[0], control_period_s)
        assert info["substeps"] in [unrefined * 2**j for j in range(REFINE_DOUBLINGS + 1)], (info, unrefined)
        refined += info["substeps"] > unrefined
        total_unrefined += unrefined
        integrated += 2 * info["substeps"] - unrefined  # n + 2n + ... + 2^j n
        assert np.isfinite(obs).all() and math.isfinite(reward)
        y = sim.state[0]
        assert np.isfinite(y).all()
        assert min(y[S_M1], y[S_M2]) > 0.0 and min(y[S_T1], y[S_T2]) > 0.0, y
        assert abs(y[S_M1] + y[S_M2] - m_gas0) <= 1e-9 * m_gas0  # round-off over up to 1e6 sub-steps
        u = y[S_U1]
        vol1, vol2 = ABSORBER.top_volume0_m3 + area * u, ABSORBER.bottom_volume0_m3 - area * u
        assert vol1 > 0.0 and vol2 > 0.0
        e_gas = (info["pressure_top"] * vol1 + info["pressure_bottom"] * vol2) / (ABSORBER.kappa - 1.0)
        worst = max(worst, abs(e0 - (info["kinetic_energy"] + e_gas + y[S_W_DIST] + y[S_W_CONTACT])))
        max_sub = max(max_sub, info["substeps"])
        if terminated or truncated:
            break
    return Episode(steps, worst / in_play, worst / GAS_ENERGY0_J, worst / tol, max_sub, refined, total_unrefined,
                   integrated)


def case(seed: int) -> tuple[dict, str, float, float]:
    """The inside draw of ``seed``: (scenario, valve signal, control period [s], episode time limit [s])."""
    rng = np.random.default_rng(seed)
    dt = float(rng.choice(CONTROL_PERIODS_S))
    max_time = max(0.05, dt)
    return draw_inside(rng, max_time), str(rng.choice(SIGNALS)), dt, max_time
