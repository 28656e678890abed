"""A run directory of ``python -m rl_zoo3.train`` as an agent: its model, preprocessing and normalisation.

rl-zoo3 writes ``logs/<algo>/<env>_<n>/`` with the model ``<env>.zip`` (``<env>``: the env id with ``/`` as
``-``) and ``<env>/`` holding ``config.yml`` (the hyperparameters it used), ``args.yml`` (its command line) and,
when it normalised, ``vecnormalize.pkl``. ``read_zoo_run`` turns them into what ``AgentController.load_files``
takes: ``frame_stack`` and the ``AbsorberFeatures`` set of ``env_wrapper`` (``zoo_config.feature_set_of``) from
``config.yml``, the algorithm from ``args.yml``. The YAML files are read as data: rl-zoo3 dumps ordered dicts
with a Python tag, which is read as a plain mapping, no object is built. ``vecnormalize.pkl`` is a pickle, so it
loads only with ``trust_model=True`` (``--trust-model``; ``docs/security.md``). Our valve maps
(``valve_action``, ``valve_increment``) are not rl-zoo3's: a zoo run acts on the env's valve directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

CONFIG = "config.yml"


def _yaml_loader():
    import yaml

    class ZooLoader(yaml.SafeLoader):
        """SafeLoader that reads rl-zoo3's ``!!python/object/apply:collections.OrderedDict`` as a mapping."""

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        value = loader.construct_sequence(node, deep=True) if isinstance(node, yaml.SequenceNode) else \
            loader.construct_mapping(node, deep=True)
        pairs = value[0] if value and isinstance(value[0], list) else value  # apply: [[[k, v], ...]]
        return dict(pairs) if not isinstance(pairs, dict) else pairs

    ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    return ZooLoader


def _read(path: Path) -> dict[str, Any]:
    import yaml

    try:
        data = yaml.load(path.read_text(), Loader=_yaml_loader())  # a SafeLoader subclass: data only
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not a readable rl-zoo3 YAML file ({' '.join(str(exc).split())})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping, got {type(data).__name__}")
    return data


def _params_dir(run_dir: Path) -> Path | None:
    found = [d for d in sorted(run_dir.iterdir()) if d.is_dir() and (d / CONFIG).is_file()]
    return found[0] if len(found) == 1 else None


def is_zoo_run(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` is an rl-zoo3 run: ``<env>.zip`` beside ``<env>/config.yml``."""
    run_dir = Path(run_dir)
    params = _params_dir(run_dir) if run_dir.is_dir() else None
    return params is not None and (run_dir / f"{params.name}.zip").is_file()


def read_zoo_run(run_dir: str | Path) -> tuple[Path, dict[str, Any], Path]:
    """``(model zip, agent.json-style metadata, directory of vecnormalize.pkl)`` of an rl-zoo3 run."""
    from .zoo_config import feature_set_of

    run_dir = Path(run_dir)
    params = _params_dir(run_dir)
    if params is None or not (run_dir / f"{params.name}.zip").is_file():
        raise ValueError(f"{run_dir}: not an rl-zoo3 run directory (<env>.zip beside <env>/{CONFIG})")
    config = _read(params / CONFIG)
    args = _read(params / "args.yml") if (params / "args.yml").is_file() else {}
    wrapper = config.get("env_wrapper")
    features: str | bool = feature_set_of(config) if wrapper and "AbsorberFeatures" in str(wrapper) else False
    meta: dict[str, Any] = {
        "name": f"zoo-{args.get('algo', 'agent')}",
        "frame_stack": int(config.get("frame_stack", 1) or 1),
        "features": features,
        "env_kwargs": dict(config.get("env_kwargs") or {}),
        "source": "rl_zoo3",
    }
    if args.get("algo"):
        meta["algo"] = str(args["algo"])
    return run_dir / f"{params.name}.zip", meta, params
