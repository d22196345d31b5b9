"""``graspsrl preprocess``: materialize L0–L3 level tensors into a dataset."""

from __future__ import annotations

import typer

from graspsrl.cli.common import console, progress


def preprocess_cmd(
    data: str = typer.Argument(..., help="Dataset directory or object-store URL (s3://…)."),
    levels: str = typer.Option("L0,L1,L2,L3", "--levels", help="Comma-separated levels."),
    workers: int = typer.Option(2, "--workers", "-k", help="Worker processes."),
    size: int = typer.Option(128, "--size", help="Output side [px]."),
    margin: int = typer.Option(15, "--margin", help="Focused-region margin [source px]."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Rebuild levels made otherwise."),
    backend: str = typer.Option(
        None, "--backend", help="process, inline or ray (default: inline if 1 worker)."
    ),
    address: str = typer.Option(
        None, "--address", help="With --backend ray: auto or ray://HOST:PORT (default: local)."
    ),
) -> None:
    """Write levels/Lk per shard (idempotent; resumes; only new episodes when grown)."""
    from graspsrl.datasets.preprocess import PreprocessConfig, parse_levels, preprocess
    from graspsrl.errors import ConfigError

    if address is not None and backend != "ray":
        raise ConfigError("--address needs --backend ray")

    cfg = PreprocessConfig(
        levels=parse_levels(levels),
        size=size,
        margin=margin,
        workers=workers,
        overwrite=overwrite,
        backend=backend,
    )
    with progress() as bar:
        task = bar.add_task("preprocess", total=None, info=",".join(cfg.levels))

        def on_block(done: int, total: int) -> None:
            bar.update(task, completed=done, total=max(total, 1))

        result = preprocess(cfg, data, on_block=on_block, address=address)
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
