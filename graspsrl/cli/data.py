"""``graspsrl collect``, ``inspect``, ``validate``."""

from __future__ import annotations

import contextlib
from pathlib import Path

import typer

from graspsrl.cli.common import SET_HELP, console, counting, print_json, progress, write_png


def collect_cmd(
    out: str = typer.Argument(
        ..., help="Dataset directory or object-store URL (s3://bucket/prefix) to create or resume."
    ),
    episodes: int = typer.Option(None, "--episodes", "-n", help="Episodes to commit in total."),
    workers: int = typer.Option(None, "--workers", "-k", help="Worker processes (shards)."),
    split: str = typer.Option(None, "--split", help="Object set: train or test."),
    seed: int = typer.Option(None, "--seed", help="Root seed."),
    preset: str = typer.Option("tiny", "--preset", help="tiny, cpu or paper."),
    config: Path = typer.Option(None, "--config", help="YAML/JSON file overriding the preset."),
    sets: list[str] = typer.Option(None, "--set", help=SET_HELP),
    resume: bool = typer.Option(False, "--resume", help="Continue an existing dataset."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing dataset."),
    backend: str = typer.Option(None, "--backend", help="process (default), inline or ray."),
    address: str = typer.Option(
        None, "--address", help="With --backend ray: auto or ray://HOST:PORT (default: local)."
    ),
    policy: str = typer.Option(
        None,
        "--policy",
        help="scripted (default, sigma 0.05), scripted-clean, expert, or a comma list of them "
        "(a mixed-quality dataset; each episode records its policy).",
    ),
    noise: float = typer.Option(
        None, "--noise", help="Action noise sigma for the policies (e.g. a noisier expert tier)."
    ),
) -> None:
    """Run a policy (the paper's script by default) in K parallel worlds and write a sharded
    Zarr dataset."""
    import dataclasses

    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.config import replace, resolve
    from graspsrl.datasets.inspection import summary
    from graspsrl.errors import ConfigError

    if resume and overwrite:
        raise ConfigError("--resume and --overwrite exclude each other")
    cfg = resolve(
        collect_config,
        preset,
        config,
        {
            "episodes": episodes,
            "workers": workers,
            "seed": seed,
            "backend": backend,
            "policy": policy,
            "noise": noise,
        },
        sets,
    )
    if split is not None:
        cfg = dataclasses.replace(cfg, world=replace(cfg.world, {"split": split}))
    if address is not None and cfg.backend != "ray":
        raise ConfigError("--address needs --backend ray")
    with progress() as bar:
        task = bar.add_task("collect", total=cfg.episodes, info="")
        state = {"done": 0, "ok": 0, "steps": 0}
        import time

        t0 = time.perf_counter()

        def on_episode(msg: dict) -> None:
            state["done"] += 1
            state["ok"] += int(msg["success"])
            state["steps"] += int(msg["steps"])
            dt = max(time.perf_counter() - t0, 1e-9)
            bar.update(
                task,
                advance=1,
                info=f"{state['steps'] / dt:.1f} steps/s  success {state['ok']}/{state['done']}",
            )

        from graspsrl.datasets.store import exists

        if resume and exists(out):
            from graspsrl.datasets.reader import open_dataset

            with contextlib.suppress(Exception):  # collect() reports a bad dataset itself
                bar.update(task, completed=len(open_dataset(out).episodes))
        result = collect(
            cfg, out, resume=resume, overwrite=overwrite, on_episode=on_episode, address=address
        )
    info = summary(str(out))
    new = result.episodes - result.committed_before
    console.print(
        f"[green]committed {info['episodes']} episodes[/] ({new} new) "
        f"in {result.seconds:.1f} s → {out}"
    )
    _print_summary(info)


def _print_summary(info: dict) -> None:
    from rich.table import Table

    table = Table(show_header=False, box=None)
    keys = ("url", "read_engine", "episodes", "frames", "shards", "success_rate", "mean_length")
    for key in keys:
        val = info[key]
        table.add_row(key, f"{val:.3f}" if isinstance(val, float) else str(val))
    table.add_row("bytes_per_frame", f"{info['bytes_per_frame'] / 1024:.1f} KiB (rgb+mask)")
    table.add_row("objects_used", str(info["objects_used"]))
    table.add_row("levels", ", ".join(info["levels"]) or "none")
    table.add_row("config", ", ".join(f"{k}={v}" for k, v in info["config"].items()))
    console.print(table)


def inspect_cmd(
    data: str = typer.Argument(..., help="Dataset path or fsspec URL."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    sheet: Path = typer.Option(None, "--sheet", help="Write a contact sheet PNG here."),
    level: str = typer.Option(None, "--level", help="With --sheet: draw the levels of one frame."),
    frame: int = typer.Option(None, "--frame", help="With --level: the global frame index."),
) -> None:
    """Summarise a dataset; optionally draw frames (mask overlaid) or the L0–L3 levels."""
    from graspsrl.datasets.inspection import contact_sheet, level_sheet_of, summary
    from graspsrl.errors import ConfigError

    info = summary(data)
    if sheet is not None:
        if level is not None:
            from graspsrl.datasets.disentangle import LEVELS

            if level not in LEVELS:
                raise ConfigError(f"unknown level {level!r}; known: {', '.join(LEVELS)}")
            image = level_sheet_of(data, frame=frame)
        else:
            image = contact_sheet(data)
        write_png(sheet, image)
        info["sheet"] = str(sheet)
    if json_out:
        print_json(info)
    else:
        _print_summary(info)
        if sheet is not None:
            console.print(f"sheet → {sheet}")


def validate_cmd(
    data: str = typer.Argument(..., help="Dataset path or fsspec URL."),
    json_out: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Read every committed chunk; exit 1 listing each problem."""
    from graspsrl.datasets.validate import validate

    with counting("validate") as on_episode:
        report = validate(data, on_episode=on_episode)
    if json_out:
        print_json(report)
    elif report["ok"]:
        console.print(f"[green]ok[/]: {report['episodes']} episodes, {report['frames']} frames")
    else:
        for line in report["problems"]:
            print(f"problem: {line}")
    if not report["ok"]:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    app.command("collect")(collect_cmd)
    app.command("inspect")(inspect_cmd)
    app.command("validate")(validate_cmd)
