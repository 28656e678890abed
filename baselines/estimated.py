"""What every controller on the state estimator shares: one estimator per sub-env, the SI fast path, validation.

A subclass (``EPPCRobust``, ``HPCAnalogRobust``) implements ``_decide_si(z, memory, index)``: the command [m^2]
for sub-env ``index`` from its raw SI observation ``z``, updating that sub-env's estimator (``_estimator_for``)
and recording the command it sends. ``from_env`` tunes the estimator to the nominal values documented by the
env's realism profile (``EstimatorParams.from_realism``), never to the episode's draws.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .estimation import EstimatorParams, StateEstimator
from .observation_si import observation_si


class EstimatedMixin:
    """Per-sub-env estimators and ``predict`` on raw SI observations (module docstring); mix in before the
    controller class (``class X(EstimatedMixin, EPPC)``)."""

    estimator_params: EstimatorParams
    compensate_valve: bool

    def _init_estimation(self, estimator: EstimatorParams | None, compensate_valve: bool) -> None:
        if estimator is not None and not isinstance(estimator, EstimatorParams):
            raise ValueError(f"estimator must be an EstimatorParams or None, got {type(estimator).__name__}")
        if not isinstance(compensate_valve, bool):
            raise ValueError(f"compensate_valve must be true or false, got {compensate_valve!r}")
        self.estimator_params = estimator if estimator is not None else EstimatorParams()
        self.compensate_valve = compensate_valve
        self._estimators: dict[int, StateEstimator] = {}

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> Any:
        """Built for ``env``; the estimator tuned to the nominal values of its realism profile (not its draws)."""
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        if "estimator" not in kwargs:
            kwargs["estimator"] = EstimatorParams.from_realism(base.config.realism)
        return super().from_env(env, **kwargs)  # type: ignore[misc]

    def _estimator_for(self, index: int) -> StateEstimator:
        est = self._estimators.get(index)
        if est is None:
            est = StateEstimator(self.estimator_params, self.absorber, self.valve_area_max_m2,  # type: ignore[attr-defined]
                                 self.control_period_s)  # type: ignore[attr-defined]
            self._estimators[index] = est
        return est

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        for est in self._estimators.values():
            est.reset()

    def estimate(self, index: int = 0) -> dict[str, Any]:
        """Sub-env ``index``'s last estimate by name (``estimation.EST_NAMES``)."""
        return self._estimator_for(index).estimate_dict()

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """As ``Controller.predict``; each sub-env has its own estimator, restarted with its episode."""
        si = observation_si(observation)
        single = si.ndim == 1
        batch = si[None, :] if single else si
        starts = np.zeros(len(batch), dtype=bool)
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (len(batch),))
        actions = np.empty((len(batch), 1), dtype=np.float32)
        memories = self._memory  # type: ignore[attr-defined]
        for i in range(len(batch)):
            if starts[i]:
                memories.pop(i, None)
                self._estimator_for(i).reset()
            memory = memories.setdefault(i, {})
            actions[i, 0] = self.area_to_action(self._decide_si(batch[i], memory, i))  # type: ignore[attr-defined]
        return (actions[0] if single else actions), state

    def _decide_si(self, z: np.ndarray, memory: dict[str, Any], index: int) -> float:
        raise NotImplementedError
