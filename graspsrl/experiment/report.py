"""An experiment's report: its panel drawn as the paper does, and its table in markdown.

Each group of cells (the seeds of one model, level, algo and variant) is a learning curve
and a row of final success on the paired test bins, pooled over seeds with a Wilson 95 %
interval, beside the baselines (:data:`BASELINES`) measured on the same bins and the
paper's figure where it gives one.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from graspsrl.errors import ArtifactError
from graspsrl.experiment.plan import Plan, load_experiment
from graspsrl.experiment.spec import BASELINES, Experiment


def report(
    name: str | Path,
    out: str | Path,
    *,
    scale: str = "tiny",
    root: str | Path = "runs/experiments",
    window: int | None = None,
) -> dict[str, Any]:
    """Draw the panel (PNG ``out``) and write its table as markdown beside it (``.md``)."""
    from graspsrl.core.aggregate import markdown_section, seed_aggregate, success_rates
    from graspsrl.core.stats import wilson_interval
    from graspsrl.rl.use.plot import plot_groups

    exp = load_experiment(name)
    plan = Plan(exp, scale, Path(root))
    groups: dict[str, list[Path]] = {}
    finals: dict[str, list[dict[str, Any]]] = {}
    eval_files: dict[str, list[Path]] = {}
    levels_of: dict[str, tuple[str, str]] = {}  # group -> (its group less the level, level)
    unfinished: dict[str, str] = {}
    probes: dict[Path, dict[str, Any]] = {}
    for cell in exp.cells(scale=scale):
        c = plan.configs(cell)
        for path in c.probe_files:
            if path.is_file() and path not in probes:
                probes[path] = {"cell": cell.id, **json.loads(path.read_text())}
        if cell.model.train == "srl":
            continue
        if (c.rl_dir / "metrics.jsonl").is_file():
            groups.setdefault(cell.group, []).append(c.rl_dir)
        levels_of[cell.group] = (f"{cell.model.label} {cell.algo} {cell.variant}", cell.level)
        if c.eval_file.is_file():
            finals.setdefault(cell.group, []).append(json.loads(c.eval_file.read_text()))
            eval_files.setdefault(cell.group, []).append(c.eval_file)
        else:
            unfinished[cell.id] = plan.state(cell)
    if not groups:
        raise ArtifactError(
            f"{exp.name} at scale {scale} has no RL run under {root}: run "
            f"`graspsrl experiment run {exp.name} --scale {scale}` first"
        )
    baselines: dict[str, float] = {}
    baseline_ci: dict[str, list[float]] = {}
    for policy in BASELINES:
        path = plan.baseline_file(policy)
        if path.is_file():
            got = json.loads(path.read_text())
            baselines[policy] = float(got["success_rate"])
            baseline_ci[policy] = [float(x) for x in got.get("ci95", [])]
    png = plot_groups(groups, out, baselines=baselines, window=window,
                      title=f"{exp.title} — scale {scale}")  # fmt: skip
    # the same curves against the runs' wall-clock time (the paper's axis is the steps)
    time_png = plot_groups(groups, time_plot_path(out), baselines=baselines, window=window,
                           x="time", title=f"{exp.title} — scale {scale}, wall clock")  # fmt: skip
    rows = []
    for group in groups:
        evals = finals.get(group, [])
        k = sum(int(e["successes"]) for e in evals)
        n = sum(int(e["episodes"]) for e in evals)
        lo, hi = wilson_interval(k, n) if n else (float("nan"), float("nan"))
        key = "/".join(group.split(" ")[:4])
        target = sum(round(float(e["target_success_rate"]) * int(e["episodes"])) for e in evals)
        anyobj = sum(round(float(e["any_success_rate"]) * int(e["episodes"])) for e in evals)
        rule = "any object" if any(_any_object_run(r) for r in groups[group]) else "target"
        rows.append({
            "group": group, "seeds": len(groups[group]), "evaluated": len(evals),
            "successes": k, "episodes": n, "success_rate": k / n if n else None,
            "ci95": [lo, hi], "paper": exp.paper.get(key), "rule": rule,
            "target_success_rate": target / n if n else None,
            "any_success_rate": anyobj / n if n else None,
            **seed_aggregate(success_rates(evals)),
        })  # fmt: skip
    curves, curve_png = _draw_curves(plan, out)
    md = _markdown(exp, scale, rows, baselines, Path(png), root, unfinished, baseline_ci)
    md += _curve_table(curves, curve_png)
    steps = level_steps(exp.levels, eval_files, levels_of)
    md += _steps_table(steps)
    md += markdown_section(rows)
    md += _probe_table(list(probes.values()))
    md_path = Path(out).with_suffix(".md")
    md_path.write_text(md)
    return {"png": str(png), "time_png": str(time_png), "markdown": str(md_path), "rows": rows,
            "baselines": baselines, "level_steps": steps,
            "curve_png": None if curve_png is None else str(curve_png), "curves": curves,
            "unfinished": unfinished, "probes": list(probes.values())}  # fmt: skip


def curve_plot_path(out: str | Path) -> Path:
    """Where the report draws the snapshot curves: ``OUT``'s name with ``-curve`` added."""
    out = Path(out)
    return out.with_name(f"{out.stem}-curve{out.suffix}")


