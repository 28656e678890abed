"""Absorber parameters as plain data (SI units), with the paper's defaults.

"Paper" is Graczykowski and Faraj, Sensors 2023, 23, 9471 (``shared/paper``). Every default taken from it
names its table; the ones the paper does not give (valve size, discharge coefficient, flow regularisation,
integration bounds) are ours and say why.

| field                      | default    | unit   | source                                                |
|----------------------------|------------|--------|-------------------------------------------------------|
| piston_diameter_m          | 0.040      | m      | Table 2 (40 mm), rodless: both chamber areas equal   |
| top_volume0_m3             | 7.54e-6    | m^3    | Table 2 (7.54 cm^3 = 6 mm of cylinder)                |
| bottom_volume0_m3          | 118.12e-6  | m^3    | Table 2 (118.12 cm^3 = the 94 mm stroke)              |
| stroke_m                   | 0.094      | m      | Table 2                                               |
| pressure0_pa               | 300e3      | Pa     | Table 2 (300 kPa, both chambers)                      |
| temperature0_k             | 293.15     | K      | Table 2                                               |
| kappa                      | 1.4        | -      | air, ideal gas (Table 2: compressed air)              |
| gas_constant_j_kgk         | 287.0      | J/kg K | air                                                   |
| discharge_coefficient      | 1.0        | -      | not in the paper; 1.0 makes A_v the effective area    |
| valve_area_max_m2          | 30e-6      | m^2    | ours, see below                                       |
| laminar_pressure_ratio     | 0.99       | -      | ours, flow regularisation (see ``flow.py``)          |
| end_margin_m               | 2e-3       | m      | ours, the end stop's free thickness (see below)       |
| stop_stiffness_n_m         | 2.6e9      | N/m^1.5| ours, the end stop's stiffness (see below)            |
| stop_damping_n_s_m2        | 3.7e9      | N s/m^2.5 | ours, its mixed stiffness-damping term (see below) |

``valve_area_max_m2``: the held-constant phase of the nominal case (5 kg at 5 m/s) needs at most about
13.4 mm^2 of effective area in mid-stroke (``shared/reference/facts.md``). The required opening scales
roughly as ``v sqrt(rho / (2 dp))`` with ``dp`` proportional to ``M v^2``, i.e. as ``1 / sqrt(M)``: the lightest
default impact (3 kg) needs about 13.4 * sqrt(5 / 3) = 17.3 mm^2, more where a disturbance carries part of the
force (a smaller pressure difference must pass the same flow). Measured: the oracle on 200 draws of the default
randomization (``RandomizationSpec``) opens at most 19.1 mm^2 (median 13.0, 95th percentile 15.8). 30 mm^2
leaves that margin and lets the final full opening equalise the chambers quickly, while keeping the valve's
authority per unit of action fine-grained.

The end stop (``end_margin_m``, ``stop_stiffness_n_m``, ``stop_damping_n_s_m2``). Table 2's bottom chamber is
exactly the 94 mm stroke (no dead volume), so no real absorber can reach ``u = d``: the piston meets an end
stop first, and a stiff steel stop would turn even a 5 cm/s touch into kilonewtons (``v sqrt(k M)``). Ours is
the standard end cushion of pneumatic cylinders, a polyurethane bumper ring of ``end_margin_m`` = 2 mm free
thickness on the cylinder bottom (its own volume, a thin ring, neglected): the piston meets its face at
``stop_position_m = d - end_margin`` = 92 mm, the usable stroke, which is the ``d`` of Eq. (29) every
controller aims at (the realisable optimum of the nominal case: 809.5 N over 94 mm, about 827 N over 92 mm).
It pushes back with the kernel's Hunt-Crossley law ``F_s = delta^1.5 (k_s + c_s d(delta)/dt)``, ``delta = u - d_s``
(an elastomer stiffening as it is compressed; never pulling). ``k_s`` = 2.6e9 N/m^1.5: the 52.6 J with which a
fully open valve reaches the stop on the nominal case (the hardest bottom-out of the paper's cases)
compress it by 1.2 mm (60 %, peak about 1.1e5 N), its secant stiffness at 10 % strain is 2.3e7 N/m (a 4 cm^2
ring of about 110 MPa compression modulus, hard polyurethane), and a 5 kg object touching it at 5 cm/s feels
about 450 N. ``c_s = alpha k_s`` with ``alpha`` = 1.43 s/m: a coefficient of restitution of 0.5 at 1 m/s
(polyurethane; for this law ``e`` depends only on ``alpha v_in``: 0.94 at 0.04 m/s, 0.21 at 4.6 m/s).
Compressed to 80 % of its thickness (``forces.crush_position``, 106 J stored) the stop is crushed and the
episode ends there (far outside the paper's cases: e.g. the default randomization's worst, 181 J into a
wide-open valve).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

#: Accepted range of each field (``AbsorberParams``; docs/envelope.md): around Table 2's absorber, within which
#: the kernel's rates (gas spring, flow through the valve, end stop) stay resolvable within the sub-step cap for
#: every scenario of the envelope (``impact_gym.envelope``); the kernel's guard refuses any state that would not.
#: Besides: kappa in (1, 5/3], laminar_pressure_ratio in [0.9, 1), end_margin_m in (0, stroke / 10), the valve at
#: most the piston's area, and the chambers' volumes hold the stroke (below).
ABSORBER_RANGES: dict[str, tuple[float, float, str]] = {
    "piston_diameter_m": (5e-3, 0.5, "m"),
    "top_volume0_m3": (1e-9, 1.0, "m^3"),
    "bottom_volume0_m3": (1e-9, 1.0, "m^3"),
    "stroke_m": (0.01, 1.0, "m"),
    "pressure0_pa": (1e4, 1e7, "Pa"),
    "temperature0_k": (100.0, 1000.0, "K"),
    "gas_constant_j_kgk": (100.0, 5000.0, "J/(kg K)"),
    "discharge_coefficient": (0.1, 1.0, "-"),
    "valve_area_max_m2": (1e-9, 1.0, "m^2"),
    "stop_stiffness_n_m": (1e7, 1e11, "N/m^1.5"),
    "stop_damping_n_s_m2": (0.0, 1e10, "N s/m^2.5"),
}


@dataclass(frozen=True)
class AbsorberParams:
    """Geometry, gas and valve of the double-chamber pneumatic absorber (SI units, see module table)."""

    piston_diameter_m: float = 0.040
    top_volume0_m3: float = 7.54e-6
    bottom_volume0_m3: float = 118.12e-6
    stroke_m: float = 0.094
    pressure0_pa: float = 300e3
    temperature0_k: float = 293.15
    kappa: float = 1.4
    gas_constant_j_kgk: float = 287.0
    discharge_coefficient: float = 1.0
    valve_area_max_m2: float = 30e-6
    laminar_pressure_ratio: float = 0.99
    end_margin_m: float = 2e-3
    stop_stiffness_n_m: float = 2.6e9
    stop_damping_n_s_m2: float = 3.7e9

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"AbsorberParams.{f.name} must be a finite number, got {value!r}")
        for name, (lo, hi, unit) in ABSORBER_RANGES.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise ValueError(f"AbsorberParams.{name} must be in [{lo:g}, {hi:g}] {unit}, got {value!r}")
        if not self.valve_area_max_m2 <= self.piston_area_m2:
            raise ValueError(f"AbsorberParams.valve_area_max_m2 must be in (0, {self.piston_area_m2:.6g}] m^2 (at most "
                             f"the piston's area), got {self.valve_area_max_m2!r}")
        if not 1.0 < self.kappa <= 5.0 / 3.0:
            raise ValueError(f"AbsorberParams.kappa must be in (1, 5/3], got {self.kappa!r}")
        if not 0.9 <= self.laminar_pressure_ratio < 1.0:
            raise ValueError(
                f"AbsorberParams.laminar_pressure_ratio must be in [0.9, 1), got {self.laminar_pressure_ratio!r}"
            )
        # The top end of the cylinder (``forces.top_position``, where the top chamber is down to an eighth of the
        # end margin) must lie behind the piston's start, with room for a rebound.
        if self.top_volume0_m3 < self.piston_area_m2 * self.end_margin_m:
            raise ValueError(
                "AbsorberParams.top_volume0_m3 must hold at least end_margin_m of cylinder (>= piston area * "
                f"end_margin = {self.piston_area_m2 * self.end_margin_m:.6g} m^3), got {self.top_volume0_m3!r}"
            )
        if not 0.0 < self.end_margin_m < 0.1 * self.stroke_m:
            raise ValueError(
                f"AbsorberParams.end_margin_m must be in (0, {0.1 * self.stroke_m:g}) m, got {self.end_margin_m!r}"
            )
        # The stop's face is at u = stroke - end_margin and it is crushed at 80 % of the margin: the bottom
        # chamber must keep gas there (Table 2's 118.12 cm^3 is the whole 94 mm stroke: the whole margin).
        vol_min = self.piston_area_m2 * (self.stroke_m - 0.1 * self.end_margin_m)
        if self.bottom_volume0_m3 < vol_min:
            raise ValueError(
                "AbsorberParams.bottom_volume0_m3 must hold the stroke up to the crushed end stop "
                f"(>= piston area * (stroke - end_margin / 10) = {vol_min:.6g} m^3), got {self.bottom_volume0_m3!r}"
            )

    @property
    def piston_area_m2(self) -> float:
        """Piston area A = pi D^2 / 4 [m^2], the same for both chambers (rodless piston)."""
        return math.pi * self.piston_diameter_m**2 / 4.0

    @property
    def stop_position_m(self) -> float:
        """Where the piston meets the end stop, ``d - end_margin`` [m]: the usable stroke, Eq. (29)'s ``d``."""
        return self.stroke_m - self.end_margin_m

    @property
    def cv_j_kgk(self) -> float:
        """Constant-volume heat capacity R / (kappa - 1) [J/(kg K)]."""
        return self.gas_constant_j_kgk / (self.kappa - 1.0)

    @property
    def cylinder_length_m(self) -> float:
        """Length of cylinder both chambers hold at the start, ``(V1_0 + V2_0) / A`` [m]."""
        return (self.top_volume0_m3 + self.bottom_volume0_m3) / self.piston_area_m2

    @property
    def gas_energy0_j(self) -> float:
        """The gas's initial internal energy ``p0 (V1_0 + V2_0) / (kappa - 1)`` [J] (94 J for Table 2's absorber)."""
        return self.pressure0_pa * (self.top_volume0_m3 + self.bottom_volume0_m3) / (self.kappa - 1.0)

    @property
    def initial_gas_mass_kg(self) -> tuple[float, float]:
        """Initial gas masses (top, bottom) from p V = m R T [kg]."""
        rt = self.gas_constant_j_kgk * self.temperature0_k
        return (self.pressure0_pa * self.top_volume0_m3 / rt, self.pressure0_pa * self.bottom_volume0_m3 / rt)


