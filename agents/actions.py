"""Agent-side valve actions: the policy moves the valve, or scales the hold opening, instead of placing it.

Two optional action maps, each part of the agent's pipeline like its observation features (the env and its
action space are unchanged; ``agents.policy`` applies the same map at evaluation). The policy's action ``b`` in
[-1, 1] becomes the env action of the opening:

- ``valve_increment = s`` (a fraction of ``A_max`` per control step): ``clip(A_prev / A_max + s b, 0, 1)``,
  where ``A_prev`` is the opening of the last step, read from the observation (channel 7). Holding a constant
  force needs a smoothly varying opening; as increments, that is a small, nearly constant action with feedback
  around it, which an MLP policy learns more precisely than the absolute opening.
- ``valve_action = "hold"``: piecewise linear through the opening ``A_hold`` that holds the pneumatic force
  where it is (``agents.features.hold_area``, from the sensors and the nominal gas model, in [0, A_max]):
  ``b <= 0`` closes the valve, ``b`` in [0, 1/2] gives ``2 b A_hold`` (from closed to holding), ``b`` in
  [1/2, 1] gives ``A_hold + (2 b - 1) (A_max - A_hold)`` (from holding to fully open). Since the force rate is
  linear in the flow, ``1 - 2b`` on the lower half is the force rate as a fraction of the closed valve's: the
  policy learns when to build, hold or release force, not the gas dynamics' inverse. Closing is a half space,
  not the edge of the action range: at first contact the pressures are equal and ``A_hold`` is ``A_max``, so a
  map with a closed valve only at ``b = -1`` would dump the force that must build.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from impact_gym.observation import OBS_SCALES
from impact_gym.physics.params import AbsorberParams

from .features import hold_area

VALVE_CHANNEL = 7
VALVE_ACTIONS = ("absolute", "hold")


def check_valve_action(valve_action: str) -> str:
    if valve_action not in VALVE_ACTIONS:
        raise ValueError(f"valve_action must be one of {list(VALVE_ACTIONS)}, got {valve_action!r}")
    return valve_action


def hold_relative_action(b: np.ndarray, raw_obs: np.ndarray, absorber: AbsorberParams) -> np.ndarray:
    """Policy actions ``(n, 1)`` and the raw observations ``(n, 9)`` they answer to -> env actions ``(n, 1)``."""
    si = np.asarray(raw_obs, dtype=np.float64) * OBS_SCALES
    hold = hold_area(si, absorber)
    b = np.clip(np.asarray(b, dtype=np.float64).reshape(len(hold)), -1.0, 1.0)
    hold_frac = np.clip(hold / absorber.valve_area_max_m2, 0.0, 1.0)
    frac = np.where(b <= 0.5, 2.0 * np.maximum(b, 0.0) * hold_frac, hold_frac + (2.0 * b - 1.0) * (1.0 - hold_frac))
    return (2.0 * frac - 1.0).astype(np.float32).reshape(-1, 1)


def absolute_action(increment: np.ndarray, raw_obs: np.ndarray, valve_area_max_m2: float,
                    step_frac: float) -> np.ndarray:
    """Policy increments ``(n, 1)`` and the raw observations ``(n, 9)`` they answer to -> env actions ``(n, 1)``."""
    prev = np.asarray(raw_obs, dtype=np.float64)[:, VALVE_CHANNEL] * OBS_SCALES[VALVE_CHANNEL] / valve_area_max_m2
    b = np.clip(np.asarray(increment, dtype=np.float64).reshape(len(prev)), -1.0, 1.0)
    frac = np.clip(prev + step_frac * b, 0.0, 1.0)
    return (2.0 * frac - 1.0).astype(np.float32).reshape(-1, 1)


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


class VecHoldRelativeValve(VecEnvWrapper):
    """SB3 vec-env wrapper turning hold-relative actions into openings; must sit directly on the raw observations."""

    def __init__(self, venv, absorber: AbsorberParams) -> None:
        super().__init__(venv)
        self.absorber = absorber
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(hold_relative_action(actions, self._obs, self.absorber))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs  # for finished envs this is already the next episode's first observation
        return obs, rewards, dones, infos
