"""Learned controllers: an SB3 model file or run directory as a controller for an env (the controller registry's
``MODEL_LOADER``, ``impact_gym.baselines.controllers``).

SB3 models (``PATH.zip``, a run directory holding ``model.zip``, the shipped agents ``pretrained`` and
``pretrained-ppo``) are loaded by ``impact_gym.agents.policy.AgentController.load``, the one loader of the project: with
an ``agent.json`` beside the zip (a run directory of ``impact_gym.agents.train``, or ``agents/pretrained/``:
``model.zip``, ``vecnormalize.json``, ``agent.json``) it rebuilds the training preprocessing (features, valve map,
frame stack, normalisation), with the control period of the env it is built for (an ``eppc`` feature or
``eppc-residual`` map runs EPPC for that env, as the ``eppc`` controller would); a bare zip is taken as a policy
of the raw observation (no features, no frame stack), its algorithm found by trying PPO, SAC, TD3 and TQC in
turn (the one its policy names first), normalised by a ``vecnormalize.json`` beside it if there is one. No code
from these files runs (``docs/security.md``): a pickled ``vecnormalize.pkl``, or a zip entry that only
unpickling can read, is refused unless ``trust_model=True`` (``--trust-model``). This module adds clear
errors: no such file, not a loadable SB3 model, a model whose input or action shape does not fit the env
(naming both shapes), an unreadable or mismatched normalisation file, and the missing ``[rl]`` extras.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

SB3_ALGOS: tuple[str, ...] = ("PPO", "SAC", "TD3", "TQC")


def load_sb3_controller(path: str | Path, env: Any, trust_model: bool = False) -> Any:
    """An SB3 model file (or a run directory holding ``model.zip``) as a controller for ``env``.

    ``impact_gym.agents.policy.AgentController.load`` (module docstring); its errors are turned into clear
    ``ValueError``s.
    """
    from .zoo_run import is_zoo_run, read_zoo_run

    path = Path(path)
    zip_path = path / "model.zip" if path.is_dir() else path
    source = zip_path  # what AgentController.load reads: the zip, or an rl-zoo3 run directory as a whole
    if path.is_dir() and not zip_path.is_file() and is_zoo_run(path):
        zip_path, source = read_zoo_run(path)[0], path
    if not zip_path.is_file():
        raise ValueError(f"no SB3 model file at {zip_path}")
    if zip_path.suffix != ".zip":
        raise ValueError(f"{zip_path}: an SB3 model is a .zip file")
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    obs_shape = tuple(getattr(base, "single_observation_space", base.observation_space).shape)
    act_shape = tuple(getattr(base, "single_action_space", base.action_space).shape)
    needs = f"{zip_path}: loading an SB3 model needs the agents package and stable-baselines3 (pip install -e '.[rl]')"
    try:
        from .policy import AgentController
    except ImportError as exc:
        raise ValueError(f"{needs}: {exc}") from exc
    from .trust import UntrustedFileError

    meta_path = zip_path.parent / "agent.json"
    try:
        agent = AgentController.load(source, trust_model=trust_model)
    except UntrustedFileError:
        raise
    except json.JSONDecodeError as exc:
        raise ValueError(f"{meta_path}: not valid JSON: {exc}") from exc
    except ImportError as exc:
        raise ValueError(f"{needs}: {exc}") from exc
    except ValueError as exc:
        if str(exc).startswith(f"{zip_path} "):  # names the file already
            raise
        msg = str(exc).removeprefix(f"{zip_path}: ")
        if msg.startswith("could not load"):  # every algorithm failed
            raise ValueError(f"{zip_path} is not a loadable SB3 model ({', '.join(SB3_ALGOS)} tried): {msg}") from exc
        if "expects observations of shape" in msg:
            raise ValueError(f"{zip_path}: incompatible model: {msg}; the env gives observations of shape "
                             f"{obs_shape}") from exc
        raise ValueError(f"{zip_path}: {msg}") from exc
    except Exception as exc:  # noqa: BLE001 - the model loaded (errors above): a trusted pickle failed
        raise ValueError(f"{zip_path} or its vecnormalize.pkl: not loadable: {type(exc).__name__}: {exc}") from exc
    m_obs = tuple(agent.model.observation_space.shape)
    m_act = tuple(agent.model.action_space.shape)
    # Built for the env it will run in, like the scripted controllers: its EPPC prior (the ``eppc`` features and
    # the ``eppc-residual`` map) plans for the env's control period, not only the one it was trained at.
    agent.control_period_s = float(base.control_period_s)
    agent.set_realism(base.config.realism)  # the robust prior's estimator, tuned as eppc-robust's for this env
    if m_act != act_shape:
        raise ValueError(f"{zip_path}: incompatible model: its action space has shape {m_act}, the env's {act_shape}")
    if agent.obs_rms is not None and tuple(np.shape(agent.obs_rms.mean)) != m_obs:
        raise ValueError(f"{zip_path.parent}: observation statistics of shape {np.shape(agent.obs_rms.mean)}, the "
                         f"model expects observations of shape {m_obs}")
    return agent
