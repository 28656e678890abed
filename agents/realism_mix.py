"""Domain randomisation over realism: every episode of every sub-env draws one of several realism profiles.

A training run's hyperparameter YAML (rl-zoo3 format, data only) may carry ``realism_mix``, a mapping from a
component name to its weight, or to a dict of ``weight`` and ``RealismParams`` fields (``impact_gym.realism``:
ranges as ``[low, high]`` lists, an optional ``profile`` base; a name that is a profile is its own base)::

    realism_mix:
      ideal: 0.2
      lab: 0.4
      harsh: {weight: 0.4, valve_tau_s: [0.3e-3, 0.8e-3]}   # the harsh profile with a wider valve lag

At each reset of sub-env ``i`` a component generator (a child of its realism generator, itself derived from
the env's ``np_random``, so from the seed ``seed + i``; ``impact_gym.realism_batch.derive_generator``) draws the
component, then the realism generator draws that component's episode realism (``RealismParams.sample``) as
a plain profile env would: a run is reproducible from its seed, sub-env ``i`` does not depend on how many
sub-envs share the batch, and a mix of one profile is that profile bit for bit.
``MixedRealismBatch.components[i]`` names the current draw (privileged, for analysis). Quantisation is per
row of the sensor batch; the valve and sensor delay lines are sized for the largest dead time and delay.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impact_gym.realism import REALISM_PROFILES, RealismParams
from impact_gym.realism_batch import RealismBatch
from impact_gym.sensors import SensorBatch
from impact_gym.valve import ValveBatch

CHOICE_SPAWN_KEY = 0x313C  # spawn-key word of the component generator under the realism generator

@dataclass(frozen=True)
class RealismMix:
    """Named realism components with their probabilities (weights normalised to sum 1)."""

    names: tuple[str, ...]
    weights: tuple[float, ...]
    params: tuple[RealismParams, ...]
    spec: dict[str, Any]  # the mapping it was built from (plain data: what agent.json records)

    @classmethod
    def from_spec(cls, spec: Any) -> RealismMix:
        if not isinstance(spec, Mapping) or not spec:
            raise ValueError(f"realism_mix must be a non-empty mapping of component name -> weight or dict, "
                             f"got {spec!r}")
        names, weights, params = [], [], []
        for name, entry in spec.items():
            fields = dict(entry) if isinstance(entry, Mapping) else {"weight": entry}
            weight = fields.pop("weight", None)
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight) \
                    or weight < 0:
                raise ValueError(f"realism_mix.{name}.weight must be a finite number >= 0, got {weight!r}")
            if "profile" not in fields:
                if name not in REALISM_PROFILES:
                    raise ValueError(f"realism_mix.{name}: not a profile name {sorted(REALISM_PROFILES)}; give "
                                     "its base as 'profile'")
                fields["profile"] = name
            fields = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
            try:
                params.append(RealismParams.from_any(fields))
            except ValueError as exc:
                raise ValueError(f"realism_mix.{name}: {exc}") from None
            names.append(str(name))
            weights.append(float(weight))
        total = sum(weights)
        if total <= 0:
            raise ValueError(f"realism_mix: the weights must not all be 0, got {spec!r}")
        return cls(tuple(names), tuple(w / total for w in weights), tuple(params), _plain(spec))

    def pick(self, u: float) -> int:
        """The component of a uniform draw ``u`` in [0, 1)."""
        return min(int(np.searchsorted(np.cumsum(self.weights), u, side="right")), len(self.names) - 1)


def _plain(spec: Any) -> Any:
    """YAML data as JSON-able data (tuples to lists)."""
    if isinstance(spec, Mapping):
        return {str(k): _plain(v) for k, v in spec.items()}
    if isinstance(spec, (list, tuple)):
        return [_plain(v) for v in spec]
    return spec


class MixedRealismBatch(RealismBatch):
    """``RealismBatch`` whose rows each draw a component of a ``RealismMix`` at every reset."""

    def __init__(self, n: int, mix: RealismMix, valve_area_max_m2: float, control_period_s: float) -> None:
        # RealismBatch.__init__ sizes everything from one params; the mix needs the largest delays of all.
        self.n = n
        self.mix = mix
        self.params = mix.params[0]
        self.valve = ValveBatch(n, valve_area_max_m2, control_period_s,
                                max(p.valve_dead_steps[1] for p in mix.params))
        self.sensors = SensorBatch(n, control_period_s, np.zeros(len(mix.params[0].quantization)),
                                   max(p.sensor_delay_steps[1] for p in mix.params))
        self.draws = [None] * n
        self.components: list[str | None] = [None] * n
        self._parents = [None] * n
        self._rngs = [None] * n
        self._choice_parents: list[np.random.Generator | None] = [None] * n
        self._choice_rngs: list[np.random.Generator | None] = [None] * n

    def _choice_generator(self, i: int) -> np.random.Generator:
        """Env ``i``'s component generator: a child of its realism generator's seed sequence, derived anew
        with it (so the component draws leave the realism stream of a plain profile untouched)."""
        rng = self._rngs[i]
        if self._choice_parents[i] is not rng:
            self._choice_parents[i] = rng
            ss = rng.bit_generator.seed_seq
            self._choice_rngs[i] = np.random.Generator(np.random.PCG64(np.random.SeedSequence(
                ss.entropy, spawn_key=(*ss.spawn_key, CHOICE_SPAWN_KEY), pool_size=ss.pool_size)))
        return self._choice_rngs[i]

    def begin_episode(self, i: int, parent_rng: np.random.Generator | None, batch: Any) -> None:
        """Draw env ``i``'s component, then (``RealismBatch.load``) that component's episode realism."""
        self.generator(i, parent_rng)
        k = self.mix.pick(float(self._choice_generator(i).random()))
        self.params = self.mix.params[k]
        self.components[i] = self.mix.names[k]
        self.sensors.quant[i] = self.params.quantization
        super().begin_episode(i, parent_rng, batch)


def install_realism_mix(vector_env: Any, mix: RealismMix) -> MixedRealismBatch:
    """Put the mix into a native vector env (``PneumaticAbsorberVectorEnv``) built with ideal realism.

    Call before its first reset. The env's own ``realism`` must be ideal: a mix replaces it, it does not stack.
    """
    env = vector_env.unwrapped
    if not env.config.realism.is_ideal:
        raise ValueError("realism_mix: the env also has a non-ideal env_kwargs.realism; give one or the other")
    sim = env.simulator
    batch = MixedRealismBatch(sim.n, mix, env.config.absorber.valve_area_max_m2, env.config.control_period_s)
    sim.realism = batch
    return batch


def run_realism_mix(hp: dict[str, Any], resume: str | Path | None) -> RealismMix | None:
    """The mix of a run: the YAML's ``realism_mix``; a resumed run keeps the one its ``agent.json`` recorded
    (a YAML giving a different one is refused, so a resumed run cannot silently change its training mix)."""
    spec = hp.get("realism_mix")
    if resume is not None:
        meta_path = Path(resume) / "agent.json"
        stored = json.loads(meta_path.read_text()).get("realism_mix") if meta_path.is_file() else None
        if spec is not None and _plain(spec) != stored:
            raise ValueError(f"realism_mix: the run being resumed ({resume}) trained with {stored!r}, the "
                             f"hyperparameters give {_plain(spec)!r}")
        spec = stored
    return None if spec is None else RealismMix.from_spec(spec)
