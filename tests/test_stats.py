"""The statistics come from maintained libraries (scipy, statsmodels, rliable); the one
hand-written procedure left, the two-level bootstrap, is shown here to be one scipy lacks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from graspsrl.core.aggregate import markdown_section, seed_aggregate, success_rates
from graspsrl.core.stats import mcnemar_exact, paired_difference_ci, two_level_bootstrap


def test_paired_bootstrap_is_scipys_and_matches_resampling_bins_by_hand() -> None:
    rng = np.random.default_rng(0)
    a = (rng.random(60) < 0.5).astype(float)
    b = (rng.random(60) < 0.3).astype(float)
    lo, hi, reps = paired_difference_ci(a, b, resamples=4000, seed=1)
    assert lo < a.mean() - b.mean() < hi and reps.shape == (4000,)
    idx = np.random.default_rng(2).integers(0, 60, size=(4000, 60))  # bins resampled by hand
    want = np.quantile(a[idx].mean(1) - b[idx].mean(1), [0.025, 0.975])
    assert np.allclose([lo, hi], want, atol=0.03)
    same = paired_difference_ci(a, a, resamples=100)
    assert (same.low, same.high) == (0.0, 0.0)


@pytest.mark.parametrize(("b", "c"), [(0, 0), (1, 0), (3, 7), (10, 2), (25, 25)])
def test_mcnemar_is_statsmodels_exact_binomial_test(b: int, c: int) -> None:
    n = b + c
    old = 1.0 if n == 0 else min(1.0, 2 * sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2**n)
    assert mcnemar_exact(b, c) == pytest.approx(old)
    if n:
        assert mcnemar_exact(b, c) == pytest.approx(stats.binomtest(b, n, 0.5).pvalue)


def test_two_level_bootstrap_is_kept_because_scipy_resamples_one_level() -> None:
    """Two runs per side that agree bin for bin: the runs carry no spread, the bins do.
    scipy's bootstrap over runs (two independent samples) sees none; resampling runs and
    bins together, as a repeat of the experiment would, does."""
    bins = (np.random.default_rng(4).random(40) < 0.5).astype(float)
    ma = np.stack([bins, bins])
    mb = np.stack([np.roll(bins, 1), np.roll(bins, 1)]) * 0.5
    scipy_runs = stats.bootstrap(
        (ma.mean(1), mb.mean(1)), lambda x, y, axis=-1: x.mean(axis) - y.mean(axis),
        n_resamples=500, method="percentile", rng=np.random.default_rng(0),
    ).confidence_interval  # fmt: skip
    assert scipy_runs.high - scipy_runs.low == pytest.approx(0.0, abs=1e-12)
    diffs = two_level_bootstrap(ma, mb, resamples=2000, rng=np.random.default_rng(0))
    lo, hi = np.quantile(diffs, [0.025, 0.975])
    assert hi - lo > 0.1 and lo < ma.mean() - mb.mean() < hi


def test_seed_aggregate_is_rliables_iqm_with_a_bootstrap_over_seeds() -> None:
    from rliable import metrics

    scores = [0.10, 0.20, 0.30, 0.35, 0.40, 0.55, 0.60, 0.95]
    got = seed_aggregate(scores, resamples=2000, seed=0)
    assert got["seed_mean"] == pytest.approx(np.mean(scores))
    assert got["iqm"] == pytest.approx(metrics.aggregate_iqm(np.array(scores)[:, None]))
    assert got["iqm"] == pytest.approx(stats.trim_mean(scores, 0.25))
    lo, hi = got["iqm_ci95"]
    # the stratified bootstrap of one task, by hand: resample the seeds, take the IQM
    rng = np.random.default_rng(5)
    x = np.asarray(scores)
    reps = [stats.trim_mean(x[rng.integers(0, 8, 8)], 0.25) for _ in range(2000)]
    assert np.allclose([lo, hi], np.quantile(reps, [0.025, 0.975]), atol=0.05)
    assert lo <= got["iqm"] <= hi
    assert seed_aggregate([0.2, 0.4])["iqm"] is None  # under 3 seeds: the mean only
    assert seed_aggregate([]) == {}


def test_the_report_section_lists_cells_with_an_iqm() -> None:
    evals = [{"successes": s, "episodes": 10} for s in (2, 3, 5, 4)]
    rates = success_rates(evals)
    assert rates == [0.2, 0.3, 0.5, 0.4]
    rows = [
        {"group": "sae L3 d4pg", "evaluated": 4, **seed_aggregate(rates)},
        {"group": "ae L3 d4pg", "evaluated": 2, **seed_aggregate([0.1, 0.2])},
    ]
    text = markdown_section(rows)
    assert "| sae L3 d4pg | 4 | 35.0% | 35.0% |" in text and "| ae L3 d4pg |" not in text
    assert markdown_section(rows[1:]) == ""