# Column layout of the per-environment parameter row the compiled kernel reads (one row per env).
# Scenario: masses [kg], arrival time of object II [s] (inf: none), its velocity [m/s], disturbances, contact.
P_MASS1, P_MASS2, P_T_CONTACT, P_VEL2_0 = 0, 1, 2, 3
P_STIFF, P_DAMP, P_FRICTION, P_F_EXT = 4, 5, 6, 7
P_K_CONTACT, P_C_CONTACT = 8, 9
# Absorber: piston area [m^2], initial chamber volumes [m^3], stroke and its end margin [m], gas, flow law.
P_AREA, P_VOL1_0, P_VOL2_0, P_STROKE, P_END = 10, 11, 12, 13, 14
P_KAPPA, P_R, P_CD, P_RLAM = 15, 16, 17, 18
P_LEAK_AREA = 19  # parasitic orifice between the chambers [m^2], added to the valve area in the flow (0: none)
# Reward normalisation: F_ref [N], T_ref [s], impact energy [J], clip of the normalised error.
P_FREF, P_TREF, P_EIMP, P_ERR_CAP = 20, 21, 22, 23
P_BONDED = 24  # 1.0: the contact spring-damper also pulls once object II has arrived (Scenario.contact_bonded)
P_STOP_K, P_STOP_C = 25, 26  # end stop: stiffness [N/m^1.5], mixed stiffness-damping coefficient [N s/m^2.5]
P_CONTACT_EXP = 27  # contact law: 0 the linear spring-damper, n > 0 Hunt-Crossley k delta^n + c delta^n d(delta)/dt
# The kernel's energy guard (``guard.energy_total``): the episode's conserved total energy [J] and the largest
# departure from it accepted [J] (0: no check, e.g. the controllers' prediction rows).
P_E0, P_ETOL = 28, 29
# The energy balance's accuracy target [J] (``substeps.ENERGY_ACCURACY_TARGET`` of the energy in play): a control step
# that ends further off is integrated again with more sub-steps (``kernel.step_one``); 0: never (prediction rows).
P_EACC = 30
N_PARAMS = 31

