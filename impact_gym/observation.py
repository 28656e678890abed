"""The sensor model: what a real absorber measures, on fixed scales, and its inverse.

| index | field                | SI unit | scale      | space bounds (scaled) |
|-------|----------------------|---------|------------|-----------------------|
| 0     | displacement_m       | m       | 0.1 m      | [-10, 10]             |
| 1     | velocity_m_s         | m/s     | 10 m/s     | [-10, 10]             |
| 2     | acceleration_m_s2    | m/s^2   | 1000 m/s^2 | [-1000, 1000]         |
| 3     | pressure_top_pa      | Pa      | 1 MPa      | [0, 1000]             |
| 4     | pressure_bottom_pa   | Pa      | 1 MPa      | [0, 1000]             |
| 5     | temperature_top_k    | K       | 300 K      | [0, 100]              |
| 6     | temperature_bottom_k | K       | 300 K      | [0, 100]              |
| 7     | valve_area_m2        | m^2     | 1e-5 m^2   | [0, 100]              |
| 8     | time_s               | s       | 0.1 s      | [0, 1000]             |

Displacement, velocity and acceleration are those of object I (the piston), positive into the absorber;
pressures and temperatures are the top (expanding) and bottom (compressed) chambers'; the valve area is
the opening applied during the last control step; time runs from the first contact. The scales are fixed
(not tied to one absorber) so ``decode_observation`` needs nothing but the observation. Values beyond the
space bounds (far outside any physical state of the absorber) saturate at them. The impacting masses and
the disturbance forces are never observed: controllers must infer them.

These are ideal sensors. With the env's ``realism`` option the observation is degraded by ``sensors.py``
(noise, bias, quantisation, sampling delay, accelerometer low-pass) and entry 7 is the valve's actual
(mean) opening over the last step as the valve model (``valve.py``) applied it; the scales are unchanged.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from numba import njit

OBS_FIELDS: tuple[str, ...] = (
    "displacement_m",
    "velocity_m_s",
    "acceleration_m_s2",
    "pressure_top_pa",
    "pressure_bottom_pa",
    "temperature_top_k",
    "temperature_bottom_k",
    "valve_area_m2",
    "time_s",
)
OBS_SCALES = np.array([0.1, 10.0, 1000.0, 1e6, 1e6, 300.0, 300.0, 1e-5, 0.1])
OBS_LOW = np.array([-10.0, -10.0, -1000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
OBS_HIGH = np.array([10.0, 10.0, 1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0, 1000.0], dtype=np.float32)
N_OBS = len(OBS_FIELDS)


def observation_space() -> spaces.Box:
    """The single-env observation space: float32, bounds of the module table."""
    return spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)


_SCALES = OBS_SCALES.copy()
_LOW = OBS_LOW.astype(np.float64)
_HIGH = OBS_HIGH.astype(np.float64)


@njit(cache=True, inline="always")
def encode_value(j: int, x_si: float) -> float:
    """Channel ``j``'s SI value on its fixed scale, saturated at the space bounds: the one encoding of the
    observation (the simulator's ideal sensors, the realism sensors and ``encode_observation`` all use it)."""
    return min(max(x_si / _SCALES[j], _LOW[j]), _HIGH[j])


@njit(cache=True)
def _encode_rows(values: np.ndarray, obs: np.ndarray) -> None:
    for i in range(values.shape[0]):
        for j in range(N_OBS):
            obs[i, j] = encode_value(j, values[i, j])


def encode_observation(values_si: np.ndarray) -> np.ndarray:
    """SI values (``(..., 9)`` in ``OBS_FIELDS`` order, float64) to float32 observations on the fixed scales."""
    arr = np.asarray(values_si, dtype=np.float64)
    if arr.shape[-1:] != (N_OBS,):
        raise ValueError(f"values must have {N_OBS} entries in their last axis, got shape {arr.shape}")
    flat = np.ascontiguousarray(arr.reshape(-1, N_OBS))
    out = np.empty(flat.shape, dtype=np.float32)
    _encode_rows(flat, out)
    return out.reshape(arr.shape)


def observation_to_si(obs: np.ndarray) -> np.ndarray:
    """Observations ``(..., 9)`` back to float64 SI values in ``OBS_FIELDS`` order (the inverse of the scales)."""
    arr = np.asarray(obs, dtype=np.float64)
    if arr.shape[-1] != N_OBS:
        raise ValueError(f"observation must have {N_OBS} entries in its last axis, got shape {arr.shape}")
    return arr * OBS_SCALES


def decode_observation(obs: np.ndarray) -> dict[str, np.ndarray | float]:
    """The observation back in SI units, keyed by ``OBS_FIELDS`` (floats for one observation, arrays for a batch).

    Works on a single observation of shape ``(9,)`` or a batch ``(n, 9)``.
    """
    si = observation_to_si(obs)
    if si.ndim == 1:
        return {name: float(si[i]) for i, name in enumerate(OBS_FIELDS)}
    return {name: si[..., i] for i, name in enumerate(OBS_FIELDS)}
