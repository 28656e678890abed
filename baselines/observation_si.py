"""Raw observations in SI units as one float64 array (the compiled controllers' fast path; no dict per step)."""

from __future__ import annotations

import numpy as np

from impact_gym.observation import N_OBS, OBS_SCALES


def observation_si(observation: np.ndarray) -> np.ndarray:
    """``(9,)`` or ``(n, 9)`` float32 observations to float64 SI values (``decode_observation`` without the dict)."""
    obs = np.asarray(observation, dtype=np.float64)
    if obs.shape[-1] != N_OBS:
        raise ValueError(f"observation must have {N_OBS} entries in its last axis, got shape {obs.shape}")
    return obs * OBS_SCALES
