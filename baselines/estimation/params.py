"""The estimator's settings: what it assumes about the sensors and the valve (the datasheet), validated.

``EstimatorParams`` holds the *nominal* (documented) imperfections the estimator is tuned for, never the
values drawn for an episode: per-channel noise standard deviations and bias bounds, quantisation steps, the
accelerometer's low-pass time constant, the valve's lag and rate ranges (the candidates it identifies the
actual lag among) and the largest dead time, plus the prior on the impacting mass and the process noises.
``EstimatorParams.from_realism(realism)`` reads them off a realism profile (``impact_gym.realism``): the ranges'
midpoints and bounds, i.e. the profile's documentation; the episode's ``RealismDraw`` is never read.

| field                       | unit        | accepted        | meaning                                             |
|-----------------------------|-------------|-----------------|-----------------------------------------------------|
| noise_std_{u,v,a,p,t,area}  | SI          | >= 0            | measurement noise std (floored, see ``NOISE_FLOOR``) |
| bias_{u,v,a,p,t}            | SI          | >= 0            | bias bound b (bias uniform in [-b, b])              |
| quant_{u,v,a,p,t}           | SI          | >= 0            | quantisation step                                   |
| accel_filter_tau_s          | s           | [0, 0.1]        | accelerometer low-pass (0: none)                    |
| valve_tau_range_s           | s           | 0 <= lo <= hi <= 0.1 | valve lag candidates span this range          |
| valve_full_stroke_range_s   | s           | 0 <= lo <= hi <= 1 | rate candidates (full-stroke times lo, mid, hi) |
| valve_max_dead_steps        | periods     | 0..10           | dead-time candidates 0..this                        |
| prior_mass_kg               | kg          | (0, 1000]       | prior mean of the impacting mass                    |
| prior_mass_rel_std          | -           | (0, 10]         | its relative std                                    |
| mass_walk_rel_std           | - / step    | [0, 1]          | random walk of 1/M_eq per control period (relative) |
| decel_walk_std_m_s2         | m/s^2 / step| [0, 1e4]        | random walk of the disturbance deceleration d       |
| gas_process_rel_std         | - / step    | [0, 1]          | model error of the gas prediction (relative)        |
| change_gate                 | -           | > 0             | accel innovation (normalised squared) that inflates |
| transient_velocity_walk_m_s2 | m/s^2 / step | [0, 1e4]      | v's random walk (times dt) in a collision's transient |
| fault_threshold_m2          | m^2         | > 0             | valve residual beyond which a step counts as faulty |
| fault_steps                 | periods     | 1..100          | consecutive faulty steps that declare a fault       |
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

#: Floors of the noise stds [SI] (u, v, a, p, T, A_v): the filter needs a non-zero measurement noise; these are
#: far below anything that changes a decision (1e-8 m, 1e-6 m/s, 1e-3 m/s^2, 0.1 Pa, 1e-4 K, 1e-10 m^2).
NOISE_FLOOR = (1e-8, 1e-6, 1e-3, 0.1, 1e-4, 1e-10)
_CHANNELS = ("u", "v", "a", "p", "t", "area")


@dataclass(frozen=True)
class EstimatorParams:
    """Nominal sensor and valve imperfections the estimator is tuned for (module table)."""

    noise_std_u: float = 0.0
    noise_std_v: float = 0.0
    noise_std_a: float = 0.0
    noise_std_p: float = 0.0
    noise_std_t: float = 0.0
    noise_std_area: float = 0.0
    bias_u: float = 0.0
    bias_v: float = 0.0
    bias_a: float = 0.0
    bias_p: float = 0.0
    bias_t: float = 0.0
    quant_u: float = 0.0
    quant_v: float = 0.0
    quant_a: float = 0.0
    quant_p: float = 0.0
    quant_t: float = 0.0
    accel_filter_tau_s: float = 0.0
    valve_tau_range_s: tuple[float, float] = (0.0, 0.0)
    valve_full_stroke_range_s: tuple[float, float] = (0.0, 0.0)
    valve_max_dead_steps: int = 0
    prior_mass_kg: float = 5.0
    prior_mass_rel_std: float = 0.5
    mass_walk_rel_std: float = 2e-3
    decel_walk_std_m_s2: float = 0.5
    gas_process_rel_std: float = 3e-4
    change_gate: float = 50.0
    transient_velocity_walk_m_s2: float = 30.0
    fault_threshold_m2: float = 1.5e-6
    fault_steps: int = 4

    def __post_init__(self) -> None:
        def bad(name: str, value: Any, rule: str) -> ValueError:
            return ValueError(f"EstimatorParams.{name} must be {rule}, got {value!r}")

        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("valve_tau_range_s", "valve_full_stroke_range_s"):
                top = 0.1 if f.name == "valve_tau_range_s" else 1.0
                if not isinstance(value, (tuple, list)) or len(value) != 2:
                    raise bad(f.name, value, f"a (low, high) pair within [0, {top:g}] s")
                lo, hi = (float(x) for x in value)
                if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi <= top):
                    raise bad(f.name, value, f"a (low, high) pair with 0 <= low <= high <= {top:g} s")
                object.__setattr__(self, f.name, (lo, hi))
                continue
            if f.name in ("valve_max_dead_steps", "fault_steps"):
                lo, hi = (0, 10) if f.name == "valve_max_dead_steps" else (1, 100)
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
                    raise bad(f.name, value, f"an integer in [{lo}, {hi}]")
                object.__setattr__(self, f.name, int(value))
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise bad(f.name, value, "a number")
            value = float(value)
            if not math.isfinite(value):
                raise bad(f.name, value, "finite")
            object.__setattr__(self, f.name, value)
        ranges = {
            "accel_filter_tau_s": (0.0, 0.1, "in [0, 0.1] s"),
            "mass_walk_rel_std": (0.0, 1.0, "in [0, 1]"),
            "decel_walk_std_m_s2": (0.0, 1e4, "in [0, 1e4] m/s^2"),
            "gas_process_rel_std": (0.0, 1.0, "in [0, 1]"),
            "transient_velocity_walk_m_s2": (0.0, 1e4, "in [0, 1e4] m/s^2"),
        }
        for name in (f.name for f in fields(self)):
            if name.startswith(("noise_std_", "bias_", "quant_")) and getattr(self, name) < 0.0:
                raise bad(name, getattr(self, name), ">= 0 (SI units)")
        for name, (lo, hi, rule) in ranges.items():
            if not lo <= getattr(self, name) <= hi:
                raise bad(name, getattr(self, name), rule)
        if not 0.0 < self.prior_mass_kg <= 1000.0:
            raise bad("prior_mass_kg", self.prior_mass_kg, "in (0, 1000] kg")
        if not 0.0 < self.prior_mass_rel_std <= 10.0:
            raise bad("prior_mass_rel_std", self.prior_mass_rel_std, "in (0, 10]")
        if not self.change_gate > 0.0:
            raise bad("change_gate", self.change_gate, "> 0")
        if not self.fault_threshold_m2 > 0.0:
            raise bad("fault_threshold_m2", self.fault_threshold_m2, "> 0 m^2")

    @classmethod
    def from_realism(cls, realism: Any, **overrides: Any) -> EstimatorParams:
        """The nominal values documented by a realism profile (name, dict or ``RealismParams``), not a draw.

        Noise: the profile's std times the RMS of its noise-scale range (so the ensemble's innovations match the
        filter's covariance); biases: the profile's bounds; lags: the ranges' midpoints (the valve lag: its
        whole range, the candidates, and so the rate's); the dead time: the range's upper end.
        """
        from impact_gym.realism import RealismParams

        rp = RealismParams.from_any(realism)
        lo, hi = rp.noise_scale
        rms_scale = math.sqrt((lo * lo + lo * hi + hi * hi) / 3.0)  # sqrt(E[s^2]) for s ~ U(lo, hi)
        std, bias, quant = rp.noise_std, rp.bias, rp.quantization
        # OBS_FIELDS order: u, v, a, p_top, p_bottom, T_top, T_bottom, A_v, t
        values: dict[str, Any] = {
            "noise_std_u": std[0] * rms_scale, "noise_std_v": std[1] * rms_scale, "noise_std_a": std[2] * rms_scale,
            "noise_std_p": max(std[3], std[4]) * rms_scale, "noise_std_t": max(std[5], std[6]) * rms_scale,
            "noise_std_area": std[7] * rms_scale,
            "bias_u": bias[0], "bias_v": bias[1], "bias_a": bias[2], "bias_p": max(bias[3], bias[4]),
            "bias_t": max(bias[5], bias[6]),
            "quant_u": quant[0], "quant_v": quant[1], "quant_a": quant[2], "quant_p": max(quant[3], quant[4]),
            "quant_t": max(quant[5], quant[6]),
            "accel_filter_tau_s": 0.5 * sum(rp.accel_filter_tau_s),
            "valve_tau_range_s": rp.valve_tau_s,
            "valve_full_stroke_range_s": rp.valve_full_stroke_time_s,
            "valve_max_dead_steps": min(rp.valve_dead_steps[1], 10),
        }
        values.update(overrides)
        return cls(**values)

    def measurement_variances(self) -> np.ndarray:
        """Per-channel measurement variances (u, v, a, p, T, A_v) [SI^2]: noise, floored, plus quantisation."""
        std = (self.noise_std_u, self.noise_std_v, self.noise_std_a, self.noise_std_p, self.noise_std_t,
               self.noise_std_area)
        quant = (self.quant_u, self.quant_v, self.quant_a, self.quant_p, self.quant_t, 0.0)
        return np.array([max(s, f) ** 2 + q * q / 12.0 for s, f, q in zip(std, NOISE_FLOOR, quant, strict=True)])

    def bias_variances(self) -> np.ndarray:
        """Prior variances of the biases (u, v, a, p, T) [SI^2]: uniform in [-b, b] has variance b^2 / 3."""
        return np.array([b * b / 3.0 for b in (self.bias_u, self.bias_v, self.bias_a, self.bias_p, self.bias_t)])
