"""An independent reference model of the absorber: pure Python/numpy right-hand side, scipy ``solve_ivp``.

Written from the paper (Graczykowski and Faraj, Sensors 2023, Eqs. (4)-(7), (13)-(14), (17)-(18), (52)) and
the documented conventions of ``impact_gym`` (module docstrings of ``physics/kernel.py`` and ``physics/flow.py``),
never by calling the compiled kernel. The formulation is deliberately different from the kernel's where the
mathematics allows it, so a shared slip is unlikely:

- the energy balance is written for the internal energy ``U_j = m_j c_v T_j`` of each chamber
  (``dU_j/dt = h_in q_in - c_p T_j q_out - p_j dV_j/dt``, adiabatic) and turned into ``dT_j/dt`` afterwards,
  instead of the kernel's temperature form (paper Eqs. 17-18);
- the end stop's Hunt-Crossley force is written as ``k_s delta^1.5 (1 + alpha d(delta)/dt)`` with
  ``alpha = c_s / k_s`` (the kernel: ``delta^1.5 (k_s + c_s d(delta)/dt)``), its work added to ``W_dist`` as the
  kernel keeps it;
- the flow function uses ``sqrt(kappa) (2/(kappa+1))^((kappa+1)/(2(kappa-1)))`` (choked) and
  ``sqrt(2 kappa/(kappa-1)) r^(1/kappa) sqrt(1 - r^((kappa-1)/kappa))`` (unchoked), algebraically equal to the
  Saint-Venant-Wantzel forms of ``facts.md``; above ``r_lam`` the same documented laminar linear segment.

State vector ``y`` (same order as the kernel's first ``N_ODE`` columns so the tests can compare rows):
``u1, v1, u2, v2, m1, m2, T1, T2, W_dist, W_contact``.

``simulate`` integrates a whole episode with a valve area held piecewise constant per control step (the
env's zero-order hold), segment by segment, with tight tolerances, and reports the quantities the env
reports (state at every control-step end, peak total force ``F_abs = F_p + F_dist + F_stop``, the crushed stop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from impact_gym.physics.params import AbsorberParams
from impact_gym.scenario import Scenario

FRICTION_VELOCITY_M_S = 1e-3  # documented Coulomb-friction smoothing velocity (kernel docstring)
STOP_EXPONENT = 1.5  # the end stop's Hunt-Crossley exponent (params.py docstring)
CRUSH_FRACTION = 0.8  # the stop is crushed at 80 % of its gas gap (kernel docstring)
IU1, IV1, IU2, IV2, IM1, IM2, IT1, IT2, IWD, IWC = range(10)
N_Y = 10
# Absolute tolerances per component (scales: 0.1 m, 5 m/s, 1e-5..1e-4 kg, 300 K, 100 J).
ATOL = np.array([1e-13, 1e-11, 1e-13, 1e-11, 1e-18, 1e-17, 1e-10, 1e-10, 1e-11, 1e-11])


@dataclass(frozen=True)
class Model:
    """Absorber and scenario constants in SI units."""

    area: float
    v1_0: float
    v2_0: float
    stroke: float
    end_margin: float
    kappa: float
    gas_r: float
    cd: float
    r_lam: float
    p0: float
    t0: float
    mass1: float
    stiffness: float
    damping: float
    friction: float
    f_ext: float
    mass2: float  # 0 for a single impact
    velocity1: float
    velocity2: float
    t_contact: float  # inf for a single impact
    k_contact: float
    c_contact: float
    bonded: bool
    contact_exponent: float  # 0: the linear spring-damper; n > 0: Hunt-Crossley
    stop_k: float  # end stop stiffness [N/m^1.5]
    stop_alpha: float  # its damping per stiffness c_s / k_s [s/m]

    @classmethod
    def build(cls, absorber: AbsorberParams, scenario: Scenario) -> Model:
        second = scenario.second_mass is not None
        return cls(
            area=math.pi * absorber.piston_diameter_m**2 / 4.0,
            v1_0=absorber.top_volume0_m3,
            v2_0=absorber.bottom_volume0_m3,
            stroke=absorber.stroke_m,
            end_margin=absorber.end_margin_m,
            kappa=absorber.kappa,
            gas_r=absorber.gas_constant_j_kgk,
            cd=absorber.discharge_coefficient,
            r_lam=absorber.laminar_pressure_ratio,
            p0=absorber.pressure0_pa,
            t0=absorber.temperature0_k,
            mass1=scenario.mass,
            stiffness=scenario.stiffness,
            damping=scenario.damping,
            friction=scenario.friction,
            f_ext=scenario.external_force,
            mass2=scenario.second_mass if second else 0.0,
            velocity1=scenario.velocity,
            velocity2=scenario.second_velocity if second else 0.0,
            t_contact=scenario.second_time if second else math.inf,
            k_contact=scenario.contact_stiffness,
            c_contact=scenario.contact_damping,
            bonded=scenario.contact_bonded,
            contact_exponent=scenario.contact_exponent if scenario.contact_law == "hunt-crossley" else 0.0,
            stop_k=absorber.stop_stiffness_n_m,
            stop_alpha=absorber.stop_damping_n_s_m2 / absorber.stop_stiffness_n_m,
        )

    @property
    def cv(self) -> float:
        return self.gas_r / (self.kappa - 1.0)

    @property
    def cp(self) -> float:
        return self.kappa * self.gas_r / (self.kappa - 1.0)

    @property
    def stop_face(self) -> float:
        """The end stop's face, ``d - end_margin`` [m]."""
        return self.stroke - self.end_margin

    @property
    def crush_position(self) -> float:
        return self.stop_face + CRUSH_FRACTION * self.end_margin

    def initial_state(self) -> np.ndarray:
        """First contact: u = 0, object I at its velocity, both chambers at p0, T0 (Table 2; m = p V / (R T))."""
        y = np.zeros(N_Y)
        y[IV1] = self.velocity1
        y[IV2] = self.velocity2
        y[IM1] = self.p0 * self.v1_0 / (self.gas_r * self.t0)
        y[IM2] = self.p0 * self.v2_0 / (self.gas_r * self.t0)
        y[IT1] = y[IT2] = self.t0
        return y


