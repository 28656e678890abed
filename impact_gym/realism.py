"""Realism options: real sensors, a non-ideal valve with faults, and leakage between the chambers.

The paper's simulations (and this testbed by default) assume ideal measurements and an ideal valve; its
Table 1 and conclusion name what a real absorber adds: noisy unsteady measurements during a 20-40 ms impact,
non-ideal valves, fluid leakage (ref. 45), actuator time delay and actuator faults. ``RealismParams`` (frozen,
validated) switches these on: ``gym.make(ENV_ID, realism="lab")`` (a profile name), a dict of fields (with an
optional ``"profile"`` key as the base the other keys override) or a ``RealismParams``; ``make_vec`` likewise.
Everything is off by default (profile ``ideal``), and then the env is bit for bit the ideal one.

Models: ``sensors.py`` (noise, bias, quantisation, sampling delay, accelerometer low-pass; only the
observation is degraded, ``info`` keeps the true values), ``valve.py`` (dead time, lag, rate limit, minimum
opening, stuck and reduced-maximum faults; ``info["valve_area"]`` is the actual opening, ``info["valve_command"]``
the command), and the kernel's parasitic orifice ``P_LEAK_AREA`` in parallel with the valve.

Fields. A *range* ``(low, high)`` is drawn uniformly at every reset (a single number fixes it); integer ranges
are drawn uniformly over ``low..high``. Per-channel fields are 9-tuples in ``OBS_FIELDS`` order
(displacement, velocity, acceleration, top and bottom pressure, top and bottom temperature, valve area,
time) or dicts keyed by those names (missing channels 0), in the channel's SI unit.

| field                    | kind        | unit    | accepted       | meaning                                  |
|--------------------------|-------------|---------|----------------|------------------------------------------|
| noise_std                | per channel | SI      | >= 0           | std of the Gaussian measurement noise    |
| noise_scale              | range       | -       | [0, 10]        | episode multiplier of noise_std          |
| bias                     | per channel | SI      | >= 0           | bound b: episode bias uniform in [-b, b] |
| quantization             | per channel | SI      | >= 0           | quantisation step (0: none)              |
| sensor_delay_steps       | int range   | periods | [0, 100]       | observation is this many periods old     |
| accel_filter_tau_s       | range       | s       | [0, 0.1]       | accelerometer low-pass (0: none)         |
| valve_tau_s              | range       | s       | [0, 0.1]       | first-order lag of the opening (0: none) |
| valve_full_stroke_time_s | range       | s       | [0, 1]         | rate limit A_max / T_full (0: none)      |
| valve_dead_steps         | int range   | periods | [0, 100]       | dead time of the valve                   |
| valve_min_opening_frac   | range       | A_max   | [0, 1]         | minimum opening (closed-valve leakage)   |
| leak_area_m2             | range       | m^2     | [0, 1e-4]      | parasitic orifice between the chambers   |
| p_valve_stuck            | probability | -       | [0, 1]         | valve stuck at its opening from t_f      |
| p_valve_reduced          | probability | -       | [0, 1-p_stuck] | maximum opening reduced from t_f         |
| fault_time_s             | range       | s       | [0, 10]        | fault time t_f (since first contact)     |
| fault_max_opening_frac   | range       | A_max   | [0, 1]         | the reduced maximum opening              |

Profiles (``REALISM_PROFILES``; channels u [m], v [m/s], a [m/s^2], p_top, p_bottom [Pa], T_top, T_bottom [K],
A_v [m^2], t [s]). ``lab``: a well-instrumented test stand with 16-bit acquisition; ``harsh``: a field unit
with 12-bit acquisition, a slower valve and worn seals. All three keep the accurate clock (no time noise).

| field                    | ideal | lab                          | harsh                         |
|--------------------------|-------|------------------------------|-------------------------------|
| noise_std u, v, a        | 0     | 2e-5 m, 5e-3 m/s, 2 m/s^2    | 2e-4 m, 0.03 m/s, 10 m/s^2    |
| noise_std p, T, A_v      | 0     | 1 kPa, 0.2 K, 1e-7 m^2       | 5 kPa, 1 K, 5e-7 m^2          |
| noise_scale              | 1     | 0.5 - 1.5                    | 0.5 - 1.5                     |
| bias u, v, a             | 0     | 5e-5 m, 0.01 m/s, 1 m/s^2    | 5e-4 m, 0.05 m/s, 5 m/s^2     |
| bias p, T, A_v           | 0     | 1 kPa, 1 K, 2e-7 m^2         | 5 kPa, 3 K, 1e-6 m^2          |
| quantization u, v, a     | 0     | 1e-6 m, 1e-3 m/s, 0.05 m/s^2 | 2.5e-5 m, 5e-3 m/s, 0.5 m/s^2 |
| quantization p, T, A_v   | 0     | 20 Pa, 0.01 K, 1e-9 m^2      | 250 Pa, 0.1 K, 1e-8 m^2       |
| sensor_delay_steps       | 0     | 1                            | 2                             |
| accel_filter_tau_s       | 0     | 0.05 - 0.1 ms                | 0.2 - 0.4 ms                  |
| valve_tau_s              | 0     | 0.15 - 0.25 ms               | 0.4 - 0.6 ms                  |
| valve_full_stroke_time_s | 0     | 0 (none)                     | 1.5 - 3 ms (10 - 20 mm^2/ms)  |
| valve_dead_steps         | 0     | 0                            | 0 - 1                         |
| valve_min_opening_frac   | 0     | 0                            | 0 - 2 % (0 - 0.6 mm^2)        |
| leak_area_m2             | 0     | 0.05 - 0.2 mm^2              | 0.3 - 1.5 mm^2                |
| p_valve_stuck / reduced  | 0 / 0 | 0 / 0                        | 0.04 / 0.04 (8 % faulty)      |
| fault_time_s             | -     | -                            | 0 - 20 ms                     |
| fault_max_opening_frac   | -     | -                            | 0.3 - 0.7                     |

Reproducibility: each env derives a realism generator from its ``np_random`` without drawing from it (a child
of its seed sequence), so the scenarios of a seed are the same with and without realism, and sub-env ``i``
of the vector env equals a single env seeded ``seed + i``. At every reset that generator draws, in a fixed
order, the episode's ranges, the fault, the biases and a 64-bit noise key (``sensors.py``). The values drawn
for the current episode of env ``i`` are ``env.unwrapped.simulator.realism.draws[i]`` (a ``RealismDraw``;
privileged, for analysis: a controller must not read them).

This module is the schema (``RealismParams``, ``RealismDraw``, the profiles); the checks of the fields are in
``impact_gym.realism_fields``, the runtime batch and the realism generator in ``impact_gym.realism_batch``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from .coerce import check_keys
from .observation import N_OBS
from .realism_fields import (
    CHANNEL_FIELDS,
    INT_RANGE_FIELDS,
    PROBABILITY_FIELDS,
    RANGE_FIELDS,
    Channels,
    IntRange,
    Range,
    check_channels,
    check_int_range,
    check_number,
    check_range,
)
from .valve import FAULT_NONE, FAULT_REDUCED, FAULT_STUCK

ZERO_CHANNELS: Channels = (0.0,) * N_OBS
FAULT_NAMES = {FAULT_NONE: "none", FAULT_STUCK: "stuck", FAULT_REDUCED: "reduced_max"}


def _pick(r: Range, u: float) -> float:
    return float(r[0] + (r[1] - r[0]) * u)


def _pick_int(r: IntRange, u: float) -> int:
    return int(r[0] + min(int(u * (r[1] - r[0] + 1)), r[1] - r[0]))


@dataclass(frozen=True)
class RealismDraw:
    """The realism of one episode, drawn at reset (privileged: for analysis, never observed)."""

    noise_std: Channels
    bias: Channels
    sensor_delay_steps: int
    accel_filter_tau_s: float
    valve_tau_s: float
    valve_full_stroke_time_s: float
    valve_dead_steps: int
    valve_min_opening_frac: float
    leak_area_m2: float
    fault: str
    fault_time_s: float
    fault_max_opening_frac: float
    noise_key: int

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class RealismParams:
    """Sensor, valve, fault and leakage realism (module table: fields, units, accepted values, profiles)."""

    noise_std: Channels = ZERO_CHANNELS
    noise_scale: Range = (1.0, 1.0)
    bias: Channels = ZERO_CHANNELS
    quantization: Channels = ZERO_CHANNELS
    sensor_delay_steps: IntRange = (0, 0)
    accel_filter_tau_s: Range = (0.0, 0.0)
    valve_tau_s: Range = (0.0, 0.0)
    valve_full_stroke_time_s: Range = (0.0, 0.0)
    valve_dead_steps: IntRange = (0, 0)
    valve_min_opening_frac: Range = (0.0, 0.0)
    leak_area_m2: Range = (0.0, 0.0)
    p_valve_stuck: float = 0.0
    p_valve_reduced: float = 0.0
    fault_time_s: Range = (0.0, 0.0)
    fault_max_opening_frac: Range = (0.5, 0.5)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in CHANNEL_FIELDS:
            set_(self, name, check_channels(name, getattr(self, name)))
        for name in RANGE_FIELDS:
            set_(self, name, check_range(name, getattr(self, name)))
        for name in INT_RANGE_FIELDS:
            set_(self, name, check_int_range(name, getattr(self, name)))
        for name in PROBABILITY_FIELDS:
            p = check_number(f"realism.{name}", getattr(self, name))
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"realism.{name} must be a probability in [0, 1], got {p!r}")
            set_(self, name, p)
        if self.p_valve_stuck + self.p_valve_reduced > 1.0:
            raise ValueError(
                "realism.p_valve_reduced must be in [0, 1 - p_valve_stuck] (one fault per episode at most), got "
                f"p_valve_stuck={self.p_valve_stuck!r}, p_valve_reduced={self.p_valve_reduced!r}"
            )

    @classmethod
    def from_any(cls, spec: Any) -> RealismParams:
        """A profile name, a dict of fields (optional ``"profile"`` base), or a ``RealismParams``; None: ideal."""
        if spec is None:
            return REALISM_PROFILES["ideal"]
        if isinstance(spec, cls):
            return spec
        if isinstance(spec, str):
            if spec not in REALISM_PROFILES:
                raise ValueError(f"unknown realism profile {spec!r}; profiles are {sorted(REALISM_PROFILES)}")
            return REALISM_PROFILES[spec]
        if not isinstance(spec, Mapping):
            raise ValueError(
                f"realism must be a profile name {sorted(REALISM_PROFILES)}, a dict or a RealismParams, "
                f"got {type(spec).__name__}"
            )
        spec = dict(spec)
        base = cls.from_any(spec.pop("profile", "ideal"))
        check_keys("realism", spec, [f.name for f in fields(cls)], prefix="['profile'] + ")
        return replace(base, **spec)

    @property
    def is_ideal(self) -> bool:
        """No effect at all: the env then runs the ideal code path (bit-identical to no realism option)."""
        return (
            (max(self.noise_std) == 0.0 or self.noise_scale[1] == 0.0)
            and max(self.bias) == 0.0
            and max(self.quantization) == 0.0
            and self.sensor_delay_steps[1] == 0
            and self.accel_filter_tau_s[1] == 0.0
            and self.valve_tau_s[1] == 0.0
            and self.valve_full_stroke_time_s[1] == 0.0
            and self.valve_dead_steps[1] == 0
            and self.valve_min_opening_frac[1] == 0.0
            and self.leak_area_m2[1] == 0.0
            and self.p_valve_stuck == 0.0
            and self.p_valve_reduced == 0.0
        )

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def sample(self, rng: np.random.Generator) -> RealismDraw:
        """One episode's realism. The same draws are made whatever the settings, so the stream stays aligned."""
        u = rng.random(12)
        b = rng.random(N_OBS)
        key = int(rng.integers(0, 2**64, dtype=np.uint64))
        scale = _pick(self.noise_scale, u[0])
        fault = FAULT_NONE
        if u[8] < self.p_valve_stuck:
            fault = FAULT_STUCK
        elif u[8] < self.p_valve_stuck + self.p_valve_reduced:
            fault = FAULT_REDUCED
        return RealismDraw(
            noise_std=tuple(float(scale * s) for s in self.noise_std),
            bias=tuple(float(bj * (2.0 * x - 1.0)) for bj, x in zip(self.bias, b, strict=True)),
            sensor_delay_steps=_pick_int(self.sensor_delay_steps, u[1]),
            accel_filter_tau_s=_pick(self.accel_filter_tau_s, u[2]),
            valve_tau_s=_pick(self.valve_tau_s, u[3]),
            valve_full_stroke_time_s=_pick(self.valve_full_stroke_time_s, u[4]),
            valve_dead_steps=_pick_int(self.valve_dead_steps, u[5]),
            valve_min_opening_frac=_pick(self.valve_min_opening_frac, u[6]),
            leak_area_m2=_pick(self.leak_area_m2, u[7]),
            fault=FAULT_NAMES[fault],
            fault_time_s=_pick(self.fault_time_s, u[9]) if fault != FAULT_NONE else math.inf,
            fault_max_opening_frac=_pick(self.fault_max_opening_frac, u[10]) if fault == FAULT_REDUCED else 1.0,
            noise_key=key,
        )


