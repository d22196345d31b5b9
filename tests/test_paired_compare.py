"""scripts/paired_compare.py's --by-run statistics: the spread between training runs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "paired_compare.py"
spec = importlib.util.spec_from_file_location("paired_compare", SCRIPT)
assert spec is not None and spec.loader is not None
paired_compare = importlib.util.module_from_spec(spec)
spec.loader.exec_module(paired_compare)


def runs(rates: list[float], bins: int, rng: np.random.Generator) -> np.ndarray:
    """(runs, bins) 0/1 successes, run r succeeding with probability rates[r] on each bin."""
    return (rng.random((len(rates), bins)) < np.asarray(rates)[:, None]).astype(float)


def test_identical_runs_add_no_spread() -> None:
    rng = np.random.default_rng(0)
    one = runs([0.3], 600, rng)
    other = runs([0.2], 600, rng)
    a, b = np.repeat(one, 3, axis=0), np.repeat(other, 3, axis=0)
    out = paired_compare.by_run(a, b, 2000, np.random.default_rng(1))
    lo, hi = out["difference_ci95_by_run"]
    diff = one.mean() - other.mean()
    assert lo < diff < hi
    # only the bins vary: about ±1.96·sd of a paired difference of two rates over 600 bins
    assert 0.05 < hi - lo < 0.12
    assert out["run_rates"]["a"] == [round(float(one.mean()), 4)] * 3
    # three equal rates per side: Welch's test has no variance to work with, and is left out
    assert "welch" not in out


def test_spread_between_runs_widens_the_interval() -> None:
    rng = np.random.default_rng(2)
    a = runs([0.15, 0.30, 0.25], 600, rng)  # training seeds far apart
    b = runs([0.20, 0.21, 0.19], 600, rng)
    by_run = paired_compare.by_run(a, b, 2000, np.random.default_rng(3))
    lo, hi = by_run["difference_ci95_by_run"]
    # the same data averaged per bin, resampled over bins only (the default interval)
    pa, pb = a.mean(0), b.mean(0)
    idx = np.random.default_rng(3).integers(0, 600, (2000, 600))
    blo, bhi = np.quantile(pa[idx].mean(1) - pb[idx].mean(1), [0.025, 0.975])
    assert hi - lo > 1.5 * (bhi - blo)
    welch = by_run["welch"]
    ra, rb = a.mean(1), b.mean(1)
    # Welch–Satterthwaite degrees of freedom, by hand
    va, vb = ra.var(ddof=1) / 3, rb.var(ddof=1) / 3
    df = (va + vb) ** 2 / (va**2 / 2 + vb**2 / 2)
    assert abs(welch["df"] - df) < 0.01
    assert abs(welch["t"] - (ra.mean() - rb.mean()) / np.sqrt(va + vb)) < 0.001
    assert welch["p"] > 0.05  # three seeds this far apart do not separate a 3-point gap