def _draw_curves(plan: Plan, out: str | Path) -> tuple[dict[str, dict[str, Any]], Path | None]:
    """The cells' snapshot curves (``curve_episodes``), by ``"<group> s<seed>"``, and their
    figure at :func:`curve_plot_path` (None when no cell has one). The dashed baselines are
    each policy's rate on the same first N bins as the curves (from its per-episode
    outcomes), not on all of the final evaluation's bins."""
    from graspsrl.rl.use.curve import plot_curves, read_curve

    curves: dict[str, dict[str, Any]] = {}
    for cell in plan.exp.cells(scale=plan.scale):
        c = plan.configs(cell)
        if c.curve_file is not None and c.curve_file.is_file():
            curves[f"{cell.group} s{cell.seed}"] = read_curve(c.curve_file)
    if not curves:
        return curves, None
    n = min(int(data["episodes"]) for data in curves.values())
    lines: dict[str, float] = {}
    for policy in BASELINES:
        path = plan.baseline_file(policy)
        got = json.loads(path.read_text()) if path.is_file() else {}
        outcomes = (got.get("per_episode") or {}).get("success") or []
        if len(outcomes) >= n:
            lines[f"{policy} (first {n} bins)"] = sum(outcomes[:n]) / n
    png = plot_curves(curves, curve_plot_path(out), baselines=lines,
                      title=f"{plan.exp.title} — scale {plan.scale}, snapshots")  # fmt: skip
    return curves, png