# Column layout of the kernel state row (float64).
S_U1, S_V1, S_U2, S_V2, S_M1, S_M2, S_T1, S_T2 = 0, 1, 2, 3, 4, 5, 6, 7
S_W_DIST, S_W_CONTACT = 8, 9  # energy accumulators [J]: work of disturbance and end stop minus external force; contact
N_ODE = 10  # integrated variables: the above
S_TIME, S_SECOND_ACTIVE = 10, 11  # time since first contact [s]; 1.0 once object II has arrived
S_STOP_KE = 12  # largest kinetic energy of the objects on arriving at the end stop [J] (-1: never arrived)
N_STATE = 13

# Column layout of the kernel's output row (one float64 row per environment, ``kernel.step_batch``), read by the env
# and the harness.
O_FORCE_ABS, O_FORCE_PNEU, O_FORCE_OPT, O_FORCE_CONTACT = 0, 1, 2, 3
O_ACCEL1, O_ERR2_MEAN, O_PEAK_FORCE, O_KINETIC = 4, 5, 6, 7
O_REACHED_END, O_N_SUBSTEPS, O_P1, O_P2 = 8, 9, 10, 11
O_GAS_ENERGY, O_MASS_FLOW, O_FORCE_STOP = 12, 13, 14
O_GUARD, O_ENERGY_RESIDUAL = 15, 16  # the physical guard's verdict (``guard.GUARD_*`` bits, 0: sound), E - E0 [J]
N_OUT = 17


