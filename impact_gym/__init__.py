"""impact-gym: adaptive impact absorption with a double-chamber pneumatic shock absorber.

``import impact_gym`` registers ``ImpactGym/PneumaticAbsorber-v1`` (single env and native vector env).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _dist_version

from gymnasium.envs.registration import register, registry

from . import jit_cache  # noqa: F401  (first: keys numba's cache on the source before anything compiles)
from .guard_errors import PhysicsGuardError
from .observation import OBS_FIELDS, decode_observation, encode_observation
from .physics.params import AbsorberParams
from .realism import REALISM_PROFILES, RealismParams
from .reward import RewardParams
from .scenario import BOUNCING_PRESETS, PRESETS, SCENARIO_KEYS, RandomizationSpec, Scenario, resolve_scenario

try:
    __version__: str = _dist_version("impact-gym")  # one source: pyproject.toml's version, via the installed metadata
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

ENV_ID = "ImpactGym/PneumaticAbsorber-v1"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="impact_gym.env:PneumaticAbsorberEnv",
        vector_entry_point="impact_gym.vector_env:PneumaticAbsorberVectorEnv",
    )

__all__ = [
    "ENV_ID",
    "__version__",
    "OBS_FIELDS",
    "BOUNCING_PRESETS",
    "PRESETS",
    "REALISM_PROFILES",
    "SCENARIO_KEYS",
    "AbsorberParams",
    "PhysicsGuardError",
    "RandomizationSpec",
    "RealismParams",
    "RewardParams",
    "Scenario",
    "decode_observation",
    "encode_observation",
    "resolve_scenario",
]