def _curve_table(curves: Mapping[str, dict[str, Any]], png: Path | None) -> str:
    """The snapshot curves as markdown: one row a snapshot, its rate and Wilson interval."""
    if not curves:
        return ""
    lines = ["", "## Learning curves on paired test bins", "",
             f"Each kept snapshot's actor on the same paired test bins ![curves]({png.name})"
             if png is not None else "", "",
             "| run | learner step | minutes | online transitions | success | 95 % interval |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for name, data in curves.items():
        for pt in data["points"]:
            lo, hi = pt["ci95"]
            lines.append(f"| {name} ({data['episodes']} bins) | {pt['step']} | "
                         f"{pt['time_s'] / 60:.1f} | {pt['online_transitions']} | "
                         f"{pt['success_rate']:.1%} | [{lo:.1%}, {hi:.1%}] |")  # fmt: skip
    return "\n".join(lines) + "\n"


def time_plot_path(out: str | Path) -> Path:
    """Where the report draws its wall-clock curves: ``OUT``'s name with ``-time`` added."""
    out = Path(out)
    return out.with_name(f"{out.stem}-time{out.suffix}")


def level_steps(
    levels: Sequence[str],
    eval_files: Mapping[str, Sequence[Path]],
    levels_of: Mapping[str, tuple[str, str]],
) -> list[dict[str, Any]]:
    """Each level against the level before it (in the experiment's order), paired on the
    same test bins, for every arm (model, algo, variant) evaluated at both: the
    :func:`~graspsrl.rl.use.compare.compare` of their evaluation files, each on its run's own
    success rule (L0's any object). With two or more seeds on both sides each file is one run
    (``by_run``: the interval spans the seeds too). Evaluations without per-episode outcomes
    are left out."""
    from graspsrl.errors import ConfigError
    from graspsrl.rl.use.compare import compare

    at: dict[tuple[str, str], str] = {v: g for g, v in levels_of.items() if g in eval_files}
    out = []
    arms = sorted({arm for arm, _ in at})
    for arm in arms:
        for lo, hi in itertools.pairwise(levels):
            if (arm, lo) not in at or (arm, hi) not in at:
                continue
            a = [str(f) for f in eval_files[at[(arm, hi)]]]
            b = [str(f) for f in eval_files[at[(arm, lo)]]]
            try:
                got = compare(a, b, runs=len(a) >= 2 and len(b) >= 2)
            except ConfigError:  # an old evaluation without per-episode outcomes
                continue
            out.append({**got, "arm": arm, "higher": hi, "lower": lo})
    return out


def _steps_table(steps: Sequence[Mapping[str, Any]]) -> str:
    """:func:`level_steps` as markdown: the step up each level makes, in points."""
    if not steps:
        return ""
    lines = ["", "Each level against the one before it, paired on the same bins (each run's own "
             "success rule: L0's is any object):", "",
             "| arm | levels | bins | rates | difference (points) | 95 % CI | "
             "bins only the higher level wins / only the lower |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for s in steps:
        ci = s.get("difference_ci95_by_run") or s["difference_ci95"]
        disc = s.get("discordant")
        wins = "–" if disc is None else f"{disc['only_a']} / {disc['only_b']}"
        lines.append(
            f"| {s['arm']} | {s['higher']} − {s['lower']} | {s['bins']} | "
            f"{s['a_rate']:.1%} / {s['b_rate']:.1%} | {100 * s['difference']:+.1f} | "
            f"[{100 * ci[0]:+.1f}, {100 * ci[1]:+.1f}] | {wins} |"
        )
    return "\n".join(lines) + "\n"


def _ordering(rows: Sequence[Mapping[str, Any]], key: str) -> str:
    """The rows' groups from the highest ``key`` rate down (``>`` or ``=`` between them)."""
    ordered = sorted((r for r in rows if r.get(key) is not None), key=lambda r: -r[key])
    if not ordered:
        return ""
    text = f"{ordered[0]['group']} ({ordered[0][key]:.0%})"
    for prev, r in itertools.pairwise(ordered):
        text += f" {'>' if r[key] < prev[key] else '='} {r['group']} ({r[key]:.0%})"
    return text


def _probe_table(probes: list[dict[str, Any]]) -> str:
    """The SRL runs' probes on the held-out probe dataset (``probe:``), as markdown."""
    if not probes:
        return ""
    lines = ["", "SRL probes on held-out test-object episodes (ridge fit on `fit`):", "",
             "| SRL run of cell | fit | target R² | target error (cm) | gripper R² | step |",
             "|---|---|---|---|---|---|"]  # fmt: skip

    def num(value: Any, spec: str) -> str:
        return "–" if value is None else format(float(value), spec)

    for p in probes:
        lines.append(
            f"| {p['cell']} | {p.get('fit', 'own')} | {num(p.get('probe_r2_target'), '.3f')} | "
            f"{num(p.get('probe_err_target_cm'), '.2f')} | "
            f"{num(p.get('probe_r2_gripper'), '.3f')} | {p.get('step', '–')} |"
        )
    return "\n".join(lines) + "\n"


def _any_object_run(run_dir: Path) -> bool:
    """Whether an RL run trained (and is scored) on any-object success: L0's rule."""
    from graspsrl.rl import read_run
    from graspsrl.rl.config import success_rule

    return success_rule(read_run(run_dir).rl)


def _markdown(exp: Experiment, scale: str, rows: list[dict[str, Any]],
              baselines: Mapping[str, float], png: Path, root: str | Path,
              unfinished: Mapping[str, str] | None = None,
              baseline_ci: Mapping[str, Sequence[float]] | None = None) -> str:  # fmt: skip
    lines = [
        f"### {exp.title} (`{exp.name}`, scale `{scale}`)",
        "",
        f"![{exp.name}]({png.name})",
        "",
        f"Against wall-clock time: ![{exp.name}, wall clock]({time_plot_path(png).name})",
        "",
        f"Reproduce: `graspsrl experiment run {exp.name} --scale {scale} --root {root}` then "
        f"`graspsrl experiment report {exp.name} --scale {scale} --root {root} --out {png}`.",
        "",
        "| cell | seeds | final success (paired test bins, pooled over seeds) | 95% CI "
        "| success rule | target / any object | paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rate = (
            "–"
            if r["success_rate"] is None
            else f"{r['success_rate']:.1%} ({r['successes']}/{r['episodes']})"
        )
        ci = "–" if r["success_rate"] is None else f"[{r['ci95'][0]:.1%}, {r['ci95'][1]:.1%}]"
        both = (
            "–"
            if r.get("target_success_rate") is None
            else f"{r['target_success_rate']:.0%} / {r['any_success_rate']:.0%}"
        )
        paper = "–" if r["paper"] is None else f"{r['paper']:.1%}"
        rule = r.get("rule", "target")
        lines.append(f"| {r['group']} | {r['seeds']} | {rate} | {ci} | {rule} | {both} | {paper} |")
    for name, value in baselines.items():
        got = list((baseline_ci or {}).get(name, []))
        ci = f"[{got[0]:.1%}, {got[1]:.1%}]" if len(got) == 2 else "–"
        # the paper's text gives its scripted policy ~15 %; it has no privileged expert
        paper = "–" if name == "expert" else "~15% (text)"
        lines.append(f"| {name} (no learning) | – | {value:.1%} | {ci} | target | – | {paper} |")
    if unfinished:
        states = ", ".join(f"`{cid}` ({state})" for cid, state in unfinished.items())
        lines += ["", f"Not yet evaluated (last finished stage): {states}. Curves of RL runs "
                  "still training are drawn as far as they go."]  # fmt: skip
    if exp.paper_ordering:
        lines += ["", f"The paper's ordering: {exp.paper_ordering}"]
    text = _ordering(rows, "success_rate")
    if text:
        lines += ["", f"Measured ordering (point estimates): {text}"]
    if any(r.get("rule") != "target" for r in rows) and (
        text := _ordering(rows, "target_success_rate")
    ):
        lines += ["", f"Ordering on target success, every cell on one rule: {text}"]
    return "\n".join(lines) + "\n"
