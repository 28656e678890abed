"""Agent-side valve actions: the policy moves the valve, scales the hold opening or corrects EPPC.

Optional action maps, each part of the agent's pipeline like its observation features (the env and its
action space are unchanged; ``impact_gym.agents.policy`` applies the same map at evaluation). The policy's action ``b``
in
[-1, 1] becomes the env action of the opening:

- ``valve_increment = s`` (a fraction of ``A_max`` per control step): ``clip(A_prev / A_max + s b, 0, 1)``,
  where ``A_prev`` is the opening of the last step, read from the observation (channel 7). Holding a constant
  force needs a smoothly varying opening; as increments, that is a small, nearly constant action with feedback
  around it, which an MLP policy learns more precisely than the absolute opening.
- ``valve_action = "hold"``: piecewise linear through the opening ``A_hold`` that holds the pneumatic force
  where it is (``impact_gym.agents.features.hold_area``, from the sensors and the nominal gas model, in [0, A_max]):
  ``b <= 0`` closes the valve, ``b`` in [0, 1/2] gives ``2 b A_hold`` (from closed to holding), ``b`` in
  [1/2, 1] gives ``A_hold + (2 b - 1) (A_max - A_hold)`` (from holding to fully open). Since the force rate is
  linear in the flow, ``1 - 2b`` on the lower half is the force rate as a fraction of the closed valve's: the
  policy learns when to build, hold or release force, not the gas dynamics' inverse. Closing is a half space,
  not the edge of the action range: at first contact the pressures are equal and ``A_hold`` is ``A_max``, so a
  map with a closed valve only at ``b = -1`` would dump the force that must build. Where ``A_hold`` is clipped
  to ``A_max`` (holding needs more than the valve has), the upper half opens no further and the rate reading of
  ``b`` holds only below ``A_max``.
- ``valve_action = "rate"``: ``b`` sets the rate of the pneumatic force on the scale of the force itself,
  ``dF_p/dt = (1 - 2 b) F_s / tau`` for ``b >= 0`` with ``F_s = max(F_p, F*, 100 N)`` (``F*`` the Eq. 37
  target of ``impact_gym.agents.features``) and ``tau = RATE_TIME_S``; ``b`` from 0 to -1 raises the rate on to the
  closed
  valve's ``R_c = kappa A^2 v (p2 / V2 + p1 / V1)``, so ``b = -1`` always closes. In the gas model the rate is
  linear in the opening, ``dF_p/dt = R_c (1 - A / A_hold)``, which gives the opening. Unlike the "hold" map,
  whose unit of ``b`` is a fraction of ``R_c``, the sensitivity does not grow as the bottom chamber shrinks
  (``R_c`` grows as ``1 / V2`` towards the stroke end). Without a rate to scale (the piston not moving into the
  absorber, the top chamber upstream) it falls back to the "hold" map.
- ``valve_action = "eppc-residual"``: a learned correction of EPPC (residual policy learning, Silver et al.
  2018; Johannink et al. 2019). ``impact_gym.baselines.eppc.EPPC`` (its defaults, the agent's nominal absorber and
  control
  period) decides from the same observation, and the policy adds to its opening as a fraction of ``A_max``:
  ``clip(A_eppc / A_max + b, 0, 1)``. ``b = 0`` is EPPC itself, ``b = -1`` always closes and ``b = 1`` always
  opens, so the agent has the valve's full range; it starts as EPPC (SB3's policy head starts near 0) and
  learns where EPPC's identification misleads it (the bounce of a second object, ``impact_gym.baselines.eppc``). EPPC is
  a prior model here, not the simulator: it sees the observation only.
- ``valve_action = "eppc-robust-residual"``: the same on ``eppc-robust`` (EPPC on the state estimator), in
  valve-area space: ``clip(A_prior / A_max + b, 0, 1)``. The prior keeps a state per episode, so this map
  lives in ``impact_gym.agents.robust_prior`` (``RobustPriorVec``) with the ``eppc-robust`` feature set.
- ``valve_action = "eppc-robust-bounded-residual"``: the same on ``eppc-robust`` with its fail-safe opening bound,
  the corrected command kept under the bound too (``impact_gym.agents.robust_prior``).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from impact_gym.action import fraction_to_action
from impact_gym.config import DEFAULT_CONTROL_PERIOD_S
from impact_gym.observation import N_OBS, OBS_SCALES, observation_to_si
from impact_gym.physics.params import AbsorberParams

from .features import absorber_features, chamber_volumes_at, eppc_opening, hold_area

VALVE_CHANNEL = 7
VALVE_ACTIONS = ("absolute", "hold", "rate", "eppc-residual", "eppc-robust-residual", "eppc-robust-bounded-residual")
#: Time scale of the "rate" map [s]: b = 0 changes the force by its own size in this time. 5 ms puts b = 0 near
#: the closed valve's rate in mid-stroke of the nominal case (R_c = 1.4e5 N/s at 809 N, 12 ms).
RATE_TIME_S = 5e-3
RATE_FORCE_FLOOR_N = 100.0


def check_valve_action(valve_action: str) -> str:
    if valve_action not in VALVE_ACTIONS:
        raise ValueError(f"valve_action must be one of {list(VALVE_ACTIONS)}, got {valve_action!r}")
    return valve_action


def _hold_frac(b: np.ndarray, hold: np.ndarray, valve_area_max_m2: float) -> np.ndarray:
    """The "hold" map as a fraction of ``A_max``, from clipped actions ``(n,)`` and hold openings [m^2] ``(n,)``."""
    hold_frac = np.clip(hold / valve_area_max_m2, 0.0, 1.0)
    return np.where(b <= 0.5, 2.0 * np.maximum(b, 0.0) * hold_frac, hold_frac + (2.0 * b - 1.0) * (1.0 - hold_frac))


def hold_relative_action(b: np.ndarray, raw_obs: np.ndarray, absorber: AbsorberParams) -> np.ndarray:
    """Policy actions ``(n, 1)`` and the raw observations ``(n, 9)`` they answer to -> env actions ``(n, 1)``."""
    si = observation_to_si(np.asarray(raw_obs).reshape(-1, N_OBS))
    hold = hold_area(si, absorber)
    b = np.clip(np.asarray(b, dtype=np.float64).reshape(len(hold)), -1.0, 1.0)
    frac = _hold_frac(b, hold, absorber.valve_area_max_m2)
    return fraction_to_action(frac).astype(np.float32).reshape(-1, 1)


def rate_action(b: np.ndarray, raw_obs: np.ndarray, absorber: AbsorberParams) -> np.ndarray:
    """Policy actions ``(n, 1)`` and the raw observations ``(n, 9)`` they answer to -> env actions ``(n, 1)``
    (the "rate" map of the module docstring)."""
    raw = np.asarray(raw_obs, dtype=np.float64).reshape(-1, N_OBS)
    si = observation_to_si(raw)
    hold = hold_area(si, absorber)
    b = np.clip(np.asarray(b, dtype=np.float64).reshape(len(hold)), -1.0, 1.0)
    feats = absorber_features(raw.astype(np.float32), absorber).astype(np.float64)
    f_p, target = feats[:, 9] * 1e3, feats[:, 12] * 1e3  # [N], columns of the basic set (module table there)
    u, v, p1, p2 = si[:, 0], si[:, 1], si[:, 3], si[:, 4]
    area = absorber.piston_area_m2
    vol1, vol2 = chamber_volumes_at(u, absorber)
    r_closed = absorber.kappa * area * area * v * (p2 / vol2 + p1 / vol1)  # [N/s]
    scale = np.maximum(np.maximum(f_p, target), RATE_FORCE_FLOOR_N) / RATE_TIME_S
    rate = np.where(b >= 0.0, (1.0 - 2.0 * b) * scale, scale - b * np.maximum(r_closed - scale, 0.0))
    a_max = absorber.valve_area_max_m2
    ok = (v > 0.0) & (hold > 0.0) & (r_closed > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.clip(hold * (1.0 - rate / np.where(ok, r_closed, 1.0)) / a_max, 0.0, 1.0)
    frac = np.where(ok, frac, _hold_frac(b, hold, a_max))
    return fraction_to_action(frac).astype(np.float32).reshape(-1, 1)


def eppc_residual_action(b: np.ndarray, raw_obs: np.ndarray, absorber: AbsorberParams,
                         control_period_s: float = DEFAULT_CONTROL_PERIOD_S) -> np.ndarray:
    """Policy actions ``(n, 1)`` and the raw observations ``(n, 9)`` they answer to -> env actions ``(n, 1)``
    (the "eppc-residual" map of the module docstring)."""
    base = eppc_opening(raw_obs, absorber, control_period_s)
    b = np.clip(np.asarray(b, dtype=np.float64).reshape(len(base)), -1.0, 1.0)
    frac = np.clip(base + b, 0.0, 1.0)
    return fraction_to_action(frac).astype(np.float32).reshape(-1, 1)


def _instantaneous(valve_map):
    """A map of the observation alone, with the maps' common signature (the control period unused)."""

    def mapped(b: np.ndarray, raw_obs: np.ndarray, absorber: AbsorberParams,
               control_period_s: float = DEFAULT_CONTROL_PERIOD_S) -> np.ndarray:
        return valve_map(b, raw_obs, absorber)

    return mapped


