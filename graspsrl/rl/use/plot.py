"""Success curves of RL runs, drawn like the paper's results figure (matplotlib).

For each run the ``eval`` rows of ``metrics.jsonl`` give one point per evaluation:
y = the mean over robots of their latest success rate (the paper's "average of the last
success rates produced by each robot"); x = the learner step of the evaluated weights
(``x="steps"``, the paper's axis) or the transitions the robots had collected online
(``x="transitions"``; a replay prefilled from a dataset is not counted there, and the
legend states its size) or the run's wall-clock time (``x="time"``: minutes of the run's own
time, summed over its resumes, from each row's ``time_s``). Each run is drawn twice in one
colour: the raw curve, light, and a trailing moving average, bold (the window is stated in
the legend). Horizontal dashed lines mark baselines (e.g. the scripted policies on the same
test objects).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.run import METRICS_FILE, read_run

X_AXES = ("steps", "transitions", "time")
X_LABELS = {
    "steps": "learner steps",
    "transitions": "transitions collected online",
    "time": "wall-clock time of the run [min]",
}
SIZE_INCHES = (9.6, 6.0)
DPI = 100
"""A figure is 960 × 600 pixels."""


def eval_curve(run: str | Path, x: str = "steps") -> tuple[np.ndarray, np.ndarray]:
    """``(x (N,), mean success rate (N,))`` of a run's evaluations, in logged order.

    ``x``: ``steps`` (learner updates), ``transitions`` (collected online; rows logged
    before that field existed fall back to the learner step) or ``time`` (minutes of the
    run's wall-clock time, resumes summed: ``time_s`` / 60).
    """
    if x not in X_AXES:
        raise ConfigError(f"unknown x axis {x!r}; known: {', '.join(X_AXES)}")
    path = Path(run) / METRICS_FILE
    read_run(run)
    if not path.is_file():
        raise ArtifactError(f"RL run {run} has no {METRICS_FILE}")
    xs, rates = [], []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        row = json.loads(line)
        if row.get("event") == "eval" and row.get("mean_success_rate") is not None:
            if x == "time":
                if row.get("time_s") is None:
                    raise ArtifactError(f"RL run {run}: an eval row without time_s")
                xs.append(float(row["time_s"]) / 60.0)
                rates.append(float(row["mean_success_rate"]))
                continue
            key = "online_transitions" if x == "transitions" else "step"
            xs.append(float(row.get(key, row["step"])))
            rates.append(float(row["mean_success_rate"]))
    return np.asarray(xs), np.asarray(rates)


def default_window(points: int) -> int:
    """The moving average's default window for a curve of ``points`` evaluations: a tenth
    of it, but at least 3 (a cpu-scale run with one robot has ~10-30 evaluations, where a
    tenth would not smooth at all), and never more than the curve."""
    return max(1, min(points, max(3, points // 10)))


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` points (fewer at the start): ``(N,) -> (N,)``."""
    if len(values) == 0:
        return values
    csum = np.cumsum(np.insert(values.astype(np.float64), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)


def plot_runs(
    runs: Sequence[str | Path],
    out: str | Path,
    *,
    baseline: float | None = None,
    baselines: Mapping[str, float] | None = None,
    window: int | None = None,
    labels: Sequence[str] | None = None,
    x: str = "steps",
    title: str | None = None,
) -> Path:
    """Draw the runs' success curves into PNG ``out`` (960 × 600); returns its path.

    ``window``: points in the moving average (default: :func:`default_window`).
    ``baseline`` draws one dashed line labelled "scripted"; ``baselines`` any number of
    labelled ones.
    """
    if not runs:
        raise ArtifactError("plot needs at least one RL run")
    names = list(labels) if labels is not None else [_label(r) for r in runs]
    lines = dict(baselines or {})
    if baseline is not None:
        lines["scripted"] = baseline
    return plot_groups(
        {name: [run] for name, run in zip(names, runs, strict=True)},
        out,
        baselines=lines,
        window=window,
        x=x,
        title=title,
    )


def mean_curve(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    """Seeds of one cell on a common x: ``(x (N,), mean (N,), low (N,), high (N,))``.

    The x grid is the union of the curves' x up to the shortest curve's end; each curve is
    linearly interpolated onto it; low/high are the seeds' min and max (the band).
    """
    usable = [(xs, ys) for xs, ys in curves if len(xs)]
    if not usable:
        empty = np.zeros(0)
        return empty, empty, empty, empty
    if len(usable) == 1:
        xs, ys = usable[0]
        return xs, ys, ys, ys
    end = min(float(xs[-1]) for xs, _ in usable)
    grid = np.unique(np.concatenate([xs[xs <= end] for xs, _ in usable]))
    stacked = np.stack([np.interp(grid, xs, ys) for xs, ys in usable])
    return grid, stacked.mean(axis=0), stacked.min(axis=0), stacked.max(axis=0)


def plot_groups(
    groups: Mapping[str, Sequence[str | Path]],
    out: str | Path,
    *,
    baselines: Mapping[str, float] | None = None,
    window: int | None = None,
    x: str = "steps",
    title: str | None = None,
) -> Path:
    """The paper's figure style: per group (a cell's seeds) a light raw line (the seeds'
    mean), a bold moving average of ``window`` evaluations and, for several seeds, a band
    (min–max over seeds); dashed baselines. PNG ``out``, 960 × 600; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not groups or not any(groups.values()):
        raise ArtifactError("plot needs at least one RL run")
    out_path = Path(out)
    if out_path.suffix.lower() != ".png":
        raise ArtifactError(f"{out_path}: expected a .png path")
    curves = {name: mean_curve([eval_curve(r, x) for r in runs]) for name, runs in groups.items()}
    longest = max(len(c[0]) for c in curves.values())
    window = window or default_window(longest)
    lines = dict(baselines or {})

    fig, ax = plt.subplots(figsize=SIZE_INCHES, dpi=DPI)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (name, (xs, ys, lo, hi)) in enumerate(curves.items()):
        colour = colours[k % len(colours)]
        seeds = len(groups[name])
        tag = f"{name} ({len(xs)} evals" + (f", {seeds} seeds)" if seeds > 1 else ")")
        if len(xs) >= 2:
            if seeds > 1:
                ax.fill_between(xs, lo, hi, color=colour, alpha=0.12, linewidth=0)
            ax.plot(xs, ys, color=colour, alpha=0.3, linewidth=1)
            ax.plot(xs, moving_average(ys, window), color=colour, linewidth=2.5, label=tag)
        else:
            ax.plot(xs, ys, "o", color=colour, label=tag)
    greys = ("0.35", "0.6", "0.15", "0.8")
    for k, (name, value) in enumerate(lines.items()):
        ax.axhline(value, color=greys[k % len(greys)], linestyle="--", linewidth=1.5,
                   label=f"{name} {value:.1%}")  # fmt: skip
    ax.set_xlabel(X_LABELS[x])
    ax.set_ylabel("success rate (mean of each robot's latest evaluation)")
    ax.yaxis.set_major_formatter(matplotlib.ticker.PercentFormatter(1.0))
    tops = [float(c[3].max()) for c in curves.values() if len(c[3])]
    top = max(tops + list(lines.values()) + [0.1])
    ax.set_ylim(0.0, min(1.0, top * 1.15))
    ax.set_xlim(left=0.0)
    ax.grid(alpha=0.25)
    ax.legend(loc="upper left", fontsize=8, title=f"bold: moving average of {window} evals",
              title_fontsize=8)  # fmt: skip
    if title:
        ax.set_title(title, fontsize=10)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out_path, dpi=DPI)
    plt.close(fig)
    return out_path


def _label(run: str | Path) -> str:
    spec = read_run(run)
    enc = spec.encoder
    model = enc.model if enc.kind == "srl" else enc.kind
    prefill = spec.prefill.transitions if spec.prefill is not None else 0
    extra = f", prefill {prefill:,}" if prefill else ""
    return f"{Path(run).name}: {spec.rl.algo} {model} {spec.rl.level}{extra}"