def _ch(u, v, a, p, t, area) -> Channels:
    return (u, v, a, p, p, t, t, area, 0.0)


REALISM_PROFILES: dict[str, RealismParams] = {
    "ideal": RealismParams(),
    "lab": RealismParams(
        noise_std=_ch(2e-5, 5e-3, 2.0, 1e3, 0.2, 1e-7),
        noise_scale=(0.5, 1.5),
        bias=_ch(5e-5, 0.01, 1.0, 1e3, 1.0, 2e-7),
        quantization=_ch(1e-6, 1e-3, 0.05, 20.0, 0.01, 1e-9),
        sensor_delay_steps=(1, 1),
        accel_filter_tau_s=(0.05e-3, 0.1e-3),
        valve_tau_s=(0.15e-3, 0.25e-3),
        leak_area_m2=(0.05e-6, 0.2e-6),
    ),
    "harsh": RealismParams(
        noise_std=_ch(2e-4, 0.03, 10.0, 5e3, 1.0, 5e-7),
        noise_scale=(0.5, 1.5),
        bias=_ch(5e-4, 0.05, 5.0, 5e3, 3.0, 1e-6),
        quantization=_ch(2.5e-5, 5e-3, 0.5, 250.0, 0.1, 1e-8),
        sensor_delay_steps=(2, 2),
        accel_filter_tau_s=(0.2e-3, 0.4e-3),
        valve_tau_s=(0.4e-3, 0.6e-3),
        valve_full_stroke_time_s=(1.5e-3, 3e-3),
        valve_dead_steps=(0, 1),
        valve_min_opening_frac=(0.0, 0.02),
        leak_area_m2=(0.3e-6, 1.5e-6),
        p_valve_stuck=0.04,
        p_valve_reduced=0.04,
        fault_time_s=(0.0, 0.02),
        fault_max_opening_frac=(0.3, 0.7),
    ),
}
