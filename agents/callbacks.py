"""Training callbacks: atomic checkpoints, and evaluation on a fixed-seed suite with EPPC's score beside it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from impact_gym.fileio import atomic_write

EVAL_SUITE_SEED = 20231209  # fixed: every run and every evaluation sees the same scenarios


class CheckpointRunCallback(BaseCallback):
    """Every ``every`` env steps, save the run (model, normalisation, replay buffer) into ``out`` atomically.

    With ``keep``, each checkpoint's policy is also kept in ``out/checkpoints/step_<N>`` (no replay buffer), for
    learning curves evaluated after the run.
    """

    def __init__(self, out: Path, meta: dict[str, Any], every: int, replay: bool, keep: bool = False) -> None:
        super().__init__()
        self.out, self.meta, self.every, self.replay = Path(out), meta, max(int(every), 1), replay
        self.keep = keep
        self._last = 0

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.every:
            from .checkpoints import save_checkpoint

            vecnorm = self.model.get_vec_normalize_env()
            save_checkpoint(self.model, vecnorm, self.out, self.meta, self.replay)
            if self.keep:
                save_checkpoint(self.model, vecnorm, self.out / "checkpoints" / f"step_{self.num_timesteps}", self.meta,
                         replay=False)
            self._last = self.num_timesteps
        return True


class SuiteEvalCallback(BaseCallback):
    """Scores the policy on a fixed-seed random suite by the harness' metrics, next to EPPC and the oracle.

    Logs ``eval/mean_return``, ``eval/mean_peak_force_ratio`` (peak over the oracle's peak on the same
    scenario), ``eval/bottomed_out`` and EPPC's ``eval/eppc_*`` on the same suite to TensorBoard, appends them
    to ``learning_curve.json`` and keeps the best policy (lowest mean peak ratio without bottoming out) in
    ``out/best``.
    """

    def __init__(self, out: Path, meta: dict[str, Any], every: int, episodes: int,
                 env_kwargs: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.out, self.meta, self.every, self.episodes = Path(out), meta, max(int(every), 1), int(episodes)
        self.env_kwargs = env_kwargs or {}
        self._last = 0
        self._reference: dict[str, Any] | None = None
        self.curve_path = self.out / "learning_curve.json"
        self._best = self._score_of_saved_best()  # on --resume, DIR/best is only replaced by a better policy

    def _run(self, controller: Any, name: str) -> list[dict[str, Any]]:
        from impact_gym.baselines.episode import make_env, run_episode

        env = make_env(**self.env_kwargs)
        try:
            return [run_episode(env, controller, e.scenario, controller_name=name, scenario_name=e.name, seed=e.seed,
                                group=e.group).record for e in self._reference["suite"]]
        finally:
            env.close()

    def _references(self) -> dict[str, Any]:
        if self._reference is None:
            from impact_gym.baselines.controllers import make_controller
            from impact_gym.baselines.episode import make_env
            from impact_gym.baselines.oracle_reference import oracle_peak_force
            from impact_gym.baselines.suites import random_suite
            from impact_gym.config import EnvConfig

            absorber = EnvConfig.build(absorber=self.env_kwargs.get("absorber")).absorber
            suite = random_suite(self.episodes, seed=EVAL_SUITE_SEED, absorber=absorber)
            env = make_env(**self.env_kwargs)
            peaks = np.array([oracle_peak_force(e.scenario, env=env) for e in suite])
            self._reference = {"suite": suite, "oracle_peak": peaks}
            self._reference["eppc"] = self._summary(self._run(make_controller("eppc", env), "eppc"), peaks)
            env.close()
        return self._reference

    def _score_of_saved_best(self) -> float:
        meta = self.out / "best" / "agent.json"
        if not meta.is_file():
            return np.inf
        summary = json.loads(meta.read_text()).get("eval")
        return self._score(summary) if summary else np.inf

    @staticmethod
    def _score(summary: dict[str, float]) -> float:
        return summary["mean_peak_force_ratio"] + 10.0 * summary["bottomed_out"]

    @staticmethod
    def _summary(records: list[dict[str, Any]], oracle_peak: np.ndarray) -> dict[str, float]:
        peaks = np.array([r["peak_force"] for r in records])
        return {
            "mean_return": float(np.mean([r["return"] for r in records])),
            "mean_peak_force_ratio": float(np.mean(peaks / oracle_peak)),
            "bottomed_out": float(np.mean([r["bottomed_out"] for r in records])),
        }

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.every:
            self._last = self.num_timesteps
            self.evaluate_now(self.model)
        return True

    def evaluate_now(self, model: Any) -> dict[str, float]:
        from .policy import AgentController

        ref = self._references()
        vecnorm = model.get_vec_normalize_env()
        agent = AgentController(model, self.meta, obs_rms=vecnorm.obs_rms if vecnorm is not None else None,
                                clip_obs=vecnorm.clip_obs if vecnorm is not None else 10.0)
        agent.set_realism(self.env_kwargs.get("realism") or "ideal")
        records = self._run(agent, self.meta.get("name", "agent"))
        summary = self._summary(records, ref["oracle_peak"])
        for key, value in summary.items():
            self.logger.record(f"eval/{key}", value)
            self.logger.record(f"eval/eppc_{key}", ref["eppc"][key])
        entry = {"timesteps": int(model.num_timesteps), **summary,
                 **{f"eppc_{k}": v for k, v in ref["eppc"].items()}}
        curve = json.loads(self.curve_path.read_text()) if self.curve_path.is_file() else []
        curve = [c for c in curve if c["timesteps"] < entry["timesteps"]] + [entry]
        self.out.mkdir(parents=True, exist_ok=True)
        with atomic_write(self.curve_path) as fh:
            fh.write(json.dumps(curve, indent=2))
        score = self._score(summary)
        if score < self._best and vecnorm is not None:
            from .checkpoints import save_checkpoint

            self._best = score
            save_checkpoint(model, vecnorm, self.out / "best", {**self.meta, "eval": summary}, replay=False)
        return summary
