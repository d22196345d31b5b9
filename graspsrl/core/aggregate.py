"""Aggregating seeds the way rliable (Agarwal et al., 2021) recommends: the interquartile
mean (IQM) with a stratified-bootstrap 95 % interval, beside the plain mean.

A report's cell is one task, so its score matrix is ``(seeds, 1)`` and the stratified
bootstrap is a bootstrap over seeds. The IQM is rliable's own (``rliable.metrics
.aggregate_iqm``). Its interval is ``scipy.stats.bootstrap`` over the seeds with that
statistic (percentile method, seeded): rliable 1.2's ``library.get_interval_estimates`` runs
on ``arch`` < 8, which does not import beside pandas 3 (the lerobot stack's), and arch 8
refuses rliable's arguments; for one task the two bootstraps are the same procedure
(tests/test_stats.py compares them by hand). Cells with fewer than :data:`MIN_SEEDS`
seeds get no IQM (a quarter trimmed from each end of two seeds is nothing).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

MIN_SEEDS = 3
RESAMPLES = 2000


def success_rates(evals: Sequence[Mapping[str, Any]]) -> list[float]:
    """Each seed's final success rate, from its evaluation records (``successes``,
    ``episodes``); records without episodes are left out."""
    return [int(e["successes"]) / int(e["episodes"]) for e in evals if int(e["episodes"])]


def seed_aggregate(
    scores: Sequence[float], *, resamples: int = RESAMPLES, seed: int = 0
) -> dict[str, Any]:
    """``{"seed_mean", "iqm", "iqm_ci95"}`` of per-seed scores (the IQM keys ``None`` under
    :data:`MIN_SEEDS` seeds); ``{}`` without scores."""
    import numpy as np

    x = np.asarray([float(s) for s in scores], float)
    if x.size == 0:
        return {}
    out: dict[str, Any] = {"seed_mean": float(x.mean()), "iqm": None, "iqm_ci95": None}
    if x.size < MIN_SEEDS:
        return out
    from rliable import metrics
    from scipy import stats

    def iqm(v: Any, axis: int = -1) -> Any:
        v = np.moveaxis(np.asarray(v), axis, -1)
        flat = v.reshape(-1, v.shape[-1])
        got = [metrics.aggregate_iqm(row[:, None]) for row in flat]
        return np.asarray(got).reshape(v.shape[:-1])

    out["iqm"] = float(metrics.aggregate_iqm(x[:, None]))
    if np.ptp(x) == 0:
        out["iqm_ci95"] = [out["iqm"], out["iqm"]]
        return out
    res = stats.bootstrap(
        (x,), iqm, vectorized=True, n_resamples=resamples, method="percentile",
        rng=np.random.default_rng(seed),
    )  # fmt: skip
    out["iqm_ci95"] = [float(res.confidence_interval.low), float(res.confidence_interval.high)]
    return out


def markdown_section(rows: Sequence[Mapping[str, Any]]) -> str:
    """The report's seed aggregate table (rows with an IQM), or ``""`` when none has one."""
    shown = [r for r in rows if r.get("iqm") is not None]
    if not shown:
        return ""
    lines = [
        "",
        f"Seeds aggregated (cells with >= {MIN_SEEDS} seeds; rliable's IQM, stratified "
        "bootstrap 95% CI over seeds):",
        "",
        "| cell | seeds | mean over seeds | IQM | IQM 95% CI |",
        "|---|---|---|---|---|",
    ]
    for r in shown:
        lo, hi = r["iqm_ci95"]
        lines.append(
            f"| {r['group']} | {r['evaluated']} | {r['seed_mean']:.1%} | {r['iqm']:.1%} "
            f"| [{lo:.1%}, {hi:.1%}] |"
        )
    return "\n".join(lines) + "\n"
