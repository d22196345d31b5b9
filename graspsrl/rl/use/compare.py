"""Paired comparison of policies on the same bins: ``graspsrl compare --a REC... --b REC...``.

Each ``REC`` is an ``rl eval`` recording (``RUN/episodes`` for an actor,
``RUN/episodes-<policy>`` for a script), or an evaluation's JSON (``rl eval --json``'s output
saved to a file, an experiment's ``ROOT/eval/*.json``) that holds its ``per_episode``
outcomes: no frames needed. Episodes are matched by bin: episode *k* of a
recording played with ``--seed S`` starts from the bin ``bin_seed(S, k)``
(:mod:`graspsrl.rl.use.evaluate`), and each stored episode keeps its reset seed. Several
recordings on one side (two seeds of one configuration, or ``--seed 7`` and ``--seed 8``
recordings covering more bins) are averaged per bin; only the bins both sides played count.
A recording of the paper's protocol (``rl eval --bin-trials 10``: ten trials in each
persisting bin) is matched the same way, bin by bin, with each bin's success the fraction of
its trials won; every recording compared must use the same protocol.

:func:`compare` returns one JSON object (the command prints it):

- ``a_rate`` / ``b_rate``: target success of each side over the common bins;
- ``difference``: ``a_rate - b_rate`` (percentage points / 100), with a 95 % interval from
  a paired bootstrap over bins (10,000 resamples of the bin indices, seeded); the bins are
  the unit, so two seeds on the same bins are not counted as independent trials;
- ``discordant``: where each side played each bin once, the bins only ``a`` wins and only
  ``b`` wins, with McNemar's exact two-sided p-value (a binomial test on those bins).

``--bands 4,8`` adds ``wall_bands``: the same comparison within bands of the target's
start distance to the bin's nearest wall (below 4 cm, 4–8 cm, beyond; each band's bins,
rates, and paired difference with its interval over the band's bins). The distances come from
the evaluation JSONs that keep ``per_episode.wall_cm`` (``rl eval --json``), on either side or
named with ``--walls FILE.json``: it is a property of the bin, so one evaluation of the same
bins serves every policy, the scripts' older records included.

``--by-run`` treats each recording as one training run and adds the spread between runs,
which the bins' interval leaves out (two training seeds of one configuration can differ by
5 points on the same bins). It needs every recording to cover the common bins, and adds:

- ``run_rates``: each run's success over the common bins, per side;
- ``difference_ci95_by_run``: a two-level bootstrap; each resample draws each side's runs
  with replacement, then the bins (the same draw for both sides), and averages;
- ``welch``: Welch's t-test on the per-run rates (two-sided p, and the 95 % interval of the
  difference of the means), the textbook test for a handful of training seeds per arm.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from graspsrl.datasets import open_dataset
from graspsrl.errors import ConfigError


def successes(url: str) -> tuple[np.ndarray, np.ndarray, int]:
    """``(seeds (B,) int64, success (B,) float64, K)`` of a recording's (or an evaluation
    JSON's) bins, in order.

    ``K`` is the recording's ``bin_trials`` (1 when it played a fresh bin per episode). With
    ``K`` > 1 (the paper's protocol, ``rl eval --bin-trials``) each bin is ``K`` consecutive
    episodes in one persisting pile: its seed is its first episode's reset seed, and its
    success the fraction of its ``K`` trials that succeeded.
    """
    if str(url).endswith(".json"):
        k, seeds, wins = _from_json(url)
    else:
        ds = open_dataset(url)
        k = int(ds.config.get("bin_trials", 1))
        seeds = np.array([e.seed for e in ds.episodes], np.int64)
        wins = np.array([float(e.success) for e in ds.episodes])
    if k > 1:
        if len(wins) % k:
            raise ConfigError(f"{url} has {len(wins)} episodes, not whole bins of {k}")
        seeds, wins = seeds[::k], wins.reshape(-1, k).mean(axis=1)
    return seeds, wins, k


def _from_json(path: str) -> tuple[int, np.ndarray, np.ndarray]:
    """``(K, seeds, success)`` per episode of an evaluation JSON's ``per_episode``, the bin's
    seed standing for each of its K trials' (as a recording's first episode's reset seed)."""
    from graspsrl.config import load_file

    data = load_file(path)
    per = data.get("per_episode")
    if not isinstance(per, dict) or not per.get("success"):
        raise ConfigError(
            f"{path} holds no per_episode outcomes (evaluated before they were kept: "
            "evaluate it again, or compare its recording)"
        )
    if any(s is None for s in per["bin_seed"]):
        raise ConfigError(f"{path} was not played on paired bins (rl eval --unpaired)")
    return (
        int(data.get("bin_trials", 1)),
        np.array(per["bin_seed"], np.int64),
        np.array(per["success"], np.float64),
    )


def per_run(urls: Sequence[str]) -> list[dict[int, float]]:
    """Per recording: bin seed → its success (the mean, if it played a bin twice).

    Every recording must use the same protocol (``bin_trials``): the first bins of the
    paper's protocol share their seeds with fresh-bin episodes, so mixing them would pair
    unlike things.
    """
    runs, protocols = [], set()
    for u in urls:
        seeds, oks, k = successes(u)
        protocols.add(k)
        if len(protocols) > 1:
            raise ConfigError(f"{u} has bin_trials {k}; the others {sorted(protocols - {k})}")
        wins: dict[int, list[float]] = {}
        for seed, ok in zip(seeds, oks, strict=True):
            wins.setdefault(int(seed), []).append(float(ok))
        runs.append({s_: float(np.mean(v)) for s_, v in wins.items()})
    return runs


def side(runs: list[dict[int, float]]) -> dict[int, float]:
    """Bin seed → mean success over the recordings that played that bin."""
    wins: dict[int, list[float]] = {}
    for run in runs:
        for k, ok in run.items():
            wins.setdefault(k, []).append(ok)
    return {k: float(np.mean(v)) for k, v in wins.items()}


def run_matrix(urls: Sequence[str], runs: list[dict[int, float]], common: list[int]) -> np.ndarray:
    """``(runs, bins)`` success of each recording on the ``common`` bins (one play each)."""
    rows = []
    for u, wins in zip(urls, runs, strict=True):
        missing = [k for k in common if k not in wins]
        if missing:
            raise ConfigError(f"{u} did not play {len(missing)} of the common bins")
        rows.append([wins[k] for k in common])
    return np.array(rows)


def by_run(
    ma: np.ndarray, mb: np.ndarray, resamples: int, rng: np.random.Generator
) -> dict[str, Any]:
    """The two-level bootstrap and Welch's test over runs; ``ma``/``mb``: (runs, bins)."""
    from scipy import stats

    from graspsrl.core.stats import two_level_bootstrap

    diffs = two_level_bootstrap(ma, mb, resamples=resamples, rng=rng)
    lo, hi = np.quantile(diffs, [0.025, 0.975])
    out: dict[str, object] = {
        "run_rates": {"a": ma.mean(1).round(4).tolist(), "b": mb.mean(1).round(4).tolist()},
        "difference_ci95_by_run": [round(float(lo), 4), round(float(hi), 4)],
    }
    ra_, rb_ = ma.mean(1), mb.mean(1)
    if len(ma) >= 2 and len(mb) >= 2 and np.ptp(ra_) + np.ptp(rb_) > 0:  # runs that differ
        t = stats.ttest_ind(ra_, rb_, equal_var=False)
        ci = t.confidence_interval(0.95)
        out["welch"] = {
            "t": round(float(t.statistic), 3),
            "df": round(float(t.df), 2),
            "p": round(float(t.pvalue), 4),
            "difference_ci95": [round(float(ci.low), 4), round(float(ci.high), 4)],
        }
    return out


def mcnemar_p(b: int, c: int) -> float:
    """Exact two-sided McNemar p-value for ``b`` and ``c`` discordant pairs (statsmodels)."""
    from graspsrl.core.stats import mcnemar_exact

    return mcnemar_exact(b, c)


def wall_cm(urls: Sequence[str]) -> dict[int, float]:
    """Bin seed → the target's start distance to the bin's nearest wall [cm], from every
    evaluation JSON in ``urls`` that keeps ``per_episode.wall_cm`` (recordings and older
    JSONs have none and are passed over). It is a property of the bin, the same for every
    policy; a bin given two distances (another world) is an error. With ``bin_trials`` K > 1
    a bin's distance is its first trial's."""
    from graspsrl.config import load_file

    out: dict[int, float] = {}
    for u in urls:
        if not str(u).endswith(".json"):
            continue
        data = load_file(u)
        per = data.get("per_episode") or {}
        walls, seeds = per.get("wall_cm"), per.get("bin_seed")
        if not walls or not seeds:
            continue
        k = int(data.get("bin_trials", 1))
        for seed, cm in zip(seeds[::k], walls[::k], strict=True):
            if seed is None or cm is None:
                continue
            if int(seed) in out and abs(out[int(seed)] - float(cm)) > 0.05:
                raise ConfigError(
                    f"{u}: bin {seed} has its target {cm} cm from a wall, another file "
                    f"{out[int(seed)]} cm: not the same world"
                )
            out[int(seed)] = float(cm)
    return out


def banded(
    wa: np.ndarray,
    wb: np.ndarray,
    common: list[int],
    walls: dict[int, float],
    edges: Sequence[float],
    resamples: int,
    seed: int,
) -> list[dict[str, Any]]:
    """The comparison within each band ``[lo, hi)`` of the bins' ``wall_cm`` (band edges
    ``edges`` [cm], ascending; the first band starts at −∞, the last ends at +∞): its bins,
    both sides' rates and the paired difference with its bootstrap interval over the band's
    bins."""
    from graspsrl.core.stats import paired_difference_ci

    missing = [k for k in common if k not in walls]
    if missing:
        raise ConfigError(
            f"{len(missing)} of the {len(common)} common bins have no wall_cm: name an "
            "evaluation JSON of the same bins that keeps it (rl eval --json, after 2026-12-25) "
            "with --walls"
        )
    cuts = [float(e) for e in edges]
    if not cuts or any(b <= a for a, b in zip(cuts[:-1], cuts[1:], strict=False)):
        raise ConfigError(f"--bands takes ascending band edges in cm, got {list(edges)}")
    lows, highs = [-np.inf, *cuts], [*cuts, np.inf]
    cm = np.array([walls[k] for k in common])
    out = []
    for lo, hi in zip(lows, highs, strict=True):
        inside = (cm >= lo) & (cm < hi)
        row: dict[str, Any] = {"band_cm": [None if lo == -np.inf else lo,
                                           None if hi == np.inf else hi],
                               "bins": int(inside.sum())}  # fmt: skip
        if inside.any():
            xa, xb = wa[inside], wb[inside]
            lo_ci, hi_ci, _ = paired_difference_ci(xa, xb, resamples=resamples, seed=seed)
            row |= {
                "a_rate": round(float(xa.mean()), 4),
                "b_rate": round(float(xb.mean()), 4),
                "difference": round(float(xa.mean() - xb.mean()), 4),
                "difference_ci95": [round(float(lo_ci), 4), round(float(hi_ci), 4)],
            }
        out.append(row)
    return out


def compare(
    a: Sequence[str],
    b: Sequence[str],
    *,
    resamples: int = 10_000,
    seed: int = 0,
    runs: bool = False,
    bands: Sequence[float] | None = None,
    walls: Sequence[str] = (),
) -> dict[str, Any]:
    """Side ``a`` against side ``b`` (recordings) on their common bins; see the module doc.
    ``runs``: each recording is one training run (``--by-run``). ``bands`` (edges in cm):
    also compare within bands of the target's distance to the nearest wall, read from the
    evaluation JSONs among ``a``, ``b`` and ``walls`` (:func:`wall_cm`)."""
    if not a or not b:
        raise ConfigError("compare needs recordings on both sides: --a REC... --b REC...")
    if resamples < 100:
        raise ConfigError(f"--resamples must be >= 100, got {resamples}")
    both = per_run([*a, *b])  # one protocol on both sides
    runs_a, runs_b = both[: len(a)], both[len(a) :]
    side_a, side_b = side(runs_a), side(runs_b)
    common = sorted(set(side_a) & set(side_b))
    if not common:
        raise ConfigError("the two sides share no bin (were they played with --seed?)")
    wa = np.array([side_a[k] for k in common])
    wb = np.array([side_b[k] for k in common])
    n = len(common)
    from graspsrl.core.stats import paired_difference_ci

    rng = np.random.default_rng(seed)
    lo, hi, diffs = paired_difference_ci(wa, wb, resamples=resamples, seed=seed)
    out: dict[str, Any] = {
        "bins": int(n),
        "a": list(a),
        "b": list(b),
        "a_rate": round(float(wa.mean()), 4),
        "b_rate": round(float(wb.mean()), 4),
        "difference": round(float(wa.mean() - wb.mean()), 4),
        "difference_ci95": [round(float(lo), 4), round(float(hi), 4)],
        "p_difference_le_0": round(float((diffs <= 0).mean()), 4),
    }
    if set(wa) <= {0.0, 1.0} and set(wb) <= {0.0, 1.0}:  # one play per bin and side
        only_a, only_b = int(((wa == 1) & (wb == 0)).sum()), int(((wa == 0) & (wb == 1)).sum())
        out["discordant"] = {
            "only_a": only_a,
            "only_b": only_b,
            "mcnemar_p": mcnemar_p(only_a, only_b),
        }
    if runs:
        ma, mb = run_matrix(a, runs_a, common), run_matrix(b, runs_b, common)
        out |= by_run(ma, mb, resamples, rng)
    if bands is not None:
        where = wall_cm([*a, *b, *walls])
        out["wall_bands"] = banded(wa, wb, common, where, bands, resamples, seed)
    return out
