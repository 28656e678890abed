"""The ``eppc-robust-residual`` valve map: a learned correction of the robust scripted controller ``eppc-robust``.

``impact_gym.baselines.eppc_robust.EPPCRobust`` (EPPC on the state estimator, with the valve's lag, rate and
faults compensated) is the prior: per sub-env it keeps an estimator, updated once per decision from the
measured observation and restarted with the episode, tuned (``EstimatorParams.from_realism``) to the
*documented* nominal values of the episode's realism profile, never to its draws: what ``eppc-robust`` is
given when the harness builds it for a track's env. Two maps:

- ``eppc-robust-residual``: the prior without ``eppc-robust``'s fail-safe opening bound (``failsafe_until_s=0``;
  the checkpoints trained before the bound existed keep the prior they were trained on). The policy's output
  ``b`` in [-1, 1] is added to the prior's command in valve-area space, ``A = clip(A_prior + b A_max, 0,
  A_max)``: ``b = 0`` is ``eppc-robust`` (its bound off) to the bit, ``b = -1`` always closes, ``b = 1`` opens.
- ``eppc-robust-bounded-residual``: the prior with the bound, as ``EPPCRobust.from_env`` builds it (on the
  profile's documented stuck-valve window, ``stuck_window_s``), and the corrected command kept under the bound
  in force at that decision too (``EPPCRobust.cap_correction``, refreshed for the corrected command when due):
  the correction cannot open where a valve sticking now would no longer stop the object. ``b = 0`` is
  ``eppc-robust`` as the harness builds it, to the bit.

Both are tested in ``tests/test_robust_prior.py``. The command actually sent is written back into the
estimator's command history (its valve replicas identify the lag and faults from the commands), so the prior's
estimate stays right when the policy overrides it.

The policy sees the prior's command: ``RobustPriorVec`` appends it to the raw observation as a 10th column
(the action of the commanded area, in [-1, 1]), which the ``eppc-robust`` feature set
(``impact_gym.agents.features``) turns into its last feature. A terminal observation (SB3's
``terminal_observation``, used only to bootstrap a truncated episode's value) gets the prior's last command
of that episode: deciding on it would advance the estimator past the episode's end.

In training (``RobustPriorVec`` on the native vector env) a realism mix (``agents/realism_mix.py``) names each
episode's component, whose profile tunes that episode's estimator; at evaluation ``AgentController`` builds
the same prior for the env's realism profile (``set_realism``; ideal until told).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from impact_gym.action import area_to_action
from impact_gym.observation import N_OBS, observation_to_si
from impact_gym.physics.params import AbsorberParams
from impact_gym.realism import RealismParams

VALVE_ACTION = "eppc-robust-residual"
BOUNDED_VALVE_ACTION = "eppc-robust-bounded-residual"
#: The robust residual maps, and whether each keeps ``eppc-robust``'s fail-safe opening bound (module docstring).
ROBUST_MAPS = {VALVE_ACTION: False, BOUNDED_VALVE_ACTION: True}
FEATURE_SET = "eppc-robust"


class RobustPrior:
    """``eppc-robust`` for ``n`` sub-envs, each on the estimator of its episode's realism profile."""

    def __init__(self, absorber: AbsorberParams, control_period_s: float, bounded: bool = False) -> None:
        self.absorber = absorber
        self.bounded = bool(bounded)
        self.valve_area_max_m2 = float(absorber.valve_area_max_m2)
        self.control_period_s = float(control_period_s)
        self._by_profile: dict[RealismParams, Any] = {}  # one controller (its compiled constants) per profile
        self._rows: list[Any] = []  # row i's controller for its current episode
        self.command_m2 = np.zeros(0)  # the prior's last command per row [m^2]

    def _controller(self, realism: RealismParams) -> Any:
        ctrl = self._by_profile.get(realism)
        if ctrl is None:
            from impact_gym.baselines.eppc_robust import EPPCRobust, stuck_window_s
            from impact_gym.baselines.estimation import EstimatorParams

            # Unbounded: the prior the shipped checkpoint was trained on (the bound was added after it).
            until_s = stuck_window_s(realism) if self.bounded else 0.0
            ctrl = EPPCRobust(self.valve_area_max_m2, self.control_period_s, self.absorber,
                              estimator=EstimatorParams.from_realism(realism), failsafe_until_s=until_s)
            self._by_profile[realism] = ctrl
        return ctrl

    @property
    def n(self) -> int:
        return len(self._rows)

    def resize(self, n: int) -> None:
        """``n`` rows, none of them in an episode yet (``begin`` each before deciding)."""
        self._rows = [None] * n
        self.command_m2 = np.zeros(n)

    def begin(self, i: int, realism: Any) -> None:
        """Row ``i`` starts an episode under the realism profile ``realism`` (name, dict or ``RealismParams``)."""
        ctrl = self._controller(RealismParams.from_any(realism))
        ctrl._estimator_for(i).reset()  # noqa: SLF001 - EstimatedMixin's per-sub-env estimator, as its predict
        self._rows[i] = ctrl

    def decide(self, raw_obs: np.ndarray) -> np.ndarray:
        """The prior's commands [m^2] ``(n,)`` for raw observations ``(n, 9)``; advances every row's estimator."""
        si = observation_to_si(np.asarray(raw_obs, dtype=np.float32)[..., :N_OBS].reshape(-1, N_OBS))
        if len(si) != self.n or any(c is None for c in self._rows):
            raise RuntimeError("RobustPrior.decide: every row must begin an episode first")
        for i, ctrl in enumerate(self._rows):
            self.command_m2[i] = ctrl._decide_si(si[i], {}, i)  # noqa: SLF001 - EPPCRobust.predict's own call
        return self.command_m2.copy()

    def act(self, b: np.ndarray) -> np.ndarray:
        """Policy outputs ``(n, 1)`` -> env actions ``(n, 1)`` float32 around the last ``decide``; records the
        area sent in each row's estimator."""
        from impact_gym.baselines.estimation.estimator import E_N

        b = np.clip(np.asarray(b, dtype=np.float64).reshape(self.n), -1.0, 1.0)
        area = np.clip(self.command_m2 + b * self.valve_area_max_m2, 0.0, self.valve_area_max_m2)
        for i, ctrl in enumerate(self._rows):
            if self.bounded:
                area[i] = ctrl.cap_correction(i, area[i], self.command_m2[i])
            est = ctrl._estimator_for(i)  # noqa: SLF001
            # decide() recorded the prior's command as this decision's; replace it by the one sent.
            est.cmd[(int(est.s[E_N]) - 1) % est.cmd.shape[0]] = area[i]  # s[E_N]: decisions so far
        return np.asarray(area_to_action(area, self.valve_area_max_m2), dtype=np.float32).reshape(-1, 1)


