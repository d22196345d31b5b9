"""``graspsrl pipeline``: collect → preprocess → srl train → rl train → rl eval → export."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import typer

from graspsrl.cli.common import console, print_json, progress


def pipeline_cmd(
    ctx: typer.Context,
    out: Path = typer.Option(..., "--out", help="Directory for every artifact."),
    preset: str = typer.Option("tiny", "--preset", help="tiny, cpu or paper."),
    model: str = typer.Option("fm_ae", "--model", help="SRL model."),
    level: str = typer.Option("L3", "--level", help="Level of disentanglement."),
    algo: str = typer.Option("d4pg", "--algo", help="d4pg or ddpg."),
    episodes: int = typer.Option(None, "--episodes", help="Collected episodes."),
    srl_steps: int = typer.Option(None, "--srl-steps", help="SRL optimizer steps."),
    rl_steps: int = typer.Option(None, "--rl-steps", help="RL learner updates."),
    eval_episodes: int = typer.Option(
        None, "--eval-episodes", help="Final test episodes (default: the main job's)."
    ),
    config: Path = typer.Option(
        None,
        "--config",
        help="YAML/JSON file of stage settings over the main job's: collect:, srl:, rl:.",
    ),
    workers: int = typer.Option(2, "--workers", help="Collection worker processes."),
    seed: int = typer.Option(0, "--seed", help="Seed of every stage."),
    random_encoder: bool = typer.Option(
        True,
        "--random-encoder/--no-random-encoder",
        help="Also train the same RL on an untrained encoder and test it on the same bins "
        "(the reference the learned actor is read against).",
    ),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted pipeline."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Every stage end to end, small: the README's main job."""
    from graspsrl.config import load_file
    from graspsrl.pipeline import STAGES, PipelineConfig, run_pipeline

    # The command's options are PipelineConfig's fields by name (typer's context holds them).
    names = {f.name for f in fields(PipelineConfig)}
    given = {k: v for k, v in ctx.params.items() if k in names}
    cfg = PipelineConfig(**given, overrides=load_file(config) if config is not None else {})
    with progress() as bar:
        tasks = {s: bar.add_task(s, total=100, info="", start=False) for s in STAGES}

        def on_stage(stage: str, event: str, fraction: float | None) -> None:
            task = tasks[stage]
            if event == "start":
                bar.start_task(task)
            if fraction is not None:
                bar.update(task, completed=round(100 * min(max(fraction, 0.0), 1.0)))
            if event == "done":
                bar.update(task, completed=100, info="[green]done")

        summary = run_pipeline(cfg, out, resume=resume, on_stage=on_stage)
    if json_out:
        print_json(summary)
        return
    ev = summary["eval"]
    a, s, c = ev["actor"], ev["scripted"], ev["scripted_clean"]

    def rate(r: dict) -> str:
        return f"{r['success_rate']:.2f} [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]"

    against = ""
    if "random" in ev:
        d = ev["learned_minus_random"]
        lo, hi = d["difference_ci95"]
        verdict = "apart" if ev["apart"] else "overlapping"
        against = (
            f"\n  reference random-encoder actor {rate(ev['random'])}: learned − random "
            f"{d['difference']:+.2f} [{lo:+.2f}, {hi:+.2f}] paired over {d['bins']} bins, "
            f"the intervals {verdict}"
        )

    console.print(
        f"[bold]pipeline done[/] → {out}\n"
        f"  dataset   {summary['collect']['episodes']} episodes, "
        f"scripted success {summary['collect']['success_rate']:.2f}\n"
        f"  srl       {summary['srl']['model']} on {level}, {summary['srl']['steps']} steps\n"
        f"  rl        {summary['rl']['algo']}, {summary['rl']['steps']} updates, "
        f"{summary['rl']['episodes']} episodes\n"
        f"  test      actor {rate(a)} vs scripted {rate(s)} vs scripted-clean {rate(c)}, "
        f"the same {a['episodes']} test bins (95% intervals){against}\n"
        f"  lerobot   {summary['export']['frames']} frames → {out / 'lerobot'}"
    )


def register(app: typer.Typer) -> None:
    app.command("pipeline")(pipeline_cmd)
