"""The kinds of the realism fields and their validation: ranges, integer ranges, per-channel values, probabilities.

Every check raises a ``ValueError`` naming the field (``realism.<name>``) and the accepted values
(``impact_gym.realism``: the table of fields).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .observation import N_OBS, OBS_FIELDS

Range = tuple[float, float]
IntRange = tuple[int, int]
Channels = tuple[float, ...]

# Accepted values of the range fields: (low, high, unit) and the integer ones.
RANGE_FIELDS: dict[str, tuple[float, float, str]] = {
    "noise_scale": (0.0, 10.0, ""),
    "accel_filter_tau_s": (0.0, 0.1, " s"),
    "valve_tau_s": (0.0, 0.1, " s"),
    "valve_full_stroke_time_s": (0.0, 1.0, " s"),
    "valve_min_opening_frac": (0.0, 1.0, " (fraction of A_max)"),
    "leak_area_m2": (0.0, 1e-4, " m^2"),
    "fault_time_s": (0.0, 10.0, " s"),
    "fault_max_opening_frac": (0.0, 1.0, " (fraction of A_max)"),
}
INT_RANGE_FIELDS: dict[str, tuple[int, int]] = {"sensor_delay_steps": (0, 100), "valve_dead_steps": (0, 100)}
CHANNEL_FIELDS = ("noise_std", "bias", "quantization")
PROBABILITY_FIELDS = ("p_valve_stuck", "p_valve_reduced")


def check_number(owner: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{owner} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{owner} must be finite, got {value!r}")
    return value


def check_range(name: str, value: Any) -> Range:
    lo_ok, hi_ok, unit = RANGE_FIELDS[name]
    accepted = f"a number or a (low, high) pair within [{lo_ok:g}, {hi_ok:g}]{unit}"
    pair = (value, value) if not isinstance(value, (tuple, list, np.ndarray)) else tuple(value)
    if len(pair) != 2:
        raise ValueError(f"realism.{name} must be {accepted}, got {value!r}")
    lo, hi = (check_number(f"realism.{name}", v) for v in pair)
    if not (lo_ok <= lo <= hi <= hi_ok):
        raise ValueError(f"realism.{name} must be {accepted} with low <= high, got {value!r}")
    return (lo, hi)


def check_int_range(name: str, value: Any) -> IntRange:
    lo_ok, hi_ok = INT_RANGE_FIELDS[name]
    accepted = f"an integer or a (low, high) pair of integers within [{lo_ok}, {hi_ok}] control periods"
    pair = (value, value) if not isinstance(value, (tuple, list, np.ndarray)) else tuple(value)
    if len(pair) != 2:
        raise ValueError(f"realism.{name} must be {accepted}, got {value!r}")
    out = []
    for v in pair:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"realism.{name} must be {accepted}, got {value!r}")
        out.append(int(v))
    lo, hi = out
    if not (lo_ok <= lo <= hi <= hi_ok):
        raise ValueError(f"realism.{name} must be {accepted} with low <= high, got {value!r}")
    return (lo, hi)


def check_channels(name: str, value: Any) -> Channels:
    accepted = f"{N_OBS} numbers >= 0 (SI units, OBS_FIELDS order) or a dict keyed by {list(OBS_FIELDS)}"
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(OBS_FIELDS))
        if unknown:
            raise ValueError(f"realism.{name}: unknown channel(s) {unknown}; channels are {list(OBS_FIELDS)}")
        value = tuple(value.get(c, 0.0) for c in OBS_FIELDS)
    if not isinstance(value, (tuple, list, np.ndarray)) or len(value) != N_OBS:
        raise ValueError(f"realism.{name} must be {accepted}, got {value!r}")
    out = tuple(check_number(f"realism.{name}[{OBS_FIELDS[j]}]", v) for j, v in enumerate(value))
    for j, v in enumerate(out):
        if v < 0.0:
            raise ValueError(f"realism.{name}[{OBS_FIELDS[j]}] must be >= 0, got {v!r} (accepted: {accepted})")
    return out
