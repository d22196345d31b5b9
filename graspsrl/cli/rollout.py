"""``graspsrl rollout``: play a policy in the world and report its success rate."""

from __future__ import annotations

from pathlib import Path

import typer

from graspsrl.cli.common import print_json, progress


def rollout_cmd(
    policy: str = typer.Option("scripted", "--policy", help="Policy to play: scripted."),
    episodes: int = typer.Option(100, "--episodes", "-n", help="Episodes to play."),
    split: str = typer.Option(None, "--split", help="Object set: train or test."),
    preset: str = typer.Option("paper", "--preset", help="World preset: tiny, cpu or paper."),
    config: Path = typer.Option(None, "--config", help="YAML/JSON file overriding the preset."),
    seed: int = typer.Option(0, "--seed", help="Seed of the world and of the policy."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Play --episodes episodes; print success rate (Wilson 95 %), mean length and steps/s."""
    from graspsrl.collect.config import world_config
    from graspsrl.collect.rollout import rollout
    from graspsrl.config import resolve

    cfg = resolve(world_config, preset, config, {"split": split})
    with progress(transient=as_json) as bar:
        task = bar.add_task(f"rollout {policy}", total=episodes, info="")
        wins = {"n": 0}

        def on_episode(index: int, success: bool) -> None:
            wins["n"] += int(success)
            bar.update(task, advance=1, info=f"success {wins['n']}/{index + 1}")

        stats = rollout(cfg, episodes=episodes, policy=policy, seed=seed, on_episode=on_episode)
    if as_json:
        print_json(stats.to_json())
        return
    lo, hi = stats.ci95
    typer.echo(
        f"{policy} on {cfg.split} objects ({preset}): success {stats.success_rate:.1%} "
        f"[{lo:.1%}, {hi:.1%}] (Wilson 95%) over {stats.episodes} episodes; "
        f"mean length {stats.mean_length:.2f} steps; {stats.steps_per_s:.2f} steps/s; "
        f"{stats.collisions} collisions; {stats.respawns} bin fills"
    )


def register(app: typer.Typer) -> None:
    app.command("rollout")(rollout_cmd)
