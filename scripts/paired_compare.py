"""Paired comparison of policies on the same bins: `paired_compare.py --a REC... --b REC...`.

Each ``REC`` is an ``rl eval`` recording (``RUN/episodes`` for an actor,
``RUN/episodes-<policy>`` for a script). Episodes are matched by bin: episode *k* of a
recording played with ``--seed S`` starts from the bin ``episode_seed(S, k)``, and each
stored episode keeps its reset seed. Several recordings on one side (two seeds of one
configuration, or ``--seed 7`` and ``--seed 8`` recordings covering more bins) are averaged
per bin; only the bins both sides played count.

Prints one JSON object:

- ``a_rate`` / ``b_rate``: target success of each side over the common bins;
- ``difference``: ``a_rate - b_rate`` (percentage points / 100), with a 95 % interval from
  a paired bootstrap over bins (10,000 resamples of the bin indices, seeded); the bins are
  the unit, so two seeds on the same bins are not counted as independent trials;
- ``discordant``: where each side played each bin once, the bins only ``a`` wins and only
  ``b`` wins, with McNemar's exact two-sided p-value (a binomial test on those bins).
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from graspsrl.datasets.reader import open_dataset
from graspsrl.errors import GraspSRLError


def successes(url: str) -> tuple[np.ndarray, np.ndarray]:
    """``(seeds (N,) int64, success (N,) float64)`` of a recording's episodes, in order."""
    ds = open_dataset(url)
    seeds = np.array([e.seed for e in ds.episodes], np.int64)
    return seeds, np.array([float(e.success) for e in ds.episodes])


def side(urls: list[str]) -> dict[int, float]:
    """Bin seed → mean success over the recordings that played that bin."""
    wins: dict[int, list[float]] = {}
    for u in urls:
        for seed, ok in zip(*successes(u), strict=True):
            wins.setdefault(int(seed), []).append(float(ok))
    return {k: float(np.mean(v)) for k, v in wins.items()}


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
    try:
        side_a, side_b = side(args.a), side(args.b)
    except GraspSRLError as exc:  # a missing or wrong recording: one line, exit 1
        raise SystemExit(f"error: {exc}") from None
    common = sorted(set(side_a) & set(side_b))
    if not common:
        raise SystemExit("error: the two sides share no bin (were they played with --seed?)")
    a = np.array([side_a[k] for k in common])
    b = np.array([side_b[k] for k in common])
    n = len(common)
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
    if set(a) <= {0.0, 1.0} and set(b) <= {0.0, 1.0}:  # one play per bin and side
        only_a, only_b = int(((a == 1) & (b == 0)).sum()), int(((a == 0) & (b == 1)).sum())
        out["discordant"] = {
            "only_a": only_a,
            "only_b": only_b,
            "mcnemar_p": mcnemar_p(only_a, only_b),
        }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
