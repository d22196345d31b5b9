"""A learning curve with intervals: every kept snapshot of a run on the same paired test bins.

A run's in-training evaluations (``metrics.jsonl``'s ``eval`` rows) are a few episodes a
robot, so at cpu scale its curve is coarse (5 episodes a point in the study rounds). A run
trained with ``snapshot_every`` N keeps the learner's weights every N updates
(``RUN/snapshots/step_NNNNNNN/``, :func:`graspsrl.rl.loop.run_dir.write_snapshot`);
:func:`curve` plays each snapshot's actor, noise-free, on the same ``episodes`` paired test
bins of ``seed`` (``rl eval``'s protocol), so that every point is a rate with its Wilson
interval, the points differ only by the weights, and two points (or two runs on the same
bins) pair bin by bin with ``graspsrl compare``.

Each point is written as it is played, to ``RUN/curve/<tag>/step_NNNNNNN.json`` (``rl
eval``'s JSON with ``per_episode``, the snapshot's ``step``, ``time_s`` and transitions), so
a killed curve resumes at the first snapshot without one; ``RUN/curve/<tag>.json`` holds
the whole curve. The tag is the protocol's: ``n<episodes>-s<seed>`` (``-b<K>`` for K trials
a bin).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from graspsrl.core.files import write_json_atomic
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.run import SNAPSHOT_DIR, SNAPSHOT_FILE, list_snapshots, read_run
from graspsrl.versions import package_versions

CURVE_DIR = "curve"
X_AXES = ("steps", "transitions", "time")
X_LABELS = {
    "steps": "learner steps",
    "transitions": "transitions collected online",
    "time": "wall-clock time of the run [min]",
}
X_KEYS = {"steps": "step", "transitions": "online_transitions", "time": "time_s"}


def curve_tag(episodes: int, seed: int, bin_trials: int = 1) -> str:
    """The protocol's tag: ``n<episodes>-s<seed>`` (``-b<K>`` for K trials a bin)."""
    return f"n{episodes}-s{seed}" + (f"-b{bin_trials}" if bin_trials > 1 else "")


def curve_path(run: str | Path, episodes: int, seed: int, bin_trials: int = 1) -> Path:
    """``RUN/curve/<tag>.json``: the run's curve on that protocol."""
    return Path(run) / CURVE_DIR / f"{curve_tag(episodes, seed, bin_trials)}.json"


def _point(snapshot: dict[str, Any], result: dict[str, Any]) -> dict[str, Any]:
    keep = ("success_rate", "ci95", "episodes", "successes", "target_success_rate",
            "target_ci95", "any_success_rate", "any_ci95", "collisions", "mean_length")  # fmt: skip
    return {
        "step": int(snapshot["step"]),
        "time_s": float(snapshot.get("time_s", 0.0)),
        "transitions": int(snapshot.get("transitions", 0)),
        "online_transitions": int(snapshot.get("online_transitions", 0)),
        **{k: result[k] for k in keep if k in result},
    }