# ---------------------------------------------------------------------------------------------- flow law
def critical_ratio(kappa: float) -> float:
    """r_c = (2 / (kappa + 1))^(kappa / (kappa - 1)), 0.528 for air."""
    return (2.0 / (kappa + 1.0)) ** (kappa / (kappa - 1.0))


def psi_isentropic(r: float, kappa: float) -> float:
    """Un-regularised dimensionless flow: Q = Cd A p_up psi / sqrt(R T_up)."""
    r = min(max(r, 0.0), 1.0)
    if r <= critical_ratio(kappa):
        return math.sqrt(kappa) * (2.0 / (kappa + 1.0)) ** ((kappa + 1.0) / (2.0 * (kappa - 1.0)))
    return math.sqrt(2.0 * kappa / (kappa - 1.0)) * r ** (1.0 / kappa) * math.sqrt(1.0 - r ** ((kappa - 1.0) / kappa))


def psi(r: float, kappa: float, r_lam: float) -> float:
    """Regularised flow function: linear in (1 - r) above r_lam, continuous there (flow.py docstring)."""
    r = min(max(r, 0.0), 1.0)
    if r < r_lam:
        return psi_isentropic(r, kappa)
    return psi_isentropic(r_lam, kappa) * (1.0 - r) / (1.0 - r_lam)


def mass_flow(m: Model, area_m2: float, p1: float, t1: float, p2: float, t2: float) -> float:
    """Mass flow bottom (2) -> top (1) [kg/s], negative when the top chamber is upstream."""
    if p2 >= p1:
        return m.cd * area_m2 * p2 * psi(p1 / p2, m.kappa, m.r_lam) / math.sqrt(m.gas_r * t2)
    return -m.cd * area_m2 * p1 * psi(p2 / p1, m.kappa, m.r_lam) / math.sqrt(m.gas_r * t1)


# ---------------------------------------------------------------------------------------------- model
def gas(m: Model, y) -> tuple[float, float, float, float]:
    """(V1, V2, p1, p2): Eq. (52) volumes and the ideal-gas law (Eq. 1)."""
    vol1 = m.v1_0 + m.area * y[IU1]
    vol2 = m.v2_0 - m.area * y[IU1]
    return vol1, vol2, y[IM1] * m.gas_r * y[IT1] / vol1, y[IM2] * m.gas_r * y[IT2] / vol2