#: ``valve_action`` -> ``map(b, raw_obs, absorber, control_period_s)`` (module docstring).
VALVE_MAPS = {"hold": _instantaneous(hold_relative_action), "rate": _instantaneous(rate_action),
              "eppc-residual": eppc_residual_action}


def absolute_action(increment: np.ndarray, raw_obs: np.ndarray, valve_area_max_m2: float,
                    step_frac: float) -> np.ndarray:
    """Policy increments ``(n, 1)`` and the raw observations ``(n, 9)`` they answer to -> env actions ``(n, 1)``."""
    prev = np.asarray(raw_obs, dtype=np.float64)[:, VALVE_CHANNEL] * OBS_SCALES[VALVE_CHANNEL] / valve_area_max_m2
    b = np.clip(np.asarray(increment, dtype=np.float64).reshape(len(prev)), -1.0, 1.0)
    frac = np.clip(prev + step_frac * b, 0.0, 1.0)
    return fraction_to_action(frac).astype(np.float32).reshape(-1, 1)


class VecIncrementalValve(VecEnvWrapper):
    """SB3 vec-env wrapper turning increments into openings; must sit directly on the raw observations."""

    def __init__(self, venv, valve_area_max_m2: float, step_frac: float) -> None:
        if not 0.0 < step_frac <= 2.0:
            raise ValueError(f"valve_increment must be in (0, 2] (fraction of A_max per step), got {step_frac!r}")
        super().__init__(venv)
        self.valve_area_max_m2, self.step_frac = valve_area_max_m2, step_frac
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(absolute_action(actions, self._obs, self.valve_area_max_m2, self.step_frac))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs  # for finished envs this is already the next episode's first observation (valve closed)
        return obs, rewards, dones, infos


class VecValveMap(VecEnvWrapper):
    """SB3 vec-env wrapper applying a ``VALVE_MAPS`` map to the policy's actions; must sit directly on the raw
    observations."""

    def __init__(self, venv, absorber: AbsorberParams, valve_action: str,
                 control_period_s: float = DEFAULT_CONTROL_PERIOD_S) -> None:
        if valve_action not in VALVE_MAPS:
            raise ValueError(f"valve_action must be one of {sorted(VALVE_MAPS)} here, got {valve_action!r}")
        super().__init__(venv)
        self.absorber = absorber
        self.control_period_s = float(control_period_s)
        self._map = VALVE_MAPS[valve_action]
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self._map(actions, self._obs, self.absorber, self.control_period_s))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs  # for finished envs this is already the next episode's first observation
        return obs, rewards, dones, infos
