"""``graspsrl srl train``, ``graspsrl srl eval`` and ``graspsrl srl encode``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from graspsrl.cli.common import SET_HELP, console, counting, print_json, progress

srl_app = typer.Typer(
    help="State representation learning: train and evaluate SRL models on a dataset level.",
    no_args_is_help=True,
)


@srl_app.command("train")
def train_cmd(
    data: str = typer.Argument(..., help="Dataset path or fsspec URL (levels materialized)."),
    model: str = typer.Option(
        None, "--model", "-m", help="ae, vae, beta_vae, sae, fm, fm_ae, fm_beta_vae."
    ),
    level: str = typer.Option(None, "--level", "-l", help="Dataset level L0..L3."),
    out: Path = typer.Option(..., "--out", "-o", help="Run directory to create (or resume)."),
    preset: str = typer.Option("tiny", "--preset", help="tiny, cpu or paper."),
    steps: int = typer.Option(None, "--steps", help="Total optimizer steps."),
    batch_size: int = typer.Option(None, "--batch-size", help="Samples per step."),
    lr: float = typer.Option(None, "--lr", help="Adam learning rate."),
    beta: float = typer.Option(None, "--beta", help="KL weight of beta_vae / fm_beta_vae."),
    coord_conv: bool = typer.Option(
        None,
        "--coord-conv/--no-coord-conv",
        help="Append x, y coordinate channels to the encoder's input (not the paper's).",
    ),
    workers: int = typer.Option(None, "--workers", help="DataLoader worker processes."),
    in_memory: bool = typer.Option(None, "--in-memory/--stream", help="Load the level into RAM."),
    device: str = typer.Option(None, "--device", help="auto, cpu, cuda or cuda:N."),
    threads: int = typer.Option(
        None, "--threads", help="torch threads of the run (0: torch's default; cpu preset: 1)."
    ),
    seed: int = typer.Option(None, "--seed", help="Seed of init, split, batches, noise."),
    log: str = typer.Option(
        None, "--log", help="Mirror metrics.jsonl into RUN/tensorboard (tensorboard) or not (none)."
    ),
    config: Path = typer.Option(None, "--config", help="YAML/JSON file overriding the preset."),
    sets: list[str] = typer.Option(None, "--set", help=SET_HELP),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out."),
) -> None:
    """Train an SRL model on one level of a dataset; writes a resumable run directory."""
    from graspsrl.config import resolve
    from graspsrl.srl import Progress, srl_config, train

    cfg = resolve(
        srl_config,
        preset,
        config,
        {
            "model": model,
            "level": level,
            "steps": steps,
            "batch_size": batch_size,
            "lr": lr,
            "beta": beta,
            "coord_conv": coord_conv,
            "num_workers": workers,
            "in_memory": in_memory,
            "threads": threads,
            "log": log,
            "device": device,
            "seed": seed,
        },
        sets,
    )
    with progress() as bar:
        task = bar.add_task(f"srl {cfg.model} {cfg.level}", total=cfg.steps, info="")
        shown: dict[str, str] = {}

        def on_step(p: Progress) -> None:
            if p.row is not None:
                shown[p.row["split"]] = f"{p.row['split']} {p.row['loss']:.4g}"
            bar.update(task, completed=p.step, info="  ".join(shown.values()))

        result = train(cfg, data, out, resume=resume, callback=on_step)
    _print_rows(result.train, result.val)
    console.print(f"[green]step {result.step}/{cfg.steps}[/] → {result.run_dir}")


@srl_app.command("eval")
def eval_cmd(
    run: Path = typer.Argument(..., help="Run directory written by `graspsrl srl train`."),
    data: str = typer.Argument(..., help="Dataset to evaluate on (held-out episodes are used)."),
    as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON on stdout."),
    max_frames: int = typer.Option(
        2000, "--max-frames", help="Frames per side (fit / test), evenly spaced."
    ),
    device: str = typer.Option("auto", "--device", help="auto, cpu, cuda or cuda:N."),
    fit_data: str = typer.Option(
        None,
        "--fit-data",
        help="Fit the probes on this dataset's frames (the run's training episodes if it is "
        "the run's own dataset, else all) and score them on every episode of DATA.",
    ),
) -> None:
    """Reconstruction PSNR, linear-probe R², KNN-MSE and forward-model error of a run."""
    from graspsrl.srl import evaluate

    with counting("srl eval", "frames") as on_frames:
        metrics = evaluate(run, data, max_frames=max_frames, device=device, fit_data=fit_data,
                           on_frames=on_frames)  # fmt: skip
    if as_json:
        print_json(metrics)
        return
    from rich.table import Table

    table = Table(title=f"{metrics['model']} {metrics['level']} step {metrics['step']}")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in metrics.items():
        table.add_row(key, _fmt(value))
    console.print(table)


@srl_app.command("encode")
def encode_cmd(
    run: Path = typer.Argument(..., help="Run directory written by `graspsrl srl train`."),
    data: str = typer.Argument(..., help="Dataset path or fsspec URL (the run's level)."),
    batch_size: int = typer.Option(256, "--batch-size", help="Frames per encoder call."),
    device: str = typer.Option("cpu", "--device", help="cpu, cuda or cuda:N."),
) -> None:
    """Cache the frozen encoder's latents of every frame as latents/<run id>."""
    from graspsrl.srl.encode import encode

    with counting("srl encode", "episodes") as on_episode:
        result = encode(run, data, batch_size=batch_size, device=device, on_episode=on_episode)
    console.print(
        f"[green]latents/{result.run_id}[/]: {result.frames} frames encoded → {result.store}"
    )


