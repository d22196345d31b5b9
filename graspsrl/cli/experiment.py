"""``graspsrl experiment run|report|archive``: the paper's panels (``experiments/*.yaml``)."""

from __future__ import annotations

from pathlib import Path

import typer

from graspsrl.cli.common import console, print_json, progress

experiment_app = typer.Typer(
    help="The paper's result panels as experiments: run their cells, draw their figures.",
    no_args_is_help=True,
)

_ROOT_HELP = "Directory of every artifact (content-addressed by resolved config)."


def _cells(text: str | None) -> list[str] | None:
    return [c.strip() for c in text.split(",") if c.strip()] if text else None


def _state_table(rows: list[tuple[str, str]], title: str) -> None:
    from rich.table import Table

    table = Table(title=title)
    table.add_column("cell", no_wrap=True)
    table.add_column("state")
    colours = {"done": "green", "pending": "yellow"}
    for cell, state in rows:
        table.add_row(cell, f"[{colours.get(state, 'cyan')}]{state}[/]")
    console.print(table)


@experiment_app.command("run")
def run_cmd(
    name: str = typer.Argument(..., help="Experiment: fig_a … fig_f, baselines, or a YAML file."),
    scale: str = typer.Option("tiny", "--scale", help="tiny, cpu or paper."),
    cells: str = typer.Option(None, "--cells", help="Comma-separated cell ids (default: all)."),
    backend: str = typer.Option(
        "process", "--backend", help="process, or ray (independent cells in parallel)."
    ),
    address: str = typer.Option(None, "--address", help="With --backend ray: auto or ray://…"),
    workers: int = typer.Option(2, "--workers", help="Collection/preprocessing workers."),
    root: Path = typer.Option(Path("runs/experiments"), "--root", help=_ROOT_HELP),
    baselines: bool = typer.Option(
        True, "--baselines/--no-baselines",
        help="Evaluate both scripts and the expert on the cells' bins (once per world and "
        "protocol in ROOT); --no-baselines leaves them for a later run.",
    ),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the plan and CPU/GPU-hours."),
    json_out: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Run the missing stages of every cell (finished ones are reused, a killed run resumes)."""
    from graspsrl.experiment import cell_states, load_experiment, plan_table, run_experiment

    selected = _cells(cells)
    load_experiment(name).cells(selected, scale)  # a bad name or cell: said before any lock
    if dry_run:
        plan = plan_table(name, scale=scale, root=root, cells=selected)
        if json_out:
            print_json(plan)
            return
        _print_plan(plan)
        return
    with progress(transient=True) as bar:  # a live line of the stage running (a terminal)
        task = bar.add_task(name, total=None, info="")

        def say(line: str) -> None:
            bar.console.print(f"[dim]{line}[/]")
            bar.update(task, info=line[:60])

        result = run_experiment(
            name, scale=scale, root=root, cells=selected, backend=backend, workers=workers,
            address=address, say=say, baselines=baselines,
        )  # fmt: skip
    if json_out:
        print_json(result)
        return
    _state_table(cell_states(name, scale=scale, root=root), f"{name} at scale {scale}")
    for cid, res in result["cells"].items():
        if "success_rate" not in res:  # an SRL-only cell: its probes
            r2 = ", ".join(f"{p['fit']} R² {p['probe_r2_target']}" for p in res["probes"])
            console.print(f"  {cid}: target probe {r2 or '(no probe dataset)'}")
            continue
        lo, hi = res["ci95"]
        console.print(f"  {cid}: {res['success_rate']:.1%} [{lo:.1%}, {hi:.1%}] "
                      f"over {res['episodes']} paired test episodes")  # fmt: skip
    for policy, res in result["baselines"].items():
        lo, hi = res["ci95"]
        console.print(f"  {policy}: {res['success_rate']:.1%} [{lo:.1%}, {hi:.1%}]")


def _hours(value: float | None) -> str:
    return "?" if value is None else f"{value:.2f}"


def _print_plan(plan: dict) -> None:
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"{plan['experiment']} at scale {plan['scale']}: plan")
    for col in ("cell", "state", "SRL", "robots", "learner", "eval", "CPU-h", "GPU-h*"):
        left = col in ("cell", "state")
        table.add_column(col, justify="left" if left else "right", no_wrap=col == "cell")
    for r in plan["cells"]:
        cpu = _hours(r["cpu_h"]) + ("" if r["complete"] else "+?")
        table.add_row(
            r["cell"], r["state"], _hours(r["srl_cpu_h"]), _hours(r["robots_cpu_h"]),
            _hours(r["learner_cpu_h"]), _hours(r["eval_cpu_h"]), cpu,
            _hours(r["gpu_h_assumed"]),
        )  # fmt: skip
    console.print(table)
    d = plan["dataset"]
    speedup = plan["assumptions"]["gpu_speedup_assumed"]
    data_line = (
        f"dataset: {d['episodes']} episodes, collect {_hours(d['collect_cpu_h'])} CPU-h, "
        f"levels {_hours(d['preprocess_cpu_h'])} CPU-h (once, shared by every cell)"
        if d["episodes"]
        else "dataset: none (no cell trains an SRL model or prefills from one)"
    )
    console.print(
        f"{data_line}\n"
        f"total: {plan['total_cpu_h']:.1f} CPU-h{'' if plan['complete'] else ' + unknown'}; "
        f"GPU-h* {_hours(plan['total_gpu_h_assumed'])} (*assumed {_hours(speedup)}× a CPU "
        f"core for SRL and learner updates: no GPU was measured; costs from "
        f"{plan['assumptions']['costs_file']})"
    )
    notes = sorted({n for r in plan["cells"] for n in r["notes"]})
    for n in notes:
        console.print(f"  note: {n}")
    for u in plan["unknown"]:
        cost, cmd = escape(u["cost"]), escape(u["measure"])
        console.print(f"  [yellow]unknown cost[/] {cost}: measure it with `{cmd}`")


@experiment_app.command("report")
def report_cmd(
    name: str = typer.Argument(..., help="Experiment: fig_a … fig_f, baselines, or a YAML file."),
    out: Path = typer.Option(..., "--out", "-o", help="PNG of the panel (a .md table beside it)."),
    scale: str = typer.Option("tiny", "--scale", help="tiny, cpu or paper."),
    root: Path = typer.Option(Path("runs/experiments"), "--root", help=_ROOT_HELP),
    window: int = typer.Option(None, "--window", help="Evaluations in the moving average."),
    json_out: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Draw the panel as the paper does and write its table of final success (markdown)."""
    from graspsrl.experiment import report

    res = report(name, out, scale=scale, root=root, window=window)
    if json_out:
        print_json(res)
        return
    console.print(f"[green]wrote[/] {res['png']} and {res['markdown']}")
    console.print(Path(res["markdown"]).read_text())


@experiment_app.command("archive")
def archive_cmd(
    name: str = typer.Argument(..., help="Experiment: fig_a … fig_f, baselines, or a YAML file."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder of the archive (added to if there)."),
    scale: str = typer.Option("tiny", "--scale", help="tiny, cpu or paper."),
    root: Path = typer.Option(Path("runs/experiments"), "--root", help=_ROOT_HELP),
    verify: bool = typer.Option(
        False, "--verify", help="Only check OUT's files against its manifest's SHA-256."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Copy the results (evaluations, curves, configs, baselines, probes; no weights, no data)
    into OUT, small enough to commit: `report --root OUT` draws them on any machine."""
    from graspsrl.errors import ArtifactError
    from graspsrl.experiment.archive import archive, check_archive

    if verify:
        bad = check_archive(out)
        if bad:
            raise ArtifactError(f"{out}: {len(bad)} archived files missing or changed: "
                                f"{', '.join(bad[:3])}{' …' if len(bad) > 3 else ''}")  # fmt: skip
        console.print(f"[green]{out} is whole[/]")
        return
    res = archive(name, out, scale=scale, root=root)
    if json_out:
        print_json(res)
        return
    console.print(f"[green]archived[/] {len(res['cells'])} cells and {len(res['baselines'])} "
                  f"baselines of {res['experiment']} ({scale}) in {out}: {len(res['files'])} "
                  f"files")  # fmt: skip
    if res["skipped"]:
        console.print(f"  not evaluated yet, left out: {', '.join(res['skipped'])}")


def register(app: typer.Typer) -> None:
    app.add_typer(experiment_app, name="experiment")
