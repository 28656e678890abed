"""Statistics over seeds (baselines.seed_stats) against cases with a known answer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impact_gym.baselines.seed_stats import bootstrap_ci, curve_band, iqm, seed_summary


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    assert iqm([1, 2, 3, 4, 5, 6, 7, 8]) == 4.5  # (3 + 4 + 5 + 6) / 4
    assert iqm([1, 2, 3, 4, 1000]) == 3.0  # one value cut at each end: one bad seed does not move it
    assert iqm(list(range(10))) == 4.5  # 2 cut at each end: mean of 2..7
    assert iqm([7.0]) == 7.0


def test_bootstrap_of_two_values_has_the_exact_percentile_interval() -> None:
    # Resamples of (0, 1) have mean 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4: the 2.5 % and 97.5 %
    # quantiles of that distribution are 0 and 1.
    assert bootstrap_ci([0.0, 1.0], "mean") == (0.0, 1.0)
    assert bootstrap_ci([0.0, 1.0], "iqm") == (0.0, 1.0)  # nothing is cut from two values


def test_bootstrap_of_a_large_normal_sample_matches_the_normal_interval() -> None:
    x = np.random.default_rng(1).normal(2.0, 3.0, size=400)
    lo, hi = bootstrap_ci(x, "mean")
    half = 1.959964 * x.std(ddof=1) / math.sqrt(x.size)
    assert lo == pytest.approx(x.mean() - half, abs=0.1 * half)
    assert hi == pytest.approx(x.mean() + half, abs=0.1 * half)


def test_iqm_interval_covers_the_true_value_about_95_percent_of_the_time() -> None:
    # 10 seeds of a symmetric distribution (true IQM 0): the percentile interval is a little narrow at n = 10
    # (empirical coverage about 0.93 here), never far from its nominal 95 %.
    rng = np.random.default_rng(2)
    covered = [lo <= 0.0 <= hi for lo, hi in
               (bootstrap_ci(rng.normal(size=10), n_resamples=2000, seed=k) for k in range(200))]
    assert 0.86 <= np.mean(covered) <= 0.99


def test_degenerate_and_bad_inputs() -> None:
    assert bootstrap_ci([3.0, 3.0, 3.0]) == (3.0, 3.0)
    assert all(math.isnan(v) for v in bootstrap_ci([3.0]))
    with pytest.raises(ValueError, match="finite"):
        bootstrap_ci([1.0, math.nan])
    with pytest.raises(ValueError, match="no values"):
        iqm([])
    with pytest.raises(ValueError, match="statistic"):
        bootstrap_ci([1.0, 2.0], "median")
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci([1.0, 2.0], confidence=95)


def test_seed_summary_and_reproducibility() -> None:
    x = [1.0, 2.0, 3.0, 4.0, 10.0]
    s = seed_summary(x)
    assert s["n"] == 5 and s["mean"] == 4.0 and s["iqm"] == 3.0 and s["min"] == 1.0 and s["max"] == 10.0
    assert s["ci_low"] <= s["iqm"] <= s["ci_high"]
    assert seed_summary(x) == s  # seeded bootstrap: the same report every time


def test_curve_band_on_the_common_steps() -> None:
    curves = [([0, 10, 20], [1.0, 2.0, 3.0]), ([0, 10, 20], [3.0, 4.0, 5.0]), ([0, 10], [2.0, 3.0])]
    band = curve_band(curves)
    assert band["steps"] == [0.0, 10.0]  # the interrupted third run limits the common steps
    assert band["iqm"] == [2.0, 3.0] and band["n"] == [3, 3]
    assert all(lo <= m <= hi for lo, m, hi in zip(band["ci_low"], band["iqm"], band["ci_high"], strict=True))
