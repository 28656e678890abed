"""A trained agent as a controller: the SB3 model with the preprocessing it was trained with.

A run directory (``impact_gym.agents.train``) holds ``model.zip``, ``vecnormalize.json`` (observation statistics,
``impact_gym.agents.normalization``) and ``agent.json`` (algorithm, frame stack, feature set, valve map, env settings:
absorber and control period).
``AgentController.load(path)`` accepts the directory or the zip inside it and rebuilds, for raw env
observations, exactly the training pipeline ``features -> frame stack -> normalisation -> policy -> valve map``,
so the harness scores it through the same ``predict(obs, state, episode_start, deterministic)`` call as the
scripted controllers.

Loading runs no code from the files (``docs/security.md``): the zip through ``impact_gym.agents.sb3_zip`` (no pickled
entry is unpickled), the statistics from JSON; ``trust_model=True`` also accepts pickled files (a third-party
``vecnormalize.pkl``, a zip with entries only unpickling can read), with a warning.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .actions import VALVE_MAPS, absolute_action, check_valve_action
from .algos import ALGOS, algo_class
from .features import absorber_features, check_feature_set, feature_width
from .normalization import load_stats
from .robust_prior import ROBUST_MAPS
from .sb3_zip import load_model, read_data
from .trust import UntrustedFileError


def _algos_by_policy(model_path: Path) -> list[str]:
    """Every algorithm, the one whose policy module the zip names first (a bare zip has no agent.json)."""
    entry = read_data(model_path).get("policy_class")
    module = str(entry.get("__module__", "")) if isinstance(entry, dict) else ""
    return sorted(ALGOS, key=lambda a: f".{a}." not in module)


def _config_of(meta: dict[str, Any]):
    """The absorber and control period the agent was trained on (its features and valve maps use them)."""
    from impact_gym.config import DEFAULT_CONTROL_PERIOD_S, EnvConfig

    kwargs = meta.get("env_kwargs") or {}
    config = EnvConfig.build(absorber=kwargs.get("absorber"),
                             control_period_s=kwargs.get("control_period_s", DEFAULT_CONTROL_PERIOD_S))
    return config.absorber, config.control_period_s


class AgentController:
    """SB3 policy + preprocessing, with the controllers' ``predict``/``reset`` interface."""

    privileged = False

    def __init__(self, model: Any, meta: dict[str, Any], obs_rms: Any = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8) -> None:
        self.model = model
        self.meta = meta
        self.name = meta.get("name", f"agent-{meta.get('algo', '?')}")
        self.frame_stack = int(meta.get("frame_stack", 1))
        # A bare SB3 zip (no agent.json) was trained on the raw observation; ``true`` is the basic set.
        features = meta.get("features", False)
        self.feature_set: str | None = ("basic" if features is True else None if features is False
                                        else check_feature_set(str(features)))
        self.absorber, self.control_period_s = _config_of(meta)
        self.valve_increment = float(meta.get("valve_increment", 0.0))  # impact_gym.agents.actions
        self.valve_action = check_valve_action(str(meta.get("valve_action", "absolute")))
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self._stack: np.ndarray | None = None
        self.realism: Any = "ideal"  # the profile the robust prior's estimator is tuned to (set_realism)
        self._prior: Any = None

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu", trust_model: bool = False) -> AgentController:
        """From a run directory or its ``model.zip``; clear errors for missing or incompatible files.

        ``trust_model``: also load pickled content (module docstring); only for files the user trusts.
        """
        path = Path(path)
        run_dir = path if path.is_dir() else path.parent
        if path.is_dir() and not (path / "model.zip").is_file():
            from .zoo_run import is_zoo_run, read_zoo_run

            if is_zoo_run(path):  # a run directory of python -m rl_zoo3.train
                model_path, meta, stats_dir = read_zoo_run(path)
                return cls.load_files(model_path, meta, stats_dir, device=device, trust_model=trust_model)
        model_path = path if path.suffix == ".zip" else run_dir / "model.zip"
        if not model_path.is_file():
            raise FileNotFoundError(f"no model file at {model_path} (expected a run directory or a .zip)")
        meta_path = run_dir / "agent.json"
        meta: dict[str, Any] = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        if not isinstance(meta, dict):
            raise ValueError(f"{meta_path}: expected a JSON object")
        return cls.load_files(model_path, meta, run_dir, device=device, trust_model=trust_model)

    @classmethod
    def load_files(cls, model_path: Path, meta: dict[str, Any], stats_dir: Path, device: str = "cpu",
                   trust_model: bool = False) -> AgentController:
        """From a model zip, its preprocessing (``agent.json``'s keys) and the directory of its normalisation."""
        errors = []
        candidates = [str(meta["algo"])] if "algo" in meta else _algos_by_policy(model_path)
        model = None
        for algo in candidates:
            try:
                model = load_model(algo_class(algo), model_path, trust_model=trust_model, device=device)
                meta.setdefault("algo", algo)
                break
            except UntrustedFileError:
                raise
            except Exception as exc:  # noqa: BLE001 - try the next algorithm, report all at the end
                errors.append(f"{algo}: {type(exc).__name__}: {(str(exc).strip().splitlines() or [''])[0]}")
        if model is None:
            raise ValueError(f"could not load {model_path} as any of {candidates}: " + "; ".join(errors))
        obs_rms, clip_obs, eps = None, 10.0, 1e-8
        stats = load_stats(stats_dir, trust_model=trust_model)
        if stats is not None and stats["norm_obs"]:
            obs_rms, clip_obs, eps = stats["obs_rms"], stats["clip_obs"], stats["epsilon"]
        agent = cls(model, meta, obs_rms, clip_obs, eps)
        expected = model.observation_space.shape
        got = (agent._width() * agent.frame_stack,)
        if expected != got:
            raise ValueError(f"{model_path}: the model expects observations of shape {expected}, "
                             f"its agent.json preprocessing gives {got}")
        return agent

    def _width(self) -> int:
        return feature_width(self.feature_set)

    def set_realism(self, realism: Any) -> None:
        """The realism profile of the env the agent runs in (name, dict or ``RealismParams``): the robust prior of
        the ``eppc-robust-residual`` map tunes its estimator to it, as ``eppc-robust`` built for that env does."""
        from impact_gym.realism import RealismParams

        self.realism = RealismParams.from_any(realism)
        self._prior = None

    def reset(self) -> None:
        self._stack = None
        if self._prior is not None:
            self._prior.resize(0)

    def _with_prior(self, obs: np.ndarray, episode_start: np.ndarray | None) -> np.ndarray:
        """The ``eppc-robust-residual`` map's first half: the prior decides (once per step), its command is
        appended as the 10th column (``impact_gym.agents.robust_prior``)."""
        from .robust_prior import RobustPrior, with_prior_column

        if self._prior is None or self._prior.control_period_s != self.control_period_s:
            self._prior = RobustPrior(self.absorber, self.control_period_s, ROBUST_MAPS[self.valve_action])
        starts = np.zeros(len(obs), dtype=bool) if episode_start is None else \
            np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (len(obs),))
        if self._prior.n != len(obs):
            self._prior.resize(len(obs))
            starts = np.ones(len(obs), dtype=bool)
        for i in np.flatnonzero(starts):
            self._prior.begin(int(i), self.realism)
        return with_prior_column(obs, self._prior.decide(obs), self._prior.valve_area_max_m2)

    def preprocess(self, obs: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """Raw observations ``(n, 9)`` to the policy's input, updating the frame stack (VecFrameStack's rule)."""
        x = (np.asarray(obs, dtype=np.float32) if self.feature_set is None
             else absorber_features(obs, self.absorber, self.feature_set, self.control_period_s))
        n, width = x.shape
        if self._stack is None or self._stack.shape[0] != n:
            self._stack = np.zeros((n, width * self.frame_stack), dtype=np.float32)
            episode_start = np.ones(n, dtype=bool)
        if episode_start is not None:
            self._stack[np.asarray(episode_start, dtype=bool).reshape(-1)] = 0.0
        self._stack = np.roll(self._stack, shift=-width, axis=-1)
        self._stack[:, -width:] = x
        return self.normalise(self._stack.copy())

    def normalise(self, x: np.ndarray) -> np.ndarray:
        """Stacked inputs to the policy's (VecNormalize's rule with the saved statistics)."""
        if self.obs_rms is None:
            return x
        return np.clip((x - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                       -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        rows = obs[None] if single else obs
        robust = self.valve_action in ROBUST_MAPS
        x = self.preprocess(self._with_prior(rows, episode_start) if robust else rows, episode_start)
        action, _ = self.model.predict(x, deterministic=deterministic)
        action = np.clip(np.asarray(action, dtype=np.float32).reshape(len(x), 1), -1.0, 1.0)
        if robust:
            action = self._prior.act(action)
        elif self.valve_increment:
            action = absolute_action(action, obs[None] if single else obs, self.absorber.valve_area_max_m2,
                                     self.valve_increment)
        elif self.valve_action != "absolute":
            action = VALVE_MAPS[self.valve_action](action, obs[None] if single else obs, self.absorber,
                                                    self.control_period_s)
        return (action[0] if single else action), state
