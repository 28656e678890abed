"""Multi-seed training sweeps: ``impact-gym sweep --config FILE --seeds 0-9 --out DIR [--workers N | --ray ADDR]``.

Every configuration of the sweep file's grid (``agents.sweep_config``) is trained once per seed, each run a
task of the harness' backends (``impact_gym.baselines.parallel``: a local process pool, or Ray tasks on a
cluster), then scored on the held-out suite under each realism track; the aggregate over seeds is the
interquartile mean and its 95 % percentile-bootstrap interval (``impact_gym.baselines.seed_stats``).

``DIR`` holds:

- ``runs/<configuration>/seed_<s>/``: the training run (``model.zip``, ``vecnormalize.json``, ``agent.json``,
  ``learning_curve.json``, the ``hyperparams.yml`` it was trained with) and its ``result.json`` (held-out
  metrics per track, learning curve), written last: a run that has one is done, so the same command after an
  interruption trains only the runs without one (``--resume`` is implied; a ``result.json`` of another
  sweep file or budget is an error, not silently reused);
- ``sweep.json``: the configurations, every run's result and the aggregate;
- ``summary.md``: per configuration and track, IQM [95 % CI] over seeds of the held-out mean peak-force ratio,
  return and bottom-out fraction;
- ``curves.png`` (when ``eval_freq`` > 0): learning curves, IQM over seeds with its 95 % band.

On a Ray cluster the runs write their directories on the node that trains them: give ``--out`` on a shared
file system to keep the models; the metrics come back to the driver either way, so ``sweep.json`` is complete.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from impact_gym import ENV_ID

from .sweep_config import Heldout, SweepConfig, apply_overrides

METRICS = ("peak_force_ratio", "return", "bottomed_out")


@dataclass(frozen=True)
class SweepJob:
    """One training run of a sweep: a configuration (its overrides of the base section) and a seed."""

    config_name: str
    section: dict[str, Any]  # the rl-zoo3 section, overrides applied
    seed: int
    run_dir: str
    algo: str
    timesteps: int
    n_envs: int | None
    eval_freq: int
    eval_episodes: int
    heldout: Heldout

    def identity(self) -> dict[str, Any]:
        """What makes a finished run reusable (compared with its ``result.json``)."""
        return json.loads(json.dumps({"config": self.config_name, "section": self.section, "seed": self.seed,
                                      "algo": self.algo, "timesteps": self.timesteps, "n_envs": self.n_envs,
                                      "eval_freq": self.eval_freq, "eval_episodes": self.eval_episodes,
                                      "heldout": asdict(self.heldout)}))


def base_section(cfg: SweepConfig) -> dict[str, Any]:
    from .zoo_config import load_hyperparams

    return load_hyperparams(cfg.algo, cfg.hyperparams)


def plan_jobs(cfg: SweepConfig, seeds: list[int], out: str | Path) -> list[SweepJob]:
    """Configurations x seeds, configuration-major (the order of ``sweep.json``)."""
    base = base_section(cfg)
    jobs = []
    for name, overrides in cfg.configurations().items():
        section = apply_overrides(base, overrides)
        for s in seeds:
            jobs.append(SweepJob(name, section, s, str(Path(out) / "runs" / name / f"seed_{s}"), cfg.algo,
                                 cfg.timesteps, cfg.n_envs, cfg.eval_freq, cfg.eval_episodes, cfg.heldout))
    return jobs


def _write_json(path: Path, obj: Any) -> None:
    from impact_gym.fileio import atomic_write

    with atomic_write(path) as fh:
        fh.write(json.dumps(obj, indent=1, allow_nan=True))


def finished_result(job: SweepJob) -> dict[str, Any] | None:
    """The ``result.json`` of a finished run of this job, ``None`` when it has none; ``ValueError`` for one
    written for another configuration, seed or budget."""
    path = Path(job.run_dir) / "result.json"
    if not path.is_file():
        return None
    result = json.loads(path.read_text())
    if result.get("job") != job.identity():
        raise ValueError(f"{path} was written by another sweep (configuration, seed, budget or held-out suite "
                         "differ): use another --out, or delete that run to train it again")
    return result


def heldout_scores(model_dir: str | Path, heldout: Heldout) -> dict[str, dict[str, float]]:
    """Per track: the run's mean peak-force ratio, mean return and bottom-out fraction on its held-out suite."""
    import numpy as np

    from impact_gym.baselines.evaluate import evaluate
    from impact_gym.baselines.tracks import get_track

    out = {}
    for name in heldout.tracks:
        track = get_track(name)
        run = evaluate([str(model_dir)], track.suite(heldout.episodes), progress=False, keep_traces=False,
                       env_kwargs={"realism": track.realism})
        recs = run.records
        out[name] = {"peak_force_ratio": float(np.mean([r["peak_force_ratio"] for r in recs])),
                      "return": float(np.mean([r["return"] for r in recs])),
                      "bottomed_out": float(np.mean([bool(r["bottomed_out"]) for r in recs])),
                      "n": len(recs)}
    return out


def _trained_steps(run_dir: Path) -> int:
    """Env steps of the model saved in ``run_dir`` (0: none); trained before being cut off, if the sweep was."""
    meta = run_dir / "agent.json"
    if not (meta.is_file() and (run_dir / "model.zip").is_file() and (run_dir / "vecnormalize.json").is_file()):
        return 0
    return int(json.loads(meta.read_text()).get("num_timesteps", 0))


