"""Small statistics every stage reports with, from maintained libraries where they exist.

- :func:`wilson_interval`: the Wilson score interval of a success rate;
- :func:`paired_difference_ci`: a paired bootstrap over bins (``scipy.stats.bootstrap``);
- :func:`mcnemar_exact`: McNemar's exact test (``statsmodels``);
- :func:`two_level_bootstrap`: runs and bins resampled together (hand-written: see why).

scipy and statsmodels are the ``stats`` extra; they are imported when called.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    import numpy as np


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default ``z``).

    The same as ``statsmodels.stats.proportion.proportion_confint(..., method="wilson")``
    (tests/contracts/test_against_libraries.py checks it); ``(0, 1)`` for no trials.
    """
    if trials <= 0:
        return (0.0, 1.0)
    phat = successes / trials
    denom = 1.0 + z * z / trials
    centre = (phat + z * z / (2 * trials)) / denom
    half = z * math.sqrt(phat * (1 - phat) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


class BootstrapCI(NamedTuple):
    """A bootstrap's 95 % interval and its replicates."""

    low: float
    high: float
    replicates: Any  # (resamples,) float64


def paired_difference_ci(
    a: Sequence[float] | np.ndarray,
    b: Sequence[float] | np.ndarray,
    *,
    resamples: int = 10_000,
    seed: int = 0,
) -> BootstrapCI:
    """95 % interval of ``mean(a) - mean(b)`` by a paired bootstrap over the pairs (bins):
    ``scipy.stats.bootstrap(paired=True)``, percentile method, seeded. Data without spread
    (every pair's difference equal) give the point itself."""
    import numpy as np
    from scipy import stats

    x, y = np.asarray(a, float), np.asarray(b, float)
    diff = float(x.mean() - y.mean())
    if x.size < 2 or np.ptp(x - y) == 0:
        return BootstrapCI(diff, diff, np.full(resamples, diff))
    res = stats.bootstrap(
        (x, y),
        lambda u, v, axis=-1: u.mean(axis=axis) - v.mean(axis=axis),
        paired=True,
        vectorized=True,
        n_resamples=resamples,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return BootstrapCI(float(ci.low), float(ci.high), res.bootstrap_distribution)


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """McNemar's exact two-sided p-value from the discordant pairs (statsmodels'
    ``mcnemar(exact=True)``: a binomial test on them; 1.0 without any)."""
    from statsmodels.stats.contingency_tables import mcnemar

    if only_a + only_b == 0:
        return 1.0
    return float(mcnemar([[0, only_a], [only_b, 0]], exact=True).pvalue)


def two_level_bootstrap(ma: Any, mb: Any, *, resamples: int, rng: Any) -> Any:
    """``(resamples,)`` bootstrap replicates of ``mean(A) - mean(B)`` over runs *and* bins:
    each resample draws each side's runs with replacement (rows of ``ma`` (runs_a, bins),
    ``mb`` (runs_b, bins)), then the bins, one draw for both sides.

    Hand-written: ``scipy.stats.bootstrap`` resamples one level (the runs of two independent
    samples, or the pairs of one paired sample), never runs and shared bins together; with
    runs that agree it gives a zero-width interval where the bins still vary
    (tests/test_stats.py shows it).
    """
    import numpy as np

    n = ma.shape[1]
    diffs = np.empty(resamples)
    for r in range(resamples):
        ra = rng.integers(0, len(ma), len(ma))
        rb = rng.integers(0, len(mb), len(mb))
        bins = rng.integers(0, n, n)
        diffs[r] = ma[ra][:, bins].mean() - mb[rb][:, bins].mean()
    return diffs
