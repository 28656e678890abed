"""The runtime realism of a batch of absorbers: the realism generator of each env and its valves, sensors and leak.

Reproducibility (``impact_gym.realism``): each env derives its realism generator from its ``np_random`` without
drawing from it (``derive_generator``: a child of its seed sequence).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .physics.params import P_LEAK_AREA
from .realism import FAULT_NAMES, RealismDraw, RealismParams
from .sensors import SensorBatch
from .valve import ValveBatch

REALISM_SPAWN_KEY = 0x5E45  # spawn-key word of the realism generator in the env's seed sequence


def derive_generator(parent: np.random.Generator) -> np.random.Generator:
    """The realism generator of an env: a child of ``parent``'s seed sequence, without drawing from ``parent``."""
    ss = getattr(parent.bit_generator, "seed_seq", None)
    if not isinstance(ss, np.random.SeedSequence):  # not built from a seed sequence: take a seed from it instead
        ss = np.random.SeedSequence(int(parent.integers(0, 2**63)))
    child = np.random.SeedSequence(
        ss.entropy, spawn_key=(*ss.spawn_key, REALISM_SPAWN_KEY), pool_size=ss.pool_size
    )
    return np.random.Generator(np.random.PCG64(child))


class RealismBatch:
    """Valves, sensors and leakage of ``n`` absorbers; used by ``AbsorberBatch`` only when not ideal."""

    def __init__(self, n: int, params: RealismParams, valve_area_max_m2: float, control_period_s: float) -> None:
        self.n = n
        self.params = params
        self.valve = ValveBatch(n, valve_area_max_m2, control_period_s, params.valve_dead_steps[1])
        self.sensors = SensorBatch(n, control_period_s, np.array(params.quantization), params.sensor_delay_steps[1])
        self.draws: list[RealismDraw | None] = [None] * n
        self._parents: list[np.random.Generator | None] = [None] * n
        self._rngs: list[np.random.Generator | None] = [None] * n

    @classmethod
    def create(cls, params: RealismParams | None, n: int, valve_area_max_m2: float,
               control_period_s: float) -> RealismBatch | None:
        """The batch for ``params``, or None when they have no effect (the ideal path)."""
        if params is None or params.is_ideal:
            return None
        return cls(n, params, valve_area_max_m2, control_period_s)

    def generator(self, i: int, parent: np.random.Generator | None) -> np.random.Generator:
        """Env ``i``'s realism generator, derived anew whenever its ``np_random`` was replaced (reseeded)."""
        if parent is not None and parent is not self._parents[i]:
            self._parents[i] = parent
            self._rngs[i] = derive_generator(parent)
        if self._rngs[i] is None:
            self._rngs[i] = np.random.default_rng()
        return self._rngs[i]

    def begin_episode(self, i: int, parent_rng: np.random.Generator | None, batch: Any) -> None:
        """Draw env ``i``'s episode realism; set its leak, valve and sensors, and measure its reset observation."""
        d = self.params.sample(self.generator(i, parent_rng))
        self.draws[i] = d
        batch.prm[i, P_LEAK_AREA] = d.leak_area_m2
        fault = {v: k for k, v in FAULT_NAMES.items()}[d.fault]
        batch.area[i] = self.valve.begin_episode(i, d.valve_tau_s, d.valve_full_stroke_time_s,
                                                 d.valve_min_opening_frac, d.valve_dead_steps, fault, d.fault_time_s,
                                                 d.fault_max_opening_frac)
        self.sensors.begin_episode(i, np.array(d.noise_std), np.array(d.bias), d.accel_filter_tau_s,
                                   d.sensor_delay_steps, d.noise_key)
        self.sensors.measure(batch.state, batch.out, batch.area, batch.obs, row=i)

    def actuate(self, command_m2: np.ndarray, time_s: np.ndarray) -> np.ndarray:
        """Valve areas the kernel holds over the coming step [m^2] for the commanded ones."""
        return self.valve.step(command_m2, time_s)

    def sense(self, batch: Any) -> None:
        """Replace every row of ``batch.obs`` by its measured observation after a step."""
        self.sensors.measure(batch.state, batch.out, batch.area, batch.obs)
