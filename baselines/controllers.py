"""The controller registry: controllers by name, registered by string entry point as Gymnasium registers envs.

``register(name, entry_point="module:attr", **kwargs)`` records where a controller comes from without importing
it; ``make_controller(name_or_path, env, **kwargs)`` imports the entry point then and builds the controller for
``env`` (a class with ``from_env(env, **kwargs)``, or a function ``(env, **kwargs) -> controller``). Learned
controllers register their loader the same way (``MODEL_LOADER``: a model path or run directory ->
controller), so the harness reaches the agents only through a string and never imports them.

| name                | controller                                                | entry point                      |
|---------------------|-----------------------------------------------------------|----------------------------------|
| ``eppc``            | EPPC, sub-optimal analytical strategy (paper section 4)   | ``eppc:EPPC``                    |
| ``eppc-optimal``    | EPPC, optimal strategy with numerical prediction (Eq. 53) | ``eppc:EPPCOptimal``             |
| ``eppc-optimal-profile`` | Eq. 53 with the opening varied within each 0.1 ms interval | ``eppc:EPPCOptimal``        |
| ``eppc-contact``    | EPPC with a contact observer that identifies object II    | ``eppc_contact:EPPCContact``     |
| ``eppc-robust``     | EPPC on the state estimator, the valve's lag, rate, faults | ``eppc_robust:EPPCRobust``       |
| ``hpc``             | hybrid prediction control, digital (on/off, hysteresis)   | ``hpc:HPC``                      |
| ``hpc-analog``      | hybrid prediction control, analogue (proportional)        | ``hpc:HPCAnalog``                |
| ``hpc-robust``      | hpc-analog on the state estimator, the valve's lag, rate  | ``hpc_robust:HPCAnalogRobust``   |
| ``passive``         | fixed opening 7.3 mm^2                                    | ``passive:Passive``              |
| ``passive-tuned``   | fixed opening, lowest nominal peak force (cached search)  | ``passive_tuning:tuned_passive`` |
| ``oracle``          | privileged closed-then-hold on the true model (reference) | ``oracle:Oracle``                |
| ``oracle-reactive`` | the same, reacting to a bounced object II's return only   | ``oracle:Oracle``                |
| ``oracle-realism``  | the oracle through the episode's own valve and leak       | ``oracle_realism:RealismOracle`` |
| ``pretrained``      | ``agents/pretrained/``: PPO correcting EPPC (residual)    | ``MODEL_LOADER``                 |
| ``pretrained-ppo``  | ``agents/pretrained_ppo/``: PPO alone                     | ``MODEL_LOADER``                 |
| ``pretrained-robust``| ``agents/pretrained_robust/``: PPO correcting eppc-robust | ``MODEL_LOADER``          |
| ``PATH.zip``, DIR   | an SB3 model or run directory (PPO, SAC, TD3, TQC)        | ``MODEL_LOADER``                 |

The entry points of the scripted controllers are modules of ``impact_gym.baselines``.

Every controller is built for the env it will run in (valve range, control period, nominal absorber; the
oracle also keeps the env to read its true state) and is called through the same SB3-style
``predict(obs, state, episode_start, deterministic)``, scripted or learned. SB3 models are loaded by
``impact_gym.agents.loader.load_sb3_controller`` (its docstring: what it rebuilds, the errors it gives, and why
model files are data: a pickled part only with ``trust_model=True``, ``docs/security.md``).
"""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The loader of learned controllers: ``(model path or run directory, env) -> controller``.
MODEL_LOADER = "impact_gym.agents.loader:load_sb3_controller"


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller: where it comes from and the keyword arguments it is built with.

    ``model_file``: for a shipped learned controller, its model as ``"package:relative/path"`` (built by
    ``MODEL_LOADER`` from that file; found without importing the package)."""

    name: str
    entry_point: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    model_file: str | None = None


_REGISTRY: dict[str, ControllerSpec] = {}


def register(name: str, entry_point: str, *, model_file: str | None = None, **kwargs: Any) -> None:
    """Register controller ``name`` (``entry_point``: ``"module:attr"``; ``kwargs`` given to it on every build)."""
    module, sep, attr = entry_point.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"register({name!r}): entry_point must be 'module:attr', got {entry_point!r}")
    if name in _REGISTRY:
        raise ValueError(f"controller {name!r} is already registered (entry point {_REGISTRY[name].entry_point})")
    _REGISTRY[name] = ControllerSpec(name, entry_point, dict(kwargs), model_file)


def registered() -> dict[str, ControllerSpec]:
    """Every registered controller by name, in registration order."""
    return dict(_REGISTRY)


def available_controllers() -> list[str]:
    """Names ``make_controller`` accepts besides model paths."""
    return list(_REGISTRY)


def scripted_controllers() -> list[str]:
    """The registered controllers that are not learned (no model file)."""
    return [n for n, s in _REGISTRY.items() if s.model_file is None and s.entry_point != MODEL_LOADER]


def model_file(name: str) -> Path | None:
    """The model file of a shipped learned controller (``None`` for the others), found without importing it."""
    spec = _REGISTRY.get(name)
    if spec is None or spec.model_file is None:
        return None
    package, _, rel = spec.model_file.partition(":")
    found = importlib.util.find_spec(package)
    if found is None or not found.submodule_search_locations:
        return Path(rel)
    return Path(next(iter(found.submodule_search_locations))) / rel


def load_entry_point(entry_point: str) -> Any:
    """The object an entry point ``"module:attr"`` names (imported now)."""
    module, _, attr = entry_point.partition(":")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def _build(target: Any, env: Any, kwargs: dict[str, Any]) -> Any:
    from_env = getattr(target, "from_env", None)
    return from_env(env, **kwargs) if from_env is not None else target(env, **kwargs)


def check_controller(name_or_path: str | Path) -> Path | None:
    """``make_controller``'s checks that need no building: a registered name, a shipped agent whose model file is
    there, or an existing model path; ``ValueError`` otherwise. Returns the model file of a learned controller."""
    key = str(name_or_path)
    spec = _REGISTRY.get(key)
    if spec is not None and spec.model_file is not None:
        path = model_file(key)
        if path is None or not path.is_file():
            raise ValueError(f"controller {key!r}: no pretrained agent at {path} (it ships with the agents package "
                             "once trained; train one or pass a model path PATH.zip)")
        return path
    if spec is not None:
        return None
    path = Path(key)
    if path.suffix == ".zip" or path.is_dir() or path.exists():
        zip_path = path / "model.zip" if path.is_dir() else path
        # A directory of impact-gym train holds model.zip; one of rl-zoo3 <env>.zip beside <env>/config.yml.
        if not zip_path.is_file() and not (path.is_dir() and any(path.glob("*/config.yml"))):
            raise ValueError(f"no SB3 model file at {zip_path}")
        return path
    raise ValueError(f"unknown controller {key!r}: expected one of {available_controllers()} or the path of an SB3 "
                     "model (.zip)")


def make_controller(name_or_path: str | Path, env: Any, trust_model: bool = False, **kwargs: Any) -> Any:
    """A controller for ``env`` by registered name or SB3 model path (module table); clear errors otherwise.

    ``trust_model``: a model file (not a shipped agent) may also hold pickled content (``--trust-model``)."""
    key = str(name_or_path)
    path = check_controller(key)
    spec = _REGISTRY.get(key)
    if spec is not None and spec.model_file is None:
        return _build(_load(spec.entry_point, key), env, {**spec.kwargs, **kwargs})
    loader = _load(MODEL_LOADER, key)
    if spec is not None:  # a shipped agent: its files are the project's own data
        return loader(path, env, **{**spec.kwargs, **kwargs})
    return loader(path, env, trust_model=trust_model, **kwargs)


def _load(entry_point: str, name: str) -> Any:
    try:
        return load_entry_point(entry_point)
    except ImportError as exc:
        extra = " (learned controllers need the [rl] extra: pip install -e '.[rl]')" if entry_point == MODEL_LOADER \
            else ""
        raise ValueError(f"controller {name!r} is not available: {entry_point} failed to import ({exc}){extra}") \
            from exc


register("eppc", "impact_gym.baselines.eppc:EPPC")
register("eppc-optimal", "impact_gym.baselines.eppc:EPPCOptimal")
register("eppc-optimal-profile", "impact_gym.baselines.eppc:EPPCOptimal", profile_period_s=1e-4)
register("eppc-contact", "impact_gym.baselines.eppc_contact:EPPCContact")
register("eppc-robust", "impact_gym.baselines.eppc_robust:EPPCRobust")
register("hpc", "impact_gym.baselines.hpc:HPC")
register("hpc-analog", "impact_gym.baselines.hpc:HPCAnalog")
register("hpc-robust", "impact_gym.baselines.hpc_robust:HPCAnalogRobust")
register("passive", "impact_gym.baselines.passive:Passive")
register("passive-tuned", "impact_gym.baselines.passive_tuning:tuned_passive")
register("oracle", "impact_gym.baselines.oracle:Oracle", count_separated=True)
register("oracle-reactive", "impact_gym.baselines.oracle:Oracle", count_separated=False)
register("oracle-realism", "impact_gym.baselines.oracle_realism:RealismOracle")
register("pretrained", MODEL_LOADER, model_file="impact_gym.agents:pretrained/model.zip")
register("pretrained-ppo", MODEL_LOADER, model_file="impact_gym.agents:pretrained_ppo/model.zip")
register("pretrained-robust", MODEL_LOADER, model_file="impact_gym.agents:pretrained_robust/model.zip")
