"""Statistics over seeds: interquartile mean and percentile-bootstrap confidence intervals, as rliable reports
them (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice"), on scipy alone.

- ``iqm(x)``: the mean of the middle 50 % of the values (``scipy.stats.trim_mean(x, 0.25)``: a quarter of the
  values cut at each end, rounded down; rliable's definition). Less sensitive to one bad seed than the mean,
  less wasteful than the median.
- ``bootstrap_ci(x, statistic)``: the 95 % percentile-bootstrap interval of ``statistic`` over the values
  (``scipy.stats.bootstrap``, resampling the seeds with replacement; rliable's default interval), seeded so
  a report is reproducible. A single value has no interval (``nan``); identical values give a zero-width one.
- ``seed_summary(x)``: n, mean, IQM, its interval, standard deviation, min and max, as one JSON-ready dict.
- ``curve_band(curves)``: learning curves of several seeds (``[(steps, values), ...]``) on their common steps:
  the IQM and its interval at every step (the band of a learning-curve figure).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
N_RESAMPLES = 10_000


def _values(x: Sequence[float] | np.ndarray, what: str = "values") -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if a.size == 0:
        raise ValueError(f"{what}: no values")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: every value must be finite, got {a.tolist()}")
    return a


def iqm(x: Sequence[float] | np.ndarray, axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: ``trim_mean(x, 0.25)`` (vectorised over ``axis`` for the bootstrap)."""
    if axis is None:
        return float(stats.trim_mean(_values(x), 0.25))
    return stats.trim_mean(x, 0.25, axis=axis)


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis)


STATISTICS: dict[str, Callable[..., Any]] = {"iqm": iqm, "mean": _mean}


def bootstrap_ci(x: Sequence[float] | np.ndarray, statistic: str = "iqm", confidence: float = CONFIDENCE,
                 n_resamples: int = N_RESAMPLES, seed: int = 0) -> tuple[float, float]:
    """Percentile-bootstrap ``confidence`` interval of ``statistic`` (``"iqm"`` or ``"mean"``) over ``x``."""
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {sorted(STATISTICS)}, got {statistic!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    a = _values(x)
    if a.size < 2:
        return math.nan, math.nan
    if np.all(a == a[0]):
        return float(a[0]), float(a[0])  # every resample is the same: scipy would warn and give nan
    fn = STATISTICS[statistic]
    res = stats.bootstrap((a,), lambda s, axis: fn(s, axis=axis), vectorized=True, confidence_level=confidence,
                          n_resamples=n_resamples, method="percentile", rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def seed_summary(x: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE, seed: int = 0) -> dict[str, Any]:
    """``{"n", "mean", "iqm", "ci_low", "ci_high", "confidence", "std", "min", "max"}`` of ``x`` (one value a
    seed); the interval is that of the IQM."""
    a = _values(x)
    lo, hi = bootstrap_ci(a, "iqm", confidence, seed=seed)
    return {"n": int(a.size), "mean": float(a.mean()), "iqm": iqm(a), "ci_low": lo, "ci_high": hi,
            "confidence": confidence, "std": float(a.std(ddof=1)) if a.size > 1 else math.nan,
            "min": float(a.min()), "max": float(a.max())}


def curve_band(curves: Sequence[tuple[Sequence[float], Sequence[float]]], confidence: float = CONFIDENCE,
               seed: int = 0) -> dict[str, list[float]]:
    """``{"steps", "iqm", "ci_low", "ci_high", "n"}`` over the steps every curve has (seeds of one configuration
    evaluate at the same steps; a shorter, interrupted run limits the common steps)."""
    if not curves:
        raise ValueError("curve_band: no curves")
    common = set(float(s) for s in curves[0][0])
    for steps, _ in curves[1:]:
        common &= {float(s) for s in steps}
    steps = sorted(common)
    out: dict[str, list[float]] = {"steps": steps, "iqm": [], "ci_low": [], "ci_high": [], "n": []}
    lookup = [dict(zip((float(s) for s in st), vals, strict=True)) for st, vals in curves]
    for s in steps:
        summary = seed_summary([d[s] for d in lookup], confidence, seed)
        for k in ("iqm", "ci_low", "ci_high", "n"):
            out[k].append(summary[k])
    return out
