"""What every controller on the state estimator shares: one estimator per sub-env, the SI fast path, validation.

A subclass implements ``_decide_si(z, memory, index)``: the command [m^2] for sub-env ``index`` from its raw SI
observation ``z``, updating that sub-env's estimator (``_estimator_for``) and recording the command it sends.
``EPPCRobust`` does it in one compiled call; ``HPCAnalogRobust`` uses ``decide_on_estimate``: the parent
controller's ``decide`` on the estimated state (as a measurement dict at the time the command acts), the leak
subtracted from the effective area it wants and the valve's identified lag and rate inverted for the command.
``from_env`` tunes the estimator to the nominal values documented by the env's realism profile
(``EstimatorParams.from_realism``), never to the episode's draws.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from impact_gym.observation import OBS_FIELDS, observation_to_si
from impact_gym.physics.params import AbsorberParams

from .estimation import EstimatorParams, StateEstimator
from .estimation.estimator import EST_AMAX, EST_DEAD, EST_DELAY, EST_FAULT, EST_LEAK, EST_RATE, EST_TAU, EST_VALVE
from .estimation.valve_observer import FAULT_NAMES, FAULT_REDUCED, invert_valve


class EstimatedMixin:
    """Per-sub-env estimators and ``predict`` on raw SI observations (module docstring); mix in before the
    controller class (``class X(EstimatedMixin, EPPC)``)."""

    estimator_params: EstimatorParams
    compensate_valve: bool
    #: ``EstimatorParams`` fields ``from_env`` sets beside the realism profile's nominal values (per controller).
    estimator_overrides: dict[str, Any] = {}

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        estimator: EstimatorParams | None = None,
        compensate_valve: bool = True,
        **kwargs: Any,
    ) -> None:
        self._init_estimation(estimator, compensate_valve)  # first: the parent's warm-up decides through it
        super().__init__(valve_area_max_m2, control_period_s, absorber, **kwargs)  # type: ignore[call-arg]

    def _init_estimation(self, estimator: EstimatorParams | None, compensate_valve: bool) -> None:
        if estimator is not None and not isinstance(estimator, EstimatorParams):
            raise ValueError(f"estimator must be an EstimatorParams or None, got {type(estimator).__name__}")
        if not isinstance(compensate_valve, bool):
            raise ValueError(f"compensate_valve must be true or false, got {compensate_valve!r}")
        # Without an estimator: the ideal profile's, with this controller's overrides (as ``from_env`` gives them).
        self.estimator_params = estimator if estimator is not None else EstimatorParams(**self.estimator_overrides)
        self.compensate_valve = compensate_valve
        self._estimators: dict[int, StateEstimator] = {}
        self._decide_index = 0  # the sub-env ``decide`` acts for (-1: the warm-up's throw-away estimator)

    def _warm_up(self) -> None:
        """The parent's warm-up (compilation) on a throw-away estimator."""
        parent = getattr(super(), "_warm_up", None)
        if parent is None:
            return
        self._decide_index = -1
        try:
            parent()
        finally:
            self._estimators.pop(-1, None)
            self._decide_index = 0

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> Any:
        """Built for ``env``; the estimator tuned to the nominal values of its realism profile (not its draws)."""
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        if "estimator" not in kwargs:
            kwargs["estimator"] = EstimatorParams.from_realism(base.config.realism, **cls.estimator_overrides)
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
        si = observation_to_si(observation)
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

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve command [m^2] for sub-env 0 from a decoded observation (``predict`` is the fast path)."""
        z = np.array([measurement[k] for k in OBS_FIELDS], dtype=np.float64)
        return self._decide_si(z, memory, self._decide_index)

    def _decide_si(self, z: np.ndarray, memory: dict[str, Any], index: int) -> float:
        return self.decide_on_estimate(z, memory, index)

    def _parent_decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """The wrapped controller's decision [m^2] (effective orifice area) on an estimated measurement."""
        raise NotImplementedError

    def decide_on_estimate(self, z: np.ndarray, memory: dict[str, Any], index: int) -> float:
        """Estimate, the parent's decision on it, the leak and the valve's lag and rate (module docstring)."""
        est = self._estimator_for(index)
        e = est.update(z)
        estimated = dict(zip(OBS_FIELDS[:7], map(float, e[:7]), strict=True))
        estimated["valve_area_m2"] = float(e[EST_VALVE])
        dt = self.control_period_s  # type: ignore[attr-defined]
        estimated["time_s"] = float(z[8]) + (e[EST_DELAY] + e[EST_DEAD]) * dt
        fault = int(e[EST_FAULT])
        area_max = self.valve_area_max_m2  # type: ignore[attr-defined]
        wanted = self._parent_decide(estimated, memory)
        if fault == FAULT_REDUCED:
            wanted = min(wanted, float(e[EST_AMAX]))
        wanted = max(wanted - float(e[EST_LEAK]), 0.0)
        command = wanted
        if self.compensate_valve:
            command, _ = invert_valve(wanted, e[EST_VALVE], e[EST_TAU], e[EST_RATE], area_max, dt)
        command = min(max(float(command), 0.0), area_max)
        est.command(command)
        memory["valve_fault"] = FAULT_NAMES[fault]
        return command
