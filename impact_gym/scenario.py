"""Impact scenarios: a validated ``Scenario`` (SI units), the randomization spec, and the paper's presets.

A scenario is data, validated once at its boundary (``Scenario.from_dict``: reset options, JSON files), so
the kernel never checks. Keys of the scenario dict (SI units; the second-impact keys absent or ``None`` for a
single impact):

| key               | unit   | accepted            | meaning                                                     |
|-------------------|--------|---------------------|-------------------------------------------------------------|
| mass              | kg     | > 0                 | object I with the piston, M_I                               |
| velocity          | m/s    | > 0                 | its velocity at first contact, v_I0                         |
| stiffness         | N/m    | >= 0                | elastic disturbance k u (paper 5.1: 2000)                   |
| damping           | N s/m  | >= 0                | viscous disturbance c v (paper 5.1: 40)                     |
| friction          | N      | >= 0                | Coulomb friction, opposing the motion                       |
| external_force    | N      | finite              | constant force pushing object I into the absorber           |
| second_mass       | kg     | > 0 or None         | object II, M_II                                             |
| second_velocity   | m/s    | > 0 or None         | its velocity when it reaches object I                       |
| second_time       | s      | > 0 or None         | when it reaches object I, after the first contact (t_c)    |
| contact_stiffness | N/m    | > 0                 | contact spring between the objects                          |
| contact_damping   | N s/m  | >= 0                | contact damper: high = perfectly inelastic (paper Fig. 5)   |
| contact_bonded    | -      | bool                | the objects stay joined once they touch (see below)         |
| contact_law       | -      | linear, hunt-crossley | the contact force law (see below)                         |
| contact_exponent  | -      | [1, 3]              | Hunt-Crossley exponent n (1.5: Hertz)                       |

Contact defaults: 1e6 N/m and 4000 N s/m. For the paper's pair (4 kg and 2 kg, reduced mass 1.33 kg) that is
a damping ratio of 1.7: the objects move together after the collision (perfectly inelastic, Fig. 5). The
"non-perfectly inelastic" presets of Figs. 7 and 10 use the paper's Hunt-Crossley contact (below,
``PRESETS``); the linear contact at 1000, 400 and 150 N s/m (damping ratios 0.43, 0.17, 0.065), on which object
II bounces off and hits again late, is the harder ``BOUNCING_PRESETS`` suite.

The contact is unilateral by default: it pushes, never pulls, so with little damping object II bounces off and
hits again later. ``contact_bonded=True`` keeps the objects joined once they touch (a coupling, or the
"joint movement" the paper assumes in section 5.2): the same spring-damper then acts in tension too, and
the objects oscillate against each other instead of separating. The paper does not say which it used.

``contact_law="hunt-crossley"`` is the paper's contact (section 5.2: "a stiffness term and a mixed
stiffness-damping term"): ``F_c = delta^n (k_c + c_c d(delta)/dt)`` (Hunt and Crossley 1975), unilateral, zero at
the touch, its damping growing with the overlap; ``contact_stiffness`` is then ``k_c`` [N/m^n] and
``contact_damping`` ``c_c`` [N s/m^(n+1)]. Its coefficient of restitution depends only on ``alpha v_in``,
``alpha = c_c / k_c`` (0.94, 0.75, 0.59, 0.41, 0.20 at ``alpha v_in`` = 0.1, 0.5, 1, 2, 5). Not with
``contact_bonded``. The Fig. 7 and Fig. 10 presets use it (``docs/paper.md`` says how their values were chosen);
the linear spring-damper stays the default.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .coerce import check_keys, dataclass_from
from .envelope import check_envelope

DEFAULT_CONTACT_STIFFNESS_N_M = 1e6
DEFAULT_CONTACT_DAMPING_N_S_M = 4000.0
CONTACT_LAWS = ("linear", "hunt-crossley")
CONTACT_EXPONENT_RANGE = (1.0, 3.0)


def _check(name: str, value: Any, *, low: float | None = None, strict: bool = False, owner: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{owner}.{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    if low is not None and (value <= low if strict else value < low):
        rel = ">" if strict else ">="
        raise ValueError(f"{owner}.{name} must be {rel} {low:g}, got {value!r}")
    return value


@dataclass(frozen=True)
class Scenario:
    """One impact: object I, disturbances, and optionally object II (keys and units: module table)."""

    mass: float = 5.0
    velocity: float = 5.0
    stiffness: float = 0.0
    damping: float = 0.0
    friction: float = 0.0
    external_force: float = 0.0
    second_mass: float | None = None
    second_velocity: float | None = None
    second_time: float | None = None
    contact_stiffness: float = DEFAULT_CONTACT_STIFFNESS_N_M
    contact_damping: float = DEFAULT_CONTACT_DAMPING_N_S_M
    contact_bonded: bool = False
    contact_law: str = "linear"
    contact_exponent: float = 1.5

    def __post_init__(self) -> None:
        own = "scenario"
        set_ = object.__setattr__
        if not isinstance(self.contact_bonded, (bool, np.bool_)):
            raise ValueError(f"scenario.contact_bonded must be true or false, got {self.contact_bonded!r}")
        set_(self, "contact_bonded", bool(self.contact_bonded))
        if self.contact_law not in CONTACT_LAWS:
            raise ValueError(f"scenario.contact_law must be one of {list(CONTACT_LAWS)}, got {self.contact_law!r}")
        lo, hi = CONTACT_EXPONENT_RANGE
        n = _check("contact_exponent", self.contact_exponent, owner=own)
        if not lo <= n <= hi:
            raise ValueError(f"scenario.contact_exponent must be in [{lo:g}, {hi:g}], got {self.contact_exponent!r}")
        set_(self, "contact_exponent", n)
        if self.contact_bonded and self.contact_law != "linear":
            raise ValueError("scenario.contact_bonded needs contact_law 'linear' (the Hunt-Crossley contact is "
                             f"unilateral), got {self.contact_law!r}")
        set_(self, "mass", _check("mass", self.mass, low=0.0, strict=True, owner=own))
        set_(self, "velocity", _check("velocity", self.velocity, low=0.0, strict=True, owner=own))
        for name in ("stiffness", "damping", "friction", "contact_damping"):
            set_(self, name, _check(name, getattr(self, name), low=0.0, owner=own))
        set_(self, "external_force", _check("external_force", self.external_force, owner=own))
        set_(
            self,
            "contact_stiffness",
            _check("contact_stiffness", self.contact_stiffness, low=0.0, strict=True, owner=own),
        )
        second = {"second_mass": self.second_mass, "second_velocity": self.second_velocity,
                  "second_time": self.second_time}
        given = [k for k, v in second.items() if v is not None]
        if given and len(given) != 3:
            missing = sorted(set(second) - set(given))
            raise ValueError(
                f"scenario: a second impact needs second_mass, second_velocity and second_time; "
                f"missing {', '.join(missing)}"
            )
        for name in given:
            # second_time > 0: the second object cannot reach object I before (or at) the first contact.
            set_(self, name, _check(name, second[name], low=0.0, strict=True, owner=own))
        if self.contact_bonded and not given:
            raise ValueError("scenario.contact_bonded needs a second impact (second_mass, second_velocity, "
                             "second_time); got a single impact")
        try:
            check_envelope(self)  # the ranges the integrator handles (``envelope.py``)
        except ValueError as exc:
            # The default contact damping (perfectly inelastic for the paper's pair) is too stiff for light
            # pairs: say so, since the user may never have set it.
            if "contact_damping" in str(exc) and self.contact_damping == DEFAULT_CONTACT_DAMPING_N_S_M:
                raise ValueError(f"{exc} ({DEFAULT_CONTACT_DAMPING_N_S_M:g} N s/m is the default: give a lower "
                                 "contact_damping)") from None
            raise

    @property
    def has_second_impact(self) -> bool:
        return self.second_mass is not None

    @property
    def impact_energy_j(self) -> float:
        """Kinetic energy of all impacting objects [J]."""
        e = 0.5 * self.mass * self.velocity**2
        if self.has_second_impact:
            e += 0.5 * self.second_mass * self.second_velocity**2  # type: ignore[operator]
        return e

    def to_dict(self) -> dict[str, float | bool | None]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """Validated scenario from a dict; unknown keys are an error that lists the accepted ones."""
        if isinstance(data, Scenario):
            return data
        if not isinstance(data, Mapping):
            raise ValueError(f"scenario must be a dict of {SCENARIO_KEYS}, got {type(data).__name__}")
        check_keys("scenario", data, SCENARIO_KEYS)
        if "mass" not in data or "velocity" not in data:
            raise ValueError("scenario: 'mass' [kg] and 'velocity' [m/s] are required")
        return cls(**dict(data))


SCENARIO_KEYS: tuple[str, ...] = tuple(f.name for f in fields(Scenario))


def _paper_double(t_c: float, contact_damping: float = DEFAULT_CONTACT_DAMPING_N_S_M, **kw: Any) -> Scenario:
    # Table 3: M_I = 4 kg at 4.5 m/s, M_II = 2 kg at 5 m/s.
    return Scenario(mass=4.0, velocity=4.5, second_mass=2.0, second_velocity=5.0, second_time=t_c,
                    contact_damping=contact_damping, **kw)


#: The paper's contact for the non-perfectly inelastic presets (Figs. 7, 10): Hunt-Crossley with n = 1.5 and
#: k_c = 1e8 N/m^1.5 (Hertz's (4/3) E* sqrt(R) for a hard polymer pad, E* about 0.5 GPa, R = 25 mm, between the
#: objects; the paper gives no value); the damping as ``alpha = c_c / k_c`` [s/m], whose restitution at the
#: closing speed of Table 3's pair at 10.4 ms (about 1.7 m/s) is about 0.06 (alpha 10, high), 0.15 (4,
#: intermediate) and 0.35 (1.5, low). ``docs/paper.md`` shows how they were chosen and the sensitivity to k_c.
HC_STIFFNESS_N_M15 = 1e8
HC_ALPHA_S_M = {"high": 10.0, "intermediate": 4.0, "low": 1.5}


def _hc_double(level: str, **kw: float) -> Scenario:
    return _paper_double(10.4e-3, HC_ALPHA_S_M[level] * HC_STIFFNESS_N_M15, contact_law="hunt-crossley",
                         contact_exponent=1.5, contact_stiffness=HC_STIFFNESS_N_M15, **kw)


#: Named scenarios of the paper (Table 2 absorber). Section 5.1: single impact of 5 kg at 5 m/s (Table 2) with
#: an elastic (k = 2000 N/m) or viscous (c = 40 N s/m) disturbance; section 5.2: double impact of Table 3 at the
#: collision intervals of Fig. 5 (6.8, 10.4, 13.4 ms), perfectly inelastic (Fig. 5, the linear contact of
#: 4000 N s/m) and non-perfectly inelastic (Fig. 7, the paper's Hunt-Crossley contact); section 5.3: the double
#: impact with the disturbances of 5.1 (Figs. 8, 10).
PRESETS: dict[str, Scenario] = {
    "single-nominal": Scenario(mass=5.0, velocity=5.0),
    "single-elastic": Scenario(mass=5.0, velocity=5.0, stiffness=2000.0),
    "single-viscous": Scenario(mass=5.0, velocity=5.0, damping=40.0),
    "double-6.8ms": _paper_double(6.8e-3),
    "double-10.4ms": _paper_double(10.4e-3),
    "double-13.4ms": _paper_double(13.4e-3),
    "double-10.4ms-contact-high": _hc_double("high"),
    "double-10.4ms-contact-intermediate": _hc_double("intermediate"),
    "double-10.4ms-contact-low": _hc_double("low"),
    "double-elastic": _paper_double(10.4e-3, stiffness=2000.0),
    "double-viscous": _paper_double(10.4e-3, damping=40.0),
    "double-elastic-contact-low": _hc_double("low", stiffness=2000.0),
    "double-viscous-contact-low": _hc_double("low", damping=40.0),
}

#: A harder suite beyond the paper: the linear unilateral contact of 1e6 N/m at 1000, 400 and 150 N s/m (damping
#: ratios 0.43, 0.17, 0.065), on which object II bounces off and hits again late (the Fig. 7 and Fig. 10 presets
#: of env -v0). Resolvable by name, not in the paper suite.
BOUNCING_PRESETS: dict[str, Scenario] = {
    "bouncing-10.4ms-contact-high": _paper_double(10.4e-3, 1000.0),
    "bouncing-10.4ms-contact-intermediate": _paper_double(10.4e-3, 400.0),
    "bouncing-10.4ms-contact-low": _paper_double(10.4e-3, 150.0),
    "bouncing-elastic-contact-low": _paper_double(10.4e-3, 150.0, stiffness=2000.0),
    "bouncing-viscous-contact-low": _paper_double(10.4e-3, 150.0, damping=40.0),
}


def resolve_scenario(spec: str | Mapping[str, Any] | Scenario) -> Scenario:
    """A preset name, a scenario dict, or a ``Scenario`` to a validated ``Scenario``."""
    if isinstance(spec, str):
        if spec in BOUNCING_PRESETS:
            return BOUNCING_PRESETS[spec]
        if spec not in PRESETS:
            known = sorted(PRESETS) + sorted(BOUNCING_PRESETS)
            raise ValueError(f"unknown scenario preset {spec!r}; presets are {known}")
        return PRESETS[spec]
    return Scenario.from_dict(spec)


Range = tuple[float, float]


@dataclass(frozen=True)
class RandomizationSpec:
    """How ``reset`` draws a scenario when none is given (uniform ranges, probabilities in [0, 1]).

    Masses, velocities and the second impact in SI units. The disturbances are drawn relative to the ideal
    constant force of object I, ``F_ref = M_I v_I0^2 / (2 d)``, so that every draw stays physically trackable
    (an absolute spring of the paper's 2000 N/m would carry more than the whole optimal force of a light, slow
    object, and no valve could then hold the force): ``stiffness = s F_ref / d`` (the spring's force at full
    stroke is ``s F_ref``), ``damping = s F_ref / v_I0``, ``friction = s F_ref``, ``external_force = s F_ref``.
    The paper's 5 kg at 5 m/s case has ``F_ref`` = 665 N: k = 2000 N/m is s = 0.28, c = 40 N s/m is s = 0.30.
    Each disturbance kind is present with its probability; a second impact happens with ``p_second_impact``.
    Draws use the env's ``np_random``, 16 numbers per reset in a fixed order (every draw is made whether or
    not it is used), so a seed gives the same scenario in the single and the vector env.
    """

    mass_kg: Range = (3.0, 8.0)
    velocity_m_s: Range = (3.0, 6.0)
    p_elastic: float = 0.5
    stiffness_rel: Range = (0.0, 0.5)
    p_viscous: float = 0.5
    damping_rel: Range = (0.0, 0.5)
    p_friction: float = 0.25
    friction_rel: Range = (0.0, 0.1)
    p_external: float = 0.25
    external_force_rel: Range = (0.0, 0.2)
    p_second_impact: float = 0.3
    second_mass_kg: Range = (1.0, 3.0)
    second_velocity_m_s: Range = (4.0, 6.0)
    second_time_s: Range = (4e-3, 14e-3)
    contact_damping_n_s_m: Range = (1500.0, 5000.0)
    contact_stiffness_n_m: Range = (DEFAULT_CONTACT_STIFFNESS_N_M, DEFAULT_CONTACT_STIFFNESS_N_M)

    def __post_init__(self) -> None:
        own = "randomization"
        lows = {"mass_kg": (0.0, True), "velocity_m_s": (0.0, True), "second_mass_kg": (0.0, True),
                "second_velocity_m_s": (0.0, True), "second_time_s": (0.0, True),
                "contact_stiffness_n_m": (0.0, True), "stiffness_rel": (0.0, False),
                "damping_rel": (0.0, False), "friction_rel": (0.0, False),
                "contact_damping_n_s_m": (0.0, False), "external_force_rel": (None, False)}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name.startswith("p_"):
                p = _check(f.name, value, low=0.0, owner=own)
                if p > 1.0:
                    raise ValueError(f"{own}.{f.name} must be in [0, 1], got {value!r}")
                continue
            if not isinstance(value, (tuple, list)) or len(value) != 2:
                raise ValueError(f"{own}.{f.name} must be a (low, high) pair, got {value!r}")
            low, strict = lows[f.name]
            lo = _check(f"{f.name}[0]", value[0], low=low, strict=strict, owner=own)
            hi = _check(f"{f.name}[1]", value[1], low=low, strict=strict, owner=own)
            if hi < lo:
                raise ValueError(f"{own}.{f.name} must have low <= high, got {value!r}")
            object.__setattr__(self, f.name, (lo, hi))

    @classmethod
    def from_any(cls, spec: RandomizationSpec | Mapping[str, Any] | None) -> RandomizationSpec:
        return dataclass_from(cls, spec, "randomization", lambda _, v: tuple(v) if isinstance(v, list) else v)

    def sample(self, rng: np.random.Generator, stroke_m: float = 0.094, max_time_s: float = math.inf) -> Scenario:
        """Draw one scenario for an absorber of stroke ``stroke_m`` [m] (default Table 2's 94 mm) and episodes of
        ``max_time_s`` [s]: a second impact drawn at or after the time limit would never happen, so that draw
        is a single impact (an explicit scenario with such a ``second_time`` is an error, ``EnvConfig``).

        16 uniform numbers per draw, always all of them, so the stream stays aligned.
        """
        u = rng.random(16)

        def pick(r: Range, x: float) -> float:
            return r[0] + (r[1] - r[0]) * x

        mass = pick(self.mass_kg, u[0])
        velocity = pick(self.velocity_m_s, u[1])
        f_ref = 0.5 * mass * velocity**2 / stroke_m
        second = u[10] < self.p_second_impact and pick(self.second_time_s, u[13]) < max_time_s
        return Scenario(
            mass=mass,
            velocity=velocity,
            stiffness=pick(self.stiffness_rel, u[3]) * f_ref / stroke_m if u[2] < self.p_elastic else 0.0,
            damping=pick(self.damping_rel, u[5]) * f_ref / velocity if u[4] < self.p_viscous else 0.0,
            friction=pick(self.friction_rel, u[7]) * f_ref if u[6] < self.p_friction else 0.0,
            external_force=pick(self.external_force_rel, u[9]) * f_ref if u[8] < self.p_external else 0.0,
            second_mass=pick(self.second_mass_kg, u[11]) if second else None,
            second_velocity=pick(self.second_velocity_m_s, u[12]) if second else None,
            second_time=pick(self.second_time_s, u[13]) if second else None,
            contact_damping=pick(self.contact_damping_n_s_m, u[14]) if second else DEFAULT_CONTACT_DAMPING_N_S_M,
            contact_stiffness=pick(self.contact_stiffness_n_m, u[15]),
        )