def curve(
    run: str | Path,
    *,
    episodes: int = 50,
    seed: int = 7,
    bin_trials: int = 1,
    every: int = 1,
    say: Callable[[str], None] = lambda line: None,
) -> dict[str, Any]:
    """Evaluate every ``every``-th snapshot of RL run ``run`` (the last always) on
    ``episodes`` paired test bins of ``seed``; returns and writes the curve.

    Returns ``{"run", "episodes", "seed", "bin_trials", "points": [...], "versions",
    "finished"}``; each point has the snapshot's ``step``, ``time_s`` (the run's own
    wall-clock seconds, resumes summed), ``transitions`` and ``online_transitions``, and the
    evaluation's ``success_rate`` (the run's rule) with its Wilson ``ci95``, and the
    target and any-object rates with theirs. Points already played are read back, not
    played again; a run without its snapshots (an experiment's archive keeps none) gives the
    curve it already played at these settings.
    """
    from graspsrl.rl.use.evaluate import check_bin_trials, evaluate

    if every < 1:
        raise ConfigError(f"every must be >= 1, got {every}")
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    check_bin_trials(bin_trials, True, episodes)
    read_run(run)  # a missing or foreign directory fails here, in one line
    found = list_snapshots(Path(run))
    played = curve_path(run, episodes, seed, bin_trials)
    if not found and played.is_file():  # an archived run (no weights): its curve as played
        kept = read_curve(played)
        if kept.get("every", 1) == every:
            return kept
    if not found:
        raise ArtifactError(
            f"RL run {run} has no {SNAPSHOT_DIR}/: train it with --set snapshot_every=N "
            "to keep the learner's weights for a curve"
        )
    chosen = found[::every]
    if chosen[-1] != found[-1]:
        chosen.append(found[-1])
    tag = curve_tag(episodes, seed, bin_trials)
    folder = Path(run) / CURVE_DIR / tag
    points = []
    for k, (step, snap) in enumerate(chosen):
        info = json.loads((snap / SNAPSHOT_FILE).read_text())
        path = folder / f"{snap.name}.json"
        if path.is_file():
            result = json.loads(path.read_text())
        else:
            say(f"curve: snapshot {k + 1}/{len(chosen)} (step {step}), {episodes} episodes")
            t0 = time.perf_counter()
            res = evaluate(run, episodes=episodes, seed=seed, bin_trials=bin_trials,
                           record=False, checkpoint=snap)  # fmt: skip
            result = {**res.to_json(), "snapshot": info,
                      "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
            folder.mkdir(parents=True, exist_ok=True)
            write_json_atomic(path, result)
        points.append(_point(info, result))
    out = {
        "run": str(run),
        "episodes": episodes,
        "seed": seed,
        "bin_trials": bin_trials,
        "every": every,
        "points": points,
        "versions": package_versions(),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    path = curve_path(run, episodes, seed, bin_trials)
    if path.is_file():  # the same points: keep the file (an archived copy stays identical)
        try:
            before = dict(json.loads(path.read_text()))
        except ValueError:
            before = {}
        if before.get("points") == points and before.get("every") == every:
            return before
    write_json_atomic(path, out)
    return out


def read_curve(path: str | Path) -> dict[str, Any]:
    """A curve written by :func:`curve` (its ``<tag>.json``), checked for its points."""
    p = Path(path)
    if not p.is_file():
        raise ArtifactError(f"curve file not found: {p}")
    try:
        data = dict(json.loads(p.read_text()))
    except ValueError as exc:
        raise ArtifactError(f"{p} is not a curve JSON: {exc}") from None
    if not isinstance(data.get("points"), list):
        raise ArtifactError(f"{p} is not a curve JSON (no points)")
    return data


def plot_curves(
    curves: Mapping[str, dict[str, Any]],
    out: str | Path,
    *,
    baselines: Mapping[str, float] | None = None,
    rate: str = "success_rate",
    title: str | None = None,
) -> Path:
    """Each curve against learner steps (left) and the run's wall-clock minutes (right), its
    Wilson 95 % band shaded, the baselines dashed: PNG ``out``, 1,280 px wide and 540 px for
    the panels, with the legend under them (in two columns, taller as entries are added, so
    it never covers a curve); returns it. Up to 10 curves take matplotlib's colour cycle,
    more take ``tab20``'s 20 colours, so no two curves share one.

    ``rate``: ``success_rate`` (each run's own rule), ``target_success_rate`` or
    ``any_success_rate``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if rate not in ("success_rate", "target_success_rate", "any_success_rate"):
        raise ConfigError(
            f"unknown rate {rate!r}; known: success_rate, target_success_rate, any_success_rate"
        )
    if not curves:
        raise ArtifactError("plot needs at least one curve")
    out_path = Path(out)
    if out_path.suffix.lower() != ".png":
        raise ArtifactError(f"{out_path}: expected a .png path")
    band = {"success_rate": "ci95", "target_success_rate": "target_ci95",
            "any_success_rate": "any_ci95"}[rate]  # fmt: skip
    entries = len(curves) + len(baselines or {})
    legend_rows = (entries + 1) // 2
    legend_inches = 0.25 + 0.19 * legend_rows
    fig, axes = plt.subplots(1, 2, figsize=(12.8, 5.4 + legend_inches), dpi=100, sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    if len(curves) > len(colours):
        colours = [matplotlib.colormaps["tab20"](k) for k in range(20)]
    greys = ("0.35", "0.6", "0.15", "0.8")
    top = 0.1
    for ax, x in zip(axes, ("steps", "time"), strict=True):
        for k, (name, data) in enumerate(curves.items()):
            pts: Sequence[dict[str, Any]] = data["points"]
            xs = [p[X_KEYS[x]] / (60.0 if x == "time" else 1.0) for p in pts]
            ys = [p[rate] for p in pts]
            lo = [p[band][0] for p in pts]
            hi = [p[band][1] for p in pts]
            top = max([top, *hi])
            colour = colours[k % len(colours)]
            label = f"{name} ({len(pts)} snapshots × {data['episodes']} bins)"
            ax.fill_between(xs, lo, hi, color=colour, alpha=0.15, linewidth=0)
            ax.plot(xs, ys, "o-", color=colour, linewidth=2, markersize=4, label=label)
        for k, (name, value) in enumerate((baselines or {}).items()):
            top = max(top, value)
            ax.axhline(value, color=greys[k % len(greys)], linestyle="--", linewidth=1.5,
                       label=f"{name} {value:.1%}")  # fmt: skip
        ax.set_xlabel(X_LABELS[x])
        ax.set_xlim(left=0.0)
        ax.grid(alpha=0.25)
    axes[0].set_ylabel(f"{rate.replace('_', ' ')} on paired test bins (Wilson 95 %)")
    axes[0].yaxis.set_major_formatter(matplotlib.ticker.PercentFormatter(1.0))
    axes[0].set_ylim(0.0, min(1.0, top * 1.1))
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=(0.0, legend_inches / (5.4 + legend_inches), 1.0, 1.0))
    fig.savefig(out_path, dpi=100)
    plt.close(fig)
    return out_path
