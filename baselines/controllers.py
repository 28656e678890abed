"""Controller registry: ``make_controller(name_or_path, env)`` for the harness and the CLI.

| name            | controller                                                      | module               |
|-----------------|-----------------------------------------------------------------|----------------------|
| ``eppc``        | EPPC, sub-optimal analytical strategy (paper section 4)         | ``baselines.eppc``   |
| ``eppc-optimal``| EPPC, optimal strategy with numerical prediction (Eq. 53)       | ``baselines.eppc``   |
| ``hpc``         | hybrid prediction control, digital (on/off, hysteresis)         | ``baselines.hpc``    |
| ``hpc-analog``  | hybrid prediction control, analogue (proportional)              | ``baselines.hpc``    |
| ``passive``     | fixed opening 7.3 mm^2                                          | ``baselines.passive``|
| ``passive-tuned``| fixed opening with the lowest nominal peak force (cached search)| ``baselines.passive``|
| ``oracle``      | privileged closed-then-hold on the true model (the reference)   | ``baselines.oracle`` |
| ``PATH.zip``    | a stable-baselines3 model (PPO, SAC, TD3 or sb3-contrib TQC)    | SB3 / ``agents``     |
| ``pretrained``  | ``agents/pretrained/model.zip``                                 | SB3 / ``agents``     |

Every controller is built for the env it will run in (valve range, control period, nominal absorber; the
oracle also keeps the env to read its true state) and is called through the same SB3-style
``predict(obs, state, episode_start, deterministic)``, scripted or learned.

SB3 models: a ``model.zip`` with an ``agent.json`` beside it (a run directory of ``agents.train``) is loaded by
``agents.policy.AgentController``, which rebuilds its preprocessing (features, frame stack, normalisation).
A bare zip is loaded by trying PPO, SAC, TD3 and TQC in turn; ``vecnormalize.pkl`` beside it, if present,
normalises the observations as in training (VecNormalize's ``obs_rms``, ``clip_obs``, ``epsilon``). A model
whose observation or action space does not match the env's is an error naming both shapes; a model
that expects the ``agents.features`` input (14 channels) goes to ``AgentController`` when ``agents`` is
importable.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

SCRIPTED: tuple[str, ...] = ("eppc", "eppc-optimal", "hpc", "hpc-analog", "passive", "passive-tuned", "oracle")
PRETRAINED_PATH = Path(__file__).resolve().parent.parent / "agents" / "pretrained" / "model.zip"
SB3_ALGOS: tuple[str, ...] = ("PPO", "SAC", "TD3", "TQC")


def available_controllers() -> list[str]:
    """Names ``make_controller`` accepts besides model paths."""
    return [*SCRIPTED, "pretrained"]


def _scripted(name: str, env: Any, **kwargs: Any) -> Any:
    if name in ("eppc", "eppc-optimal"):
        try:
            from .eppc import EPPC, EPPCOptimal
        except ImportError as exc:  # the EPPC module is written separately
            raise ValueError(f"controller {name!r} is not available: baselines.eppc failed to import ({exc})") from exc
        return (EPPC if name == "eppc" else EPPCOptimal).from_env(env, **kwargs)
    if name == "hpc":
        from .hpc import HPC

        return HPC.from_env(env, **kwargs)
    if name == "hpc-analog":
        from .hpc import HPCAnalog

        return HPCAnalog.from_env(env, **kwargs)
    if name == "passive":
        from .passive import Passive

        return Passive.from_env(env, **kwargs)
    if name == "passive-tuned":
        from .passive import PassiveTuned

        return PassiveTuned.from_env(env, **kwargs)
    if name == "oracle":
        from .oracle import Oracle

        return Oracle.from_env(env, **kwargs)
    raise AssertionError(name)


def make_controller(name_or_path: str | Path, env: Any, **kwargs: Any) -> Any:
    """A controller for ``env`` by registry name or SB3 model path (module table); clear errors otherwise."""
    spec = str(name_or_path)
    if spec in SCRIPTED:
        return _scripted(spec, env, **kwargs)
    if spec == "pretrained":
        if not PRETRAINED_PATH.is_file():
            raise ValueError(
                f"controller 'pretrained': no pretrained agent at {PRETRAINED_PATH} (it ships with the agents "
                "package once trained; train one or pass a model path PATH.zip)"
            )
        return load_sb3_controller(PRETRAINED_PATH, env)
    path = Path(spec)
    if path.suffix == ".zip" or path.is_dir() or path.exists():
        return load_sb3_controller(path, env)
    raise ValueError(
        f"unknown controller {spec!r}: expected one of {available_controllers()} or the path of an SB3 model "
        "(.zip)"
    )


class SB3Controller:
    """A bare SB3 model (optionally with VecNormalize observation statistics) behind ``predict``/``reset``."""

    privileged = False

    def __init__(self, model: Any, name: str, obs_rms: Any = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8) -> None:
        self.model = model
        self.name = name
        self.obs_rms = obs_rms
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)

    def reset(self) -> None:
        """Nothing to forget (a feed-forward policy)."""

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        return np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                       -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = self.normalize(np.asarray(observation, dtype=np.float32))
        action, state = self.model.predict(obs, state=state, episode_start=episode_start,
                                           deterministic=deterministic)
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0), state


def _algo_classes() -> list[tuple[str, Any]]:
    import stable_baselines3 as sb3

    classes: list[tuple[str, Any]] = [("PPO", sb3.PPO), ("SAC", sb3.SAC), ("TD3", sb3.TD3)]
    try:
        from sb3_contrib import TQC

        classes.append(("TQC", TQC))
    except ImportError:
        pass
    return classes


def _load_model(path: Path) -> Any:
    try:
        classes = _algo_classes()
    except ImportError as exc:
        raise ValueError(f"{path}: loading an SB3 model needs stable-baselines3 (pip install -e '.[rl]'): {exc}") \
            from exc
    errors = []
    for algo, cls in classes:
        try:
            return cls.load(str(path), device="cpu")
        except Exception as exc:  # noqa: BLE001 - try the next algorithm, report all of them
            errors.append(f"{algo}: {type(exc).__name__}: {str(exc)[:200]}")
    raise ValueError(f"{path} is not a loadable SB3 model ({', '.join(a for a, _ in classes)} tried): "
                     + "; ".join(errors))


def _agent_controller(path: Path) -> Any:
    from agents.policy import AgentController

    return AgentController.load(path)


def load_sb3_controller(path: str | Path, env: Any) -> Any:
    """An SB3 model file (or a run directory holding ``model.zip``) as a controller for ``env``."""
    path = Path(path)
    zip_path = path / "model.zip" if path.is_dir() else path
    if not zip_path.is_file():
        raise ValueError(f"no SB3 model file at {zip_path}")
    if zip_path.suffix != ".zip":
        raise ValueError(f"{zip_path}: an SB3 model is a .zip file")
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    obs_shape = tuple(getattr(base, "single_observation_space", base.observation_space).shape)
    act_shape = tuple(getattr(base, "single_action_space", base.action_space).shape)
    if (zip_path.parent / "agent.json").is_file():
        try:
            return _agent_controller(zip_path)
        except ImportError as exc:
            raise ValueError(f"{zip_path} comes with agent.json, which needs the agents package: {exc}") from exc
    model = _load_model(zip_path)
    m_obs, m_act = tuple(model.observation_space.shape), tuple(model.action_space.shape)
    if m_act != act_shape:
        raise ValueError(f"{zip_path}: incompatible model: its action space has shape {m_act}, the env's {act_shape}")
    if m_obs != obs_shape:
        why = ""
        try:
            return _agent_controller(zip_path)  # the agents' preprocessing (features, frame stack) may fit
        except ImportError:
            pass
        except ValueError as exc:
            why = f" (nor does the agents.features preprocessing: {exc})"
        raise ValueError(f"{zip_path}: incompatible model: it expects observations of shape {m_obs}, the env "
                         f"gives {obs_shape}{why}")
    obs_rms, clip_obs, eps = None, 10.0, 1e-8
    norm_path = zip_path.parent / "vecnormalize.pkl"
    if norm_path.is_file():
        try:
            with norm_path.open("rb") as fh:
                vecnorm = pickle.load(fh)
        except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
            raise ValueError(f"{norm_path}: not a readable VecNormalize file: {type(exc).__name__}: {exc}") from exc
        if getattr(vecnorm, "norm_obs", True):
            obs_rms = getattr(vecnorm, "obs_rms", None)
            if obs_rms is None or tuple(np.shape(obs_rms.mean)) != obs_shape:
                shape = None if obs_rms is None else np.shape(obs_rms.mean)
                raise ValueError(f"{norm_path}: observation statistics of shape {shape}, the env gives {obs_shape}")
            clip_obs, eps = vecnorm.clip_obs, vecnorm.epsilon
    return SB3Controller(model, zip_path.stem if zip_path.stem != "model" else zip_path.parent.name or "model",
                         obs_rms, clip_obs, eps)