def disturbance(m: Model, u: float, v: float) -> float:
    return m.stiffness * u + m.damping * v + m.friction * math.tanh(v / FRICTION_VELOCITY_M_S)


def contact(m: Model, y, active: bool) -> float:
    if not active:
        return 0.0
    overlap = y[IU2] - y[IU1]
    if m.contact_exponent > 0.0:  # Hunt-Crossley, written k delta^n (1 + alpha d(delta)/dt), alpha = c / k
        if overlap <= 0.0:
            return 0.0
        alpha = m.c_contact / m.k_contact
        return max(0.0, m.k_contact * overlap**m.contact_exponent * (1.0 + alpha * (y[IV2] - y[IV1])))
    if m.bonded:  # joined once touched: the spring-damper acts in tension too
        return m.k_contact * overlap + m.c_contact * (y[IV2] - y[IV1])
    if overlap < 0.0:  # at zero overlap (the arrival) the right limit: c_c times the closing speed, if closing
        return 0.0
    return max(0.0, m.k_contact * overlap + m.c_contact * (y[IV2] - y[IV1]))


def end_stop(m: Model, u: float, v: float) -> float:
    """End-stop force [N]: k_s delta^1.5 (1 + alpha d(delta)/dt) for delta = u - d_s > 0, clipped at 0 (no pull)."""
    delta = u - m.stop_face
    if delta <= 0.0:
        return 0.0
    return max(0.0, m.stop_k * delta * math.sqrt(delta) * (1.0 + m.stop_alpha * v))


def force_abs(m: Model, y) -> float:
    """Total absorber force F_abs = F_p + F_dist + F_stop (Eq. 28 with the end stop) [N]."""
    _, _, p1, p2 = gas(m, y)
    return m.area * (p2 - p1) + disturbance(m, y[IU1], y[IV1]) + end_stop(m, y[IU1], y[IV1])


def gas_energy(m: Model, y) -> float:
    """E_gas = (p1 V1 + p2 V2) / (kappa - 1) (Eq. 21a) [J]."""
    vol1, vol2, p1, p2 = gas(m, y)
    return (p1 * vol1 + p2 * vol2) / (m.kappa - 1.0)


def kinetic_energy(m: Model, y) -> float:
    return 0.5 * m.mass1 * y[IV1] ** 2 + 0.5 * m.mass2 * y[IV2] ** 2


def rhs(m: Model, y, area_m2: float, active: bool) -> np.ndarray:
    """dy/dt of the full model: Eqs. (4)-(7), (13)-(14), chamber energy balances (adiabatic, both directions)."""
    u1, v1 = y[IU1], y[IV1]
    vol1, vol2, p1, p2 = gas(m, y)
    t1, t2 = y[IT1], y[IT2]
    q = mass_flow(m, area_m2, p1, t1, p2, t2)  # into chamber 1
    f_p = m.area * (p2 - p1)
    f_dist = disturbance(m, u1, v1)
    f_stop = end_stop(m, u1, v1)
    f_c = contact(m, y, active)
    dvol1, dvol2 = m.area * v1, -m.area * v1
    cv, cp = m.cv, m.cp
    # Internal energy balances U_j = m_j cv T_j: gas leaving carries its own enthalpy, gas entering the upstream one.
    if q >= 0.0:  # bottom upstream: top receives cp T2, bottom loses cp T2
        du1 = q * cp * t2 - p1 * dvol1
        du2 = -q * cp * t2 - p2 * dvol2
    else:  # top upstream
        du1 = q * cp * t1 - p1 * dvol1
        du2 = -q * cp * t1 - p2 * dvol2
    dm1, dm2 = q, -q
    d = np.empty(N_Y)
    d[IU1] = v1
    d[IV1] = (m.f_ext - f_dist - f_stop - f_p + f_c) / m.mass1
    if active:
        d[IU2] = y[IV2]
        d[IV2] = -f_c / m.mass2
    else:  # object II not arrived yet: its displacement slot follows object I (reset at arrival)
        d[IU2] = v1
        d[IV2] = 0.0
    d[IM1] = dm1
    d[IM2] = dm2
    # d(m cv T)/dt = dU  =>  dT/dt = (dU - cv T dm) / (m cv)
    d[IT1] = (du1 - cv * t1 * dm1) / (cv * y[IM1])
    d[IT2] = (du2 - cv * t2 * dm2) / (cv * y[IM2])
    d[IWD] = (f_dist + f_stop - m.f_ext) * v1  # the stop's work with the disturbance's, as the kernel keeps it
    d[IWC] = f_c * (y[IV2] - v1)
    return d


