"""``graspsrl preprocess``: materialize L0–L3 level tensors into a dataset."""

from __future__ import annotations

from pathlib import Path

import typer

from graspsrl.cli.common import console, progress


def preprocess_cmd(
    data: Path = typer.Argument(..., help="Local dataset directory."),
    levels: str = typer.Option("L0,L1,L2,L3", "--levels", help="Comma-separated levels."),
    workers: int = typer.Option(2, "--workers", "-k", help="Worker processes."),
    size: int = typer.Option(128, "--size", help="Output side [px]."),
    margin: int = typer.Option(15, "--margin", help="Focused-region margin [source px]."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Rebuild levels made otherwise."),
) -> None:
    """Write levels/Lk per shard (idempotent; resumes; only new episodes when grown)."""
    from graspsrl.datasets.preprocess import PreprocessConfig, parse_levels, preprocess

    cfg = PreprocessConfig(
        levels=parse_levels(levels),
        size=size,
        margin=margin,
        workers=workers,
        overwrite=overwrite,
    )
    with progress() as bar:
        task = bar.add_task("preprocess", total=None, info=",".join(cfg.levels))

        def on_block(done: int, total: int) -> None:
            bar.update(task, completed=done, total=max(total, 1))

        result = preprocess(cfg, data, on_block=on_block)
    rate = result.frames / result.seconds if result.seconds > 0 else 0.0
    if result.episodes == 0:
        console.print(f"[green]up to date[/]: {', '.join(cfg.levels)} already materialized")
    else:
        console.print(
            f"[green]materialized[/] {', '.join(cfg.levels)} for {result.episodes} episodes "
            f"({result.frames} frames, {rate:.0f} frames/s)"
        )


def register(app: typer.Typer) -> None:
    app.command("preprocess")(preprocess_cmd)
