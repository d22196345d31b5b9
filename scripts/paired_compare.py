"""Paired comparison of policies on the same bins: `paired_compare.py --a REC... --b REC...`.

Each ``REC`` is an ``rl eval`` recording (``RUN/episodes`` for an actor,
``RUN/episodes-<policy>`` for a script), played with the same ``--seed``: episode *k* of
every recording starts from the same bin (``episode_seed(seed, k)``, checked here). Several
recordings on one side (e.g. two seeds of one configuration) are averaged per bin.

Prints one JSON object:

- ``a_rate`` / ``b_rate``: target success of each side over the common bins;
- ``difference``: ``a_rate - b_rate`` (percentage points / 100), with a 95 % interval from
  a paired bootstrap over bins (10,000 resamples of the bin indices, seeded); the bins are
  the unit, so two seeds on the same bins are not counted as independent trials;
- ``discordant``: for one recording per side, the bins only ``a`` wins and only ``b`` wins,
  with McNemar's exact two-sided p-value (a binomial test on the discordant bins).
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from graspsrl.datasets.reader import open_dataset


def successes(url: str) -> tuple[np.ndarray, np.ndarray]:
    """``(seeds (N,) int64, success (N,) float64)`` of a recording's episodes, in order."""
    ds = open_dataset(url)
    seeds = np.array([e.seed for e in ds.episodes], np.int64)
    return seeds, np.array([float(e.success) for e in ds.episodes])


def side(urls: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The per-bin mean success of recordings on the same bins, truncated to the shortest."""
    runs = [successes(u) for u in urls]
    n = min(len(s) for s, _ in runs)
    seeds = runs[0][0][:n]
    for (s, _), u in zip(runs, urls, strict=True):
        if not np.array_equal(s[:n], seeds):
            raise SystemExit(f"error: {u} was not played on the same bins as {urls[0]}")
    return seeds, np.mean([ok[:n] for _, ok in runs], axis=0)


def mcnemar_p(b: int, c: int) -> float:
    """Exact two-sided McNemar p-value for ``b`` and ``c`` discordant pairs."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", nargs="+", required=True)
    ap.add_argument("--b", nargs="+", required=True)
    ap.add_argument("--resamples", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    seeds_a, a = side(args.a)
    seeds_b, b = side(args.b)
    n = min(len(a), len(b))
    if not np.array_equal(seeds_a[:n], seeds_b[:n]):
        raise SystemExit("error: the two sides were not played on the same bins (--seed)")
    a, b = a[:n], b[:n]
    rng = np.random.default_rng(args.seed)
    idx = rng.integers(0, n, size=(args.resamples, n))
    diffs = a[idx].mean(axis=1) - b[idx].mean(axis=1)
    lo, hi = np.quantile(diffs, [0.025, 0.975])
    out: dict[str, object] = {
        "bins": int(n),
        "a": args.a,
        "b": args.b,
        "a_rate": round(float(a.mean()), 4),
        "b_rate": round(float(b.mean()), 4),
        "difference": round(float(a.mean() - b.mean()), 4),
        "difference_ci95": [round(float(lo), 4), round(float(hi), 4)],
        "p_difference_le_0": round(float((diffs <= 0).mean()), 4),
    }
    if len(args.a) == 1 and len(args.b) == 1:
        only_a, only_b = int(((a == 1) & (b == 0)).sum()), int(((a == 0) & (b == 1)).sum())
        out["discordant"] = {
            "only_a": only_a,
            "only_b": only_b,
            "mcnemar_p": mcnemar_p(only_a, only_b),
        }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