# ---------------------------------------------------------------------------------------------- integration
@dataclass
class Trajectory:
    """Reference episode: states at the control-step ends, peak force, stroke-end arrival."""

    t: np.ndarray  # (n,) control-step end times reached [s]
    y: np.ndarray  # (n, N_Y) states there
    force: np.ndarray  # (n,) F_abs there [N]
    p1: np.ndarray
    p2: np.ndarray
    peak_force: float  # max F_abs over [0, t_end] (dense output on a fine grid) [N]
    reached_end_time: float | None  # time at which the end stop is crushed, if it is [s]
    t_fine: np.ndarray  # fine grid [s]
    force_fine: np.ndarray  # F_abs on it [N]


def simulate(
    absorber: AbsorberParams,
    scenario: Scenario,
    areas_m2: np.ndarray,
    dt: float,
    *,
    method: str = "DOP853",
    rtol: float = 1e-9,
    samples_per_step: int = 8,
) -> Trajectory:
    """Integrate ``len(areas_m2)`` control steps of ``dt`` with area ``areas_m2[k]`` held over step ``k``.

    Consecutive steps of equal area form one ``solve_ivp`` segment; the arrival of object II at ``t_c`` is a
    segment boundary (it then touches object I: ``u2 = u1``, with its own velocity). Integration stops where the
    end stop is crushed (terminal event). The peak force is the largest value on a fine grid of the dense output,
    refined by a bounded maximisation around it (the end stop's spike lasts a few control steps).
    """
    from scipy.optimize import minimize_scalar

    m = Model.build(absorber, scenario)
    areas = np.asarray(areas_m2, dtype=np.float64)
    n = len(areas)
    y = m.initial_state()
    active = False
    # Segment boundaries: area changes and the arrival of object II.
    edges = [0] + [k for k in range(1, n) if areas[k] != areas[k - 1]] + [n]
    breaks: list[tuple[float, float, float]] = []  # (t_start, t_end, area)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        t_a, t_b = a * dt, b * dt
        if t_a < m.t_contact < t_b:
            breaks += [(t_a, m.t_contact, areas[a]), (m.t_contact, t_b, areas[a])]
        else:
            breaks.append((t_a, t_b, areas[a]))
    t_steps = np.arange(1, n + 1) * dt

    def end_event(t, yy, *args):
        return yy[IU1] - m.crush_position

    end_event.terminal = True
    end_event.direction = 1.0

    ts: list[float] = []
    ys: list[np.ndarray] = []
    t_fine: list[np.ndarray] = [np.array([0.0])]
    f_fine: list[np.ndarray] = [np.array([force_abs(m, y)])]
    reached = None
    best = (force_abs(m, y), None, 0.0, 0.0)  # (force, dense solution, bracket) of the largest sample
    for t_a, t_b, area in breaks:
        if not active and t_a >= m.t_contact:
            active = True
            y = y.copy()
            y[IU2] = y[IU1]
        sol = solve_ivp(
            lambda t, yy, area=area, active=active: rhs(m, yy, area, active),
            (t_a, t_b),
            y,
            method=method,
            rtol=rtol,
            atol=ATOL,
            dense_output=True,
            events=end_event,
        )
        if sol.status < 0:
            raise RuntimeError(f"reference integration failed: {sol.message}")
        t_stop = sol.t[-1]
        sel = t_steps[(t_steps > t_a + 1e-15) & (t_steps <= t_stop + 1e-15)]
        for tk in sel:
            ts.append(tk)
            ys.append(sol.sol(min(tk, t_stop)))
        n_fine = max(2, int(round((t_stop - t_a) / dt * samples_per_step)) + 1)
        grid = np.linspace(t_a, t_stop, n_fine)
        yy = sol.sol(grid)
        t_fine.append(grid)
        f_fine.append(np.array([force_abs(m, yy[:, j]) for j in range(n_fine)]))
        j = int(np.argmax(f_fine[-1]))
        if f_fine[-1][j] > best[0]:
            best = (f_fine[-1][j], sol.sol, grid[max(j - 1, 0)], grid[min(j + 1, n_fine - 1)])
        y = sol.y[:, -1].copy()
        if sol.status == 1:  # the end stop crushed
            reached = float(t_stop)
            break
    y_arr = np.array(ys).reshape(-1, N_Y)
    gas_rows = [gas(m, row) for row in y_arr]
    tf, ff = np.concatenate(t_fine), np.concatenate(f_fine)
    peak = float(ff.max())
    if best[1] is not None and best[3] > best[2]:
        dense = best[1]
        res = minimize_scalar(lambda t: -force_abs(m, dense(t)), bounds=(best[2], best[3]), method="bounded",
                              options={"xatol": 1e-12})
        peak = max(peak, -float(res.fun))
    return Trajectory(
        t=np.array(ts),
        y=y_arr,
        force=np.array([force_abs(m, row) for row in y_arr]),
        p1=np.array([g[2] for g in gas_rows]),
        p2=np.array([g[3] for g in gas_rows]),
        peak_force=peak,
        reached_end_time=reached,
        t_fine=tf,
        force_fine=ff,
    )