#: The nominal gas model's constants: the ``AbsorberParams`` fields every gas model reads (the kernel, EPPC's
#: prediction, the state estimator, the agents' hold opening), each with its column of the kernel's parameter row.
#: Their order is the layout ``G_*`` of ``gas_model_constants``, which EPPC's constant vector ``c``, the
#: estimator's ``cfg`` and the agents' hold-area model start with (their own slots from ``N_GAS`` on); the kernel's
#: row takes them from the same list (``absorber_row``). Values are copied, never computed, so every layout holds
#: the same float64 numbers.
GAS_MODEL_FIELDS: tuple[tuple[str, int], ...] = (
    ("piston_area_m2", P_AREA),
    ("top_volume0_m3", P_VOL1_0),
    ("bottom_volume0_m3", P_VOL2_0),
    ("kappa", P_KAPPA),
    ("gas_constant_j_kgk", P_R),
    ("discharge_coefficient", P_CD),
    ("laminar_pressure_ratio", P_RLAM),
)
N_GAS = len(GAS_MODEL_FIELDS)


def _gas_index(field: str) -> int:
    """``field``'s index in the layout ``G_*`` (its place in ``GAS_MODEL_FIELDS``)."""
    return [name for name, _ in GAS_MODEL_FIELDS].index(field)


G_AREA, G_V1_0, G_V2_0 = _gas_index("piston_area_m2"), _gas_index("top_volume0_m3"), _gas_index("bottom_volume0_m3")
G_KAPPA, G_R = _gas_index("kappa"), _gas_index("gas_constant_j_kgk")
G_CD, G_RLAM = _gas_index("discharge_coefficient"), _gas_index("laminar_pressure_ratio")


def gas_model_constants(params: AbsorberParams) -> np.ndarray:
    """The nominal gas model's constants ``(A [m^2], V1_0, V2_0 [m^3], kappa, R [J/(kg K)], Cd, r_lam)`` (``G_*``)."""
    return np.array([getattr(params, name) for name, _ in GAS_MODEL_FIELDS], dtype=np.float64)


def absorber_row(params: AbsorberParams) -> np.ndarray:
    """The absorber part of a kernel parameter row (scenario columns left at zero)."""
    row = np.zeros(N_PARAMS)
    row[[column for _, column in GAS_MODEL_FIELDS]] = gas_model_constants(params)
    row[P_STROKE] = params.stroke_m
    row[P_END] = params.end_margin_m
    row[P_STOP_K] = params.stop_stiffness_n_m
    row[P_STOP_C] = params.stop_damping_n_s_m2
    return row


def initial_state(params: AbsorberParams, velocity_m_s: float, second_velocity_m_s: float) -> np.ndarray:
    """Kernel state at first contact: piston at u = 0 with the object's velocity, gas at rest (Table 2)."""
    m_top, m_bottom = params.initial_gas_mass_kg
    state = np.zeros(N_STATE)
    state[S_V1] = velocity_m_s
    state[S_V2] = second_velocity_m_s
    state[S_M1], state[S_M2] = m_top, m_bottom
    state[S_T1] = state[S_T2] = params.temperature0_k
    state[S_STOP_KE] = -1.0
    return state
