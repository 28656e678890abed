"""The objective: deviation from the actually optimal force path (paper Eqs. 27-30), as a reward.

Per control step of length ``dt``

    r_track = -(dt / T_ref) * mean over the step of min(((F_abs - F_opt) / F_ref)^2, cap^2)

with ``F_abs = F_p + F_dist`` (Eq. 28) and ``F_opt = M_I v^2 / (2 (d - u)) + F_c + F_ext`` (Eq. 29) on the true
state, ``F_ref = E_imp / d`` the scenario's ideal constant force (kinetic energy over stroke) and
``T_ref = d / v_I0`` its time scale. Normalising by ``F_ref`` and ``T_ref`` makes returns compare across
scenarios and control periods: the tracking return approximates ``-integral(e^2 dt) / T_ref``.

Bounded per step: ``F_opt`` grows without bound as ``d - u`` goes to zero off the optimal path, so the
normalised error is clipped at ``error_cap`` (10 F_ref by default, far above any error a sane controller
makes) and ``d - u`` (``d`` the end stop's face) is floored at 1e-3 of the stop's thickness;
``|r_track| <= cap^2 dt / T_ref``.

At the end of an episode (terminated or truncated):

- ``r_bottom = -bottom_out_penalty`` if the objects reached the end stop with more than
  ``BOTTOM_OUT_ENERGY_FRACTION`` (2 %) of the impact energy as kinetic energy,
- ``r_residual = -residual_energy_weight * E_kin / E_imp``, the kinetic energy not absorbed,

so no policy wins by opening the valve wide (the force would be low, and the object not stopped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

BOTTOM_OUT_ENERGY_FRACTION = 0.02


@dataclass(frozen=True)
class RewardParams:
    """Weights of the reward (dimensionless)."""

    error_cap: float = 10.0
    bottom_out_penalty: float = 5.0
    residual_energy_weight: float = 5.0

    def __post_init__(self) -> None:
        if not 0.0 < self.error_cap < math.inf:
            raise ValueError(f"reward.error_cap must be finite and > 0, got {self.error_cap!r}")
        for name in ("bottom_out_penalty", "residual_energy_weight"):
            if not 0.0 <= getattr(self, name) < math.inf:
                raise ValueError(f"reward.{name} must be finite and >= 0, got {getattr(self, name)!r}")


def reference_force_n(impact_energy_j: float, stroke_m: float) -> float:
    """F_ref = E_imp / d [N]: the ideal rectangular force (not reachable, the force starts at zero)."""
    return impact_energy_j / stroke_m


def reference_time_s(stroke_m: float, velocity_m_s: float) -> float:
    """T_ref = d / v_I0 [s]."""
    return stroke_m / velocity_m_s


# The reward's pure functions, compiled so that the simulator's batch loop (``absorber_batch._post_step``) calls
# them per row; they are as callable from Python, e.g. by a harness re-scoring a trace. The squared tracking
# error itself, clipped at ``error_cap`` and averaged over the sub-steps, comes from the kernel (``O_ERR2_MEAN``).


@njit(cache=True, inline="always")
def tracking_reward(mean_sq_error: float, dt_s: float, t_ref_s: float) -> float:
    """r_track = -(dt / T_ref) * the step's mean clipped squared normalised error."""
    return -mean_sq_error * dt_s / t_ref_s


@njit(cache=True, inline="always")
def is_bottomed_out(stop_arrival_energy_j: float, crushed: bool, kinetic_energy_j: float,
                    impact_energy_j: float) -> bool:
    """The objects reached the end stop with more than 2 % of the impact energy (``stop_arrival_energy_j``, the
    largest kinetic energy at an arrival, < 0 if none), or crushed it (or hit the top end) with that much left."""
    limit = BOTTOM_OUT_ENERGY_FRACTION * impact_energy_j
    return stop_arrival_energy_j > limit or (crushed and kinetic_energy_j > limit)


@njit(cache=True, inline="always")
def end_rewards(
    done: bool,
    bottomed_out: bool,
    kinetic_energy_j: float,
    impact_energy_j: float,
    bottom_out_penalty: float,
    residual_energy_weight: float,
) -> tuple[float, float]:
    """(r_bottom, r_residual) of a step: both 0 unless the episode ends with it."""
    if not done:
        return 0.0, 0.0
    r_bottom = -bottom_out_penalty if bottomed_out else 0.0
    return r_bottom, -residual_energy_weight * kinetic_energy_j / impact_energy_j
