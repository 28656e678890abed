"""``hpc-robust``: analogue HPC (``hpc.HPCAnalog``) on the state estimator, with the valve's lag and rate.

The estimator (``baselines.estimation``) turns the raw observation into the state at the moment the command
acts (filtered, bias-corrected, predicted past the sensor delay and the valve's dead time); HPC's
identification, target and proportional law (``hpc.py``) run on it unchanged and give the wanted effective
orifice area; less the estimated leak, the valve's identified lag and nominal rate are inverted for the command
(``valve_observer.invert_valve``), as in ``eppc-robust``. A weakened valve's identified maximum bounds the
opening. On ideal sensors it is HPC-analog. Parameters: ``HPCAnalog``'s plus ``estimator`` and
``compensate_valve`` (``estimated.EstimatedMixin``); ``from_env``'s estimator has no velocity walk in a
collision's transient (``estimator_overrides``).
"""

from __future__ import annotations

from typing import Any

from .estimated import EstimatedMixin
from .hpc import HPCAnalog


class HPCAnalogRobust(EstimatedMixin, HPCAnalog):
    """Analogue HPC on the state estimator (module docstring)."""

    name = "hpc-robust"
    #: No velocity walk in a collision's transient: HPC reaches the end stop on most episodes, and with the walk
    #: its mean track ratio on the seed-9000 lab suite was 1.641 against 1.580 (eppc-robust gains from it).
    estimator_overrides = {"transient_velocity_walk_m_s2": 0.0}

    def _parent_decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        return HPCAnalog.decide(self, measurement, memory)