# ---------------------------------------------------------------------------------------------- closed valve
@dataclass(frozen=True)
class ClosedValveStop:
    displacement_m: float
    time_s: float
    peak_force_n: float
    p2_pa: float
    t2_k: float


def closed_valve_stop(absorber: AbsorberParams, mass: float, velocity: float) -> ClosedValveStop:
    """Analytic stop of a closed absorber (no disturbance): adiabatic chambers, Eq. (20), energy balance Eq. (21).

    ``p_j = p0 (V_j0 / V_j)^kappa``; the stop ``u_s`` solves ``E_gas(u_s) - E_gas(0) = M v0^2 / 2``; the time is
    ``int_0^u_s du / v(u)`` with ``v(u) = sqrt(v0^2 - 2 (E_gas(u) - E_gas(0)) / M)`` (substitution ``u = u_s - w^2``
    removes the inverse-square-root singularity at the stop).
    """
    from scipy.integrate import quad
    from scipy.optimize import brentq

    a = math.pi * absorber.piston_diameter_m**2 / 4.0
    k, p0 = absorber.kappa, absorber.pressure0_pa
    v10, v20 = absorber.top_volume0_m3, absorber.bottom_volume0_m3

    def pressures(u):
        return p0 * (v10 / (v10 + a * u)) ** k, p0 * (v20 / (v20 - a * u)) ** k

    def e_gas(u):
        p1, p2 = pressures(u)
        return (p1 * (v10 + a * u) + p2 * (v20 - a * u)) / (k - 1.0)

    e0 = e_gas(0.0)
    ke = 0.5 * mass * velocity**2
    u_max = v20 / a * (1.0 - 1e-12)
    u_s = brentq(lambda u: e_gas(u) - e0 - ke, 0.0, u_max, xtol=1e-15, rtol=1e-15)

    def inv_v(w):
        u = u_s - w * w
        v2 = velocity**2 - 2.0 * (e_gas(u) - e0) / mass
        return 2.0 * w / math.sqrt(max(v2, 1e-300)) if w > 0 else 2.0 / math.sqrt(-2.0 * _de(u_s) / mass)

    def _de(u):  # d(v^2 M / 2)/du at the stop = -F_p(u)
        p1, p2 = pressures(u)
        return -a * (p2 - p1)

    t_s, _ = quad(inv_v, 0.0, math.sqrt(u_s), epsabs=1e-14, epsrel=1e-12, limit=200)
    p1, p2 = pressures(u_s)
    t2 = absorber.temperature0_k * (v20 / (v20 - a * u_s)) ** (k - 1.0)
    return ClosedValveStop(u_s, t_s, a * (p2 - p1), p2, t2)
