"""The objective: deviation from the actually optimal force path (paper Eqs. 27-30), as a reward.

Per control step of length ``dt``

    r_track = -(dt / T_ref) * mean over the step of min(((F_abs - F_opt) / F_ref)^2, cap^2)

with ``F_abs = F_p + F_dist`` (Eq. 28) and ``F_opt = M_I v^2 / (2 (d - u)) + F_c + F_ext`` (Eq. 29) on the true
state, ``F_ref = E_imp / d`` the scenario's ideal constant force (kinetic energy over stroke) and
``T_ref = d / v_I0`` its time scale. Normalising by ``F_ref`` and ``T_ref`` makes returns compare across
scenarios and control periods: the tracking return approximates ``-integral(e^2 dt) / T_ref``.

Bounded per step: ``F_opt`` grows without bound as ``d - u`` goes to zero off the optimal path, so the
normalised error is clipped at ``error_cap`` (10 F_ref by default, far above any error a sane controller
makes) and ``d - u`` is floored at the stroke-end margin; ``|r_track| <= cap^2 dt / T_ref``.

At the end of an episode (terminated or truncated):

- ``r_bottom = -bottom_out_penalty`` if the piston reached the stroke end with more than
  ``BOTTOM_OUT_ENERGY_FRACTION`` (2 %) of the impact energy left as kinetic energy,
- ``r_residual = -residual_energy_weight * E_kin / E_imp``, the kinetic energy not absorbed,

so no policy wins by opening the valve wide (the force would be low, and the object not stopped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOTTOM_OUT_ENERGY_FRACTION = 0.02


@dataclass(frozen=True)
class RewardParams:
    """Weights of the reward (dimensionless)."""

    error_cap: float = 10.0
    bottom_out_penalty: float = 5.0
    residual_energy_weight: float = 5.0

    def __post_init__(self) -> None:
        if not self.error_cap > 0.0:
            raise ValueError(f"reward.error_cap must be > 0, got {self.error_cap!r}")
        for name in ("bottom_out_penalty", "residual_energy_weight"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"reward.{name} must be >= 0, got {getattr(self, name)!r}")


def reference_force_n(impact_energy_j: float, stroke_m: float) -> float:
    """F_ref = E_imp / d [N]: the ideal rectangular force (not reachable, the force starts at zero)."""
    return impact_energy_j / stroke_m


def reference_time_s(stroke_m: float, velocity_m_s: float) -> float:
    """T_ref = d / v_I0 [s]."""
    return stroke_m / velocity_m_s


def tracking_reward(mean_sq_error, dt_s, t_ref_s):
    """r_track from the step's mean clipped squared normalised error (floats or arrays)."""
    return -np.asarray(mean_sq_error) * (dt_s / np.asarray(t_ref_s))


def terminal_reward(bottomed_out, residual_energy_j, impact_energy_j, params: RewardParams = RewardParams()):
    """(r_bottom, r_residual) at the end of an episode (floats or arrays)."""
    r_bottom = -params.bottom_out_penalty * np.asarray(bottomed_out, dtype=np.float64)
    r_residual = -params.residual_energy_weight * np.asarray(residual_energy_j) / np.asarray(impact_energy_j)
    return r_bottom, r_residual


def is_bottomed_out(reached_end, kinetic_energy_j, impact_energy_j):
    """The piston reached the stroke end with more than 2 % of the impact energy left."""
    return np.logical_and(
        np.asarray(reached_end, dtype=bool),
        np.asarray(kinetic_energy_j) > BOTTOM_OUT_ENERGY_FRACTION * np.asarray(impact_energy_j),
    )