def with_prior_column(raw_obs: np.ndarray, command_m2: np.ndarray, valve_area_max_m2: float) -> np.ndarray:
    """Raw observations ``(n, 9)`` and the prior's commands [m^2] -> ``(n, 10)`` float32 (module docstring)."""
    col = np.asarray(area_to_action(np.asarray(command_m2, dtype=np.float64), valve_area_max_m2), dtype=np.float32)
    return np.concatenate([np.asarray(raw_obs, dtype=np.float32), col.reshape(-1, 1)], axis=-1)


class RobustPriorVec(VecEnvWrapper):
    """SB3 vec-env wrapper of the ``eppc-robust-residual`` map; must sit directly on the raw observations.

    ``realism_of(i)`` names row ``i``'s current episode profile (read after every reset of that row)."""

    def __init__(self, venv, absorber: AbsorberParams, control_period_s: float,
                 realism_of: Callable[[int], Any], bounded: bool = False) -> None:
        from gymnasium import spaces

        space = spaces.Box(-np.inf, np.inf, shape=(N_OBS + 1,), dtype=np.float32)
        super().__init__(venv, observation_space=space)
        self.prior = RobustPrior(absorber, control_period_s, bounded)
        self.realism_of = realism_of

    def _observe(self, obs: np.ndarray, starting: np.ndarray) -> np.ndarray:
        for i in np.flatnonzero(starting):
            self.prior.begin(int(i), self.realism_of(int(i)))
        return with_prior_column(obs, self.prior.decide(obs), self.prior.valve_area_max_m2)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.prior.resize(len(obs))
        return self._observe(obs, np.ones(len(obs), dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.prior.act(actions))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        last = self.prior.command_m2.copy()
        for i, info in enumerate(infos):
            if "terminal_observation" in info:
                info["terminal_observation"] = with_prior_column(info["terminal_observation"][None], last[i:i + 1],
                                                                 self.prior.valve_area_max_m2)[0]
        return self._observe(obs, np.asarray(dones, dtype=bool)), rewards, dones, infos
