"""Controller registry: ``make_controller(name_or_path, env)`` for the harness and the CLI.

| name            | controller                                                      | module (``impact_gym.*``)|
|-----------------|-----------------------------------------------------------------|----------------------|
| ``eppc``        | EPPC, sub-optimal analytical strategy (paper section 4)         | ``baselines.eppc``|
| ``eppc-optimal``| EPPC, optimal strategy with numerical prediction (Eq. 53)       | ``baselines.eppc``|
| ``eppc-contact``| EPPC with a contact observer that identifies object II          | ``baselines.eppc_contact``|
| ``eppc-robust`` | EPPC on the state estimator, with the valve's lag, rate, faults | ``baselines.eppc_robust``|
| ``hpc``         | hybrid prediction control, digital (on/off, hysteresis)         | ``baselines.hpc``|
| ``hpc-analog``  | hybrid prediction control, analogue (proportional)              | ``baselines.hpc``|
| ``hpc-robust``  | hpc-analog on the state estimator, with the valve's lag and rate | ``baselines.hpc_robust``|
| ``passive``     | fixed opening 7.3 mm^2                                          | ``baselines.passive``|
| ``passive-tuned``| fixed opening with the lowest nominal peak force (cached search)| ``baselines.passive``|
| ``oracle``      | privileged closed-then-hold on the true model (the reference)   | ``baselines.oracle``|
| ``oracle-reactive`` | the same, reacting to a bounced object II's return (no anticipation) | ``baselines.oracle``|
| ``oracle-realism`` | the oracle through the episode's own valve and leak | ``baselines.oracle_realism``|
| ``PATH.zip``    | a stable-baselines3 model (PPO, SAC, TD3 or sb3-contrib TQC)    | ``agents.policy``|
| ``pretrained``  | ``agents/pretrained/model.zip``: PPO correcting EPPC (residual) | ``agents.policy``|
| ``pretrained-ppo`` | ``agents/pretrained_ppo/model.zip``: PPO alone               | ``agents.policy``|
| ``pretrained-robust`` | ``agents/pretrained_robust``: PPO fine-tuned under ideal/lab/harsh | ``agents.policy``|

Every controller is built for the env it will run in (valve range, control period, nominal absorber; the
oracle also keeps the env to read its true state) and is called through the same SB3-style
``predict(obs, state, episode_start, deterministic)``, scripted or learned.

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

SCRIPTED: tuple[str, ...] = ("eppc", "eppc-optimal", "eppc-contact", "eppc-robust", "hpc", "hpc-analog",
                             "hpc-robust", "passive", "passive-tuned", "oracle", "oracle-reactive", "oracle-realism")
_AGENTS_DIR = Path(__file__).resolve().parent.parent / "agents"
#: The shipped agents by controller name (the Agents section of the README).
PRETRAINED: dict[str, Path] = {
    "pretrained": _AGENTS_DIR / "pretrained" / "model.zip",
    "pretrained-ppo": _AGENTS_DIR / "pretrained_ppo" / "model.zip",
    "pretrained-robust": _AGENTS_DIR / "pretrained_robust" / "model.zip",
}
SB3_ALGOS: tuple[str, ...] = ("PPO", "SAC", "TD3", "TQC")


def available_controllers() -> list[str]:
    """Names ``make_controller`` accepts besides model paths."""
    return [*SCRIPTED, *PRETRAINED]


def _scripted(name: str, env: Any, **kwargs: Any) -> Any:
    if name in ("eppc", "eppc-optimal"):
        try:
            from .eppc import EPPC, EPPCOptimal
        except ImportError as exc:  # the EPPC module is written separately
            raise ValueError(f"controller {name!r} is not available: impact_gym.baselines.eppc failed to import "
                             f"({exc})") from exc
        return (EPPC if name == "eppc" else EPPCOptimal).from_env(env, **kwargs)
    if name == "eppc-contact":
        from .eppc_contact import EPPCContact

        return EPPCContact.from_env(env, **kwargs)
    if name == "eppc-robust":
        from .eppc_robust import EPPCRobust

        return EPPCRobust.from_env(env, **kwargs)
    if name == "hpc":
        from .hpc import HPC

        return HPC.from_env(env, **kwargs)
    if name == "hpc-analog":
        from .hpc import HPCAnalog

        return HPCAnalog.from_env(env, **kwargs)
    if name == "hpc-robust":
        from .hpc_robust import HPCAnalogRobust

        return HPCAnalogRobust.from_env(env, **kwargs)
    if name == "passive":
        from .passive import Passive

        return Passive.from_env(env, **kwargs)
    if name == "passive-tuned":
        from .passive import PassiveTuned

        return PassiveTuned.from_env(env, **kwargs)
    if name in ("oracle", "oracle-reactive"):
        from .oracle import Oracle

        return Oracle.from_env(env, anticipate=name == "oracle", **kwargs)
    if name == "oracle-realism":
        from .oracle_realism import RealismOracle

        return RealismOracle.from_env(env, **kwargs)
    raise AssertionError(name)


def make_controller(name_or_path: str | Path, env: Any, trust_model: bool = False, **kwargs: Any) -> Any:
    """A controller for ``env`` by registry name or SB3 model path (module table); clear errors otherwise.

    ``trust_model``: a model file may also hold pickled content (module docstring; ``--trust-model``)."""
    spec = str(name_or_path)
    if spec in SCRIPTED:
        return _scripted(spec, env, **kwargs)
    if spec in PRETRAINED:
        if not PRETRAINED[spec].is_file():
            raise ValueError(
                f"controller {spec!r}: no pretrained agent at {PRETRAINED[spec]} (it ships with the agents "
                "package once trained; train one or pass a model path PATH.zip)"
            )
        return load_sb3_controller(PRETRAINED[spec], env)
    path = Path(spec)
    if path.suffix == ".zip" or path.is_dir() or path.exists():
        return load_sb3_controller(path, env, trust_model=trust_model)
    raise ValueError(
        f"unknown controller {spec!r}: expected one of {available_controllers()} or the path of an SB3 model "
        "(.zip)"
    )


def load_sb3_controller(path: str | Path, env: Any, trust_model: bool = False) -> Any:
    """An SB3 model file (or a run directory holding ``model.zip``) as a controller for ``env``.

    ``impact_gym.agents.policy.AgentController.load`` (module docstring); its errors are turned into clear
    ``ValueError``s.
    """
    path = Path(path)
    zip_path = path / "model.zip" if path.is_dir() else path
    if not zip_path.is_file():
        raise ValueError(f"no SB3 model file at {zip_path}")
    if zip_path.suffix != ".zip":
        raise ValueError(f"{zip_path}: an SB3 model is a .zip file")
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    obs_shape = tuple(getattr(base, "single_observation_space", base.observation_space).shape)
    act_shape = tuple(getattr(base, "single_action_space", base.action_space).shape)
    needs = f"{zip_path}: loading an SB3 model needs the agents package and stable-baselines3 (pip install -e '.[rl]')"
    try:
        from impact_gym.agents.policy import AgentController
    except ImportError as exc:
        raise ValueError(f"{needs}: {exc}") from exc
    from impact_gym.agents.trust import UntrustedFileError

    meta_path = zip_path.parent / "agent.json"
    try:
        agent = AgentController.load(zip_path, trust_model=trust_model)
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
    if m_act != act_shape:
        raise ValueError(f"{zip_path}: incompatible model: its action space has shape {m_act}, the env's {act_shape}")
    if agent.obs_rms is not None and tuple(np.shape(agent.obs_rms.mean)) != m_obs:
        raise ValueError(f"{zip_path.parent}: observation statistics of shape {np.shape(agent.obs_rms.mean)}, the "
                         f"model expects observations of shape {m_obs}")
    return agent