@srl_app.command("pack")
def pack_cmd(
    run: Path = typer.Argument(..., help="Run directory written by `graspsrl srl train`."),
    out: Path = typer.Argument(..., help="The packed run to write (.zip)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing pack."),
) -> None:
    """Pack a run for sharing: config, weights only, model card (load_encoder reads it)."""
    from graspsrl.srl.share import pack_run

    path = pack_run(run, out, overwrite=overwrite)
    console.print(f"[green]packed[/] {run} → {path} ({path.stat().st_size / 2**20:.2f} MiB)")


@srl_app.command("push")
def push_cmd(
    run: Path = typer.Argument(..., help="Run directory written by `graspsrl srl train`."),
    repo_id: str = typer.Option(..., "--repo-id", help="Hugging Face model repo, user/name."),
    dry_run: bool = typer.Option(False, "--dry-run", help="List what would be uploaded."),
    private: bool = typer.Option(False, "--private", help="Create the repo private."),
    as_json: bool = typer.Option(False, "--json", help="Print the plan as JSON."),
) -> None:
    """Upload the encoder to the Hub; load_encoder("hf://USER/NAME") loads it back."""
    from graspsrl.srl.share import push_run

    plan = push_run(run, repo_id, dry_run=dry_run, private=private)
    if as_json:
        print_json({"repo_id": plan.repo_id, "uploaded": plan.uploaded,
                    "files": [list(f) for f in plan.files]})  # fmt: skip
        return
    for name, size in plan.files:
        print(f"{size:>12}  {name}")
    verb = "uploaded" if plan.uploaded else "would upload"
    console.print(f"{verb} {len(plan.files)} files to {plan.repo_id}; "
                  f"load: load_encoder('hf://{plan.repo_id}')", highlight=False)  # fmt: skip


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _print_rows(*rows: dict[str, Any] | None) -> None:
    for row in rows:
        if row is not None:
            parts = "  ".join(
                f"{k} {_fmt(v)}" for k, v in row.items() if k not in ("step", "split")
            )
            console.print(f"{row['split']:>5} @ {row['step']}: {parts}")


def register(app: typer.Typer) -> None:
    app.add_typer(srl_app, name="srl")
