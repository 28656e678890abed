"""``hpc-robust``: analogue HPC (``hpc.HPCAnalog``) on the state estimator, with the valve's lag and rate.

The estimator (``baselines.estimation``) turns the raw observation into the state at the moment the command
acts (filtered, bias-corrected, predicted past the sensor delay and the valve's dead time); HPC's
identification, target and proportional law (``hpc.py``) run on it unchanged and give the wanted effective
orifice area; less the estimated leak, the valve's identified lag and nominal rate are inverted for the command
(``valve_observer.invert_valve``), as in ``eppc-robust``. A weakened valve's identified maximum bounds the
opening. On ideal sensors it is HPC-analog. Parameters: ``HPCAnalog``'s plus ``estimator`` and
``compensate_valve`` (``estimated.EstimatedMixin``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from impact_gym.observation import OBS_FIELDS
from impact_gym.physics.params import AbsorberParams

from .estimated import EstimatedMixin
from .estimation import EstimatorParams
from .estimation.estimator import EST_AMAX, EST_FAULT, EST_LEAK, EST_RATE, EST_TAU, EST_VALVE
from .estimation.valve_observer import FAULT_NAMES, FAULT_REDUCED, invert_valve
from .hpc import HPCAnalog


class HPCAnalogRobust(EstimatedMixin, HPCAnalog):
    """Analogue HPC on the state estimator (module docstring)."""

    name = "hpc-robust"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        estimator: EstimatorParams | None = None,
        compensate_valve: bool = True,
        **kwargs: Any,
    ) -> None:
        self._init_estimation(estimator, compensate_valve)
        super().__init__(valve_area_max_m2, control_period_s, absorber, **kwargs)

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve command [m^2] for sub-env 0 from a decoded observation."""
        return self._decide_si(np.array([measurement[k] for k in OBS_FIELDS], dtype=np.float64), memory, 0)

    def _decide_si(self, z: np.ndarray, memory: dict[str, Any], index: int) -> float:
        est = self._estimator_for(index)
        e = est.update(z)
        estimated = dict(zip(OBS_FIELDS[:7], map(float, e[:7]), strict=True))
        fault = int(e[EST_FAULT])
        area_max = float(e[EST_AMAX]) if fault == FAULT_REDUCED else self.valve_area_max_m2
        wanted = min(HPCAnalog.decide(self, estimated, memory), area_max)
        wanted = max(wanted - float(e[EST_LEAK]), 0.0)
        command = wanted
        if self.compensate_valve:
            command, _ = invert_valve(wanted, e[EST_VALVE], e[EST_TAU], e[EST_RATE], self.valve_area_max_m2,
                                      self.control_period_s)
        command = min(max(float(command), 0.0), self.valve_area_max_m2)
        est.command(command)
        memory["valve_fault"] = FAULT_NAMES[fault]
        return command