def run_job(job: SweepJob) -> dict[str, Any]:
    """Train one run (or take its finished result), score it on the held-out suite; the task of a backend."""
    import yaml

    from .train import train

    done = finished_result(job)
    if done is not None:
        return {**done, "reused": True}
    run_dir = Path(job.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    conf = run_dir / "hyperparams.yml"
    conf.write_text(yaml.safe_dump({ENV_ID: job.section}, sort_keys=False))
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    steps = _trained_steps(run_dir)
    if steps < job.timesteps:  # new, or cut off after a checkpoint: continue from it
        train(job.algo, job.timesteps, job.seed, run_dir, conf_file=conf, resume=run_dir if steps else None,
              n_envs=job.n_envs, eval_freq=job.eval_freq, eval_episodes=job.eval_episodes,
              checkpoint_freq=max(job.timesteps // 4, 1), progress_bar=False, tensorboard=False)
    curve_path = run_dir / "learning_curve.json"
    curve = json.loads(curve_path.read_text()) if curve_path.is_file() else []
    result = {"job": job.identity(), "config": job.config_name, "seed": job.seed, "run_dir": str(run_dir),
              "heldout": heldout_scores(run_dir, job.heldout), "learning_curve": curve}
    _write_json(run_dir / "result.json", result)
    return {**result, "reused": False}


def aggregate(results: list[dict[str, Any]], tracks: tuple[str, ...]) -> dict[str, Any]:
    """``{config: {track: {metric: seed_summary}}}`` over the seeds of every configuration."""
    from impact_gym.baselines.seed_stats import seed_summary

    out: dict[str, Any] = {}
    for name in dict.fromkeys(r["config"] for r in results):
        mine = [r for r in results if r["config"] == name]
        out[name] = {t: {m: seed_summary([r["heldout"][t][m] for r in mine]) for m in METRICS} for t in tracks}
    return out


def curve_bands(results: list[dict[str, Any]]) -> dict[str, Any]:
    """``{config: {metric: curve_band}}`` of the learning curves (mean return and peak ratio per evaluation)."""
    from impact_gym.baselines.seed_stats import curve_band

    out: dict[str, Any] = {}
    for name in dict.fromkeys(r["config"] for r in results):
        curves = [r["learning_curve"] for r in results if r["config"] == name and r["learning_curve"]]
        if not curves:
            continue
        out[name] = {m: curve_band([([c["timesteps"] for c in cv], [c[k] for c in cv]) for cv in curves])
                     for m, k in (("return", "mean_return"), ("peak_force_ratio", "mean_peak_force_ratio"))}
    return out


def summary_markdown(agg: dict[str, Any]) -> str:
    """IQM [95 % CI] over seeds, one row per configuration and track."""
    def cell(s: dict[str, Any]) -> str:
        return f"{s['iqm']:.3f} [{s['ci_low']:.3f}, {s['ci_high']:.3f}]"

    lines = ["| configuration | track | seeds | peak / oracle: IQM [95 % CI] | return: IQM [95 % CI] | "
             "bottomed out (fraction): IQM [95 % CI] |", "|---|---|---:|---:|---:|---:|"]
    for name, tracks in agg.items():
        for track, m in tracks.items():
            lines.append(f"| {name} | {track} | {m['return']['n']} | {cell(m['peak_force_ratio'])} | "
                         f"{cell(m['return'])} | {cell(m['bottomed_out'])} |")
    return "\n".join(lines) + "\n"


def run_sweep(cfg: SweepConfig, seeds: list[int], out: str | Path, workers: int | None = None,
              ray: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Every job on the backend, then ``sweep.json``, ``summary.md`` (and ``curves.png``) in ``out``."""
    from impact_gym.baselines.evaluate import progress_bar
    from impact_gym.baselines.parallel import make_backend, ordered_map
    from impact_gym.fileio import atomic_write

    out = Path(out)
    jobs = plan_jobs(cfg, seeds, out)
    for job in jobs:  # a stale result is an error before anything trains
        finished_result(job)
    backend = make_backend(workers=workers, ray=ray)
    prog = progress_bar(progress, len(jobs), "sweep")
    try:
        def advance(i: int, res: dict[str, Any]) -> None:
            if prog is not None:
                prog.update(prog.task_ids[0], advance=1, what=f"{res['config']} seed {res['seed']}")

        results = ordered_map(run_job, jobs, backend, on_result=advance)
    finally:
        backend.close()
        if prog is not None:
            prog.stop()
    agg = aggregate(results, cfg.heldout.tracks)
    bands = curve_bands(results)
    summary = {"meta": {"config_file": str(cfg.path), "algo": cfg.algo, "seeds": seeds,
                        "timesteps": cfg.timesteps, "heldout": asdict(cfg.heldout),
                        "reused_runs": sum(bool(r.get("reused")) for r in results),
                        "statistics": "IQM over seeds, 95 % percentile bootstrap (impact_gym.baselines.seed_stats)"},
               "configurations": cfg.configurations(), "runs": results, "aggregate": agg, "curves": bands}
    _write_json(out / "sweep.json", summary)
    with atomic_write(out / "summary.md") as fh:
        fh.write(summary_markdown(agg))
    if bands:
        from .learning_curve import plot_curve_bands

        plot_curve_bands(bands, out / "curves.png")
    return summary
