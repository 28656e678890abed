"""Start a run from a trained agent's weights and observation statistics (``init_from`` in the YAML).

A fine-tuning run (for example the shipped PPO agent, trained 1.2e7 steps with ideal sensors, fine-tuned under
a realism mix) keeps the architecture and preprocessing of its parent: the same feature set, frame stack,
valve action and network sizes, checked here before any weight is copied. Its step counter, learning-rate
schedule and seed are its own; the observation statistics start from the parent's and keep updating.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

_SAME = ("algo", "features", "frame_stack", "valve_action", "valve_increment")
_REPO = Path(__file__).resolve().parent.parent  # a relative init_from not found here is read from the checkout


def resolve_init_from(init_from: str | Path) -> Path:
    """The parent run directory: as given, or relative to the project checkout (``agents/pretrained_ppo``)."""
    path = Path(init_from)
    if not path.exists() and not path.is_absolute() and (_REPO / path).exists():
        path = _REPO / path
    if not path.exists():
        raise FileNotFoundError(f"init_from: no trained agent at {init_from} (a run directory or model.zip)")
    return path


def warm_start(model: Any, venv: Any, init_from: str | Path, meta: dict[str, Any],
               trust_model: bool = False) -> dict[str, Any]:
    """Copy the parent's policy weights into ``model`` and its observation statistics into ``venv``
    (a ``VecNormalize``); returns the parent's ``agent.json`` (for the run's record). The parent is loaded as
    data (``trust_model``: also its pickled files, ``docs/security.md``)."""
    from .policy import AgentController

    parent = AgentController.load(resolve_init_from(init_from), trust_model=trust_model)
    pmeta = parent.meta
    differ = {k: (pmeta.get(k), meta.get(k)) for k in _SAME if pmeta.get(k) != meta.get(k)}
    if differ:
        raise ValueError(f"init_from {init_from}: the parent agent's preprocessing differs from this run's "
                         f"(parent, run): {differ}")
    model.policy.load_state_dict(parent.model.policy.state_dict())  # raises on a network-size mismatch
    if parent.obs_rms is not None and getattr(venv, "norm_obs", False):
        venv.obs_rms.mean = parent.obs_rms.mean.copy()
        venv.obs_rms.var = parent.obs_rms.var.copy()
        venv.obs_rms.count = float(parent.obs_rms.count)
    return pmeta
