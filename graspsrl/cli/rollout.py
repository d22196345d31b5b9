"""``graspsrl rollout``: play a policy in the world and report its success rate."""

from __future__ import annotations

from pathlib import Path

import typer

from graspsrl.cli.common import SET_HELP, episode_task, print_json, progress


def rollout_cmd(
    policy: str = typer.Option(
        "scripted",
        "--policy",
        help="scripted (sigma 0.05), scripted-clean (sigma 0), expert (the privileged grasp "
        "planner: the world's ceiling), random, or an RL run directory.",
    ),
    noise: float = typer.Option(
        None, "--noise", help="Gaussian action noise sigma of a world policy (action units)."
    ),
    bin_trials: int = typer.Option(
        1,
        "--bin-trials",
        help="K > 1: the paper's protocol, K trials in each seeded bin, the pile persisting "
        "(--episodes must be a multiple of K).",
    ),
    episodes: int = typer.Option(100, "--episodes", "-n", help="Episodes to play."),
    split: str = typer.Option(None, "--split", help="Object set: train or test."),
    preset: str = typer.Option("tiny", "--preset", help="World preset: tiny, cpu or paper."),
    config: Path = typer.Option(None, "--config", help="YAML/JSON file overriding the preset."),
    sets: list[str] = typer.Option(None, "--set", help=SET_HELP + " Keys: world.FIELD."),
    seed: int = typer.Option(0, "--seed", help="Seed of the world and of the policy."),
    paired: bool = typer.Option(
        False,
        "--paired/--persistent",
        help="Episode k starts from its own seeded bin (as rl eval), or one persistent pile "
        "seeded once (default).",
    ),
    record: Path = typer.Option(None, "--record", help="Write the episodes as a dataset here."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Play --episodes episodes; print success rate (Wilson 95 %), mean length and steps/s.

    The episode loop is `rl eval`'s. With an RL run as --policy the world is the run's own
    (--preset/--config then only choose nothing but --split).
    """
    from graspsrl.collect.config import world_config
    from graspsrl.config import parse_sets, replace, resolve, take_section
    from graspsrl.errors import ConfigError
    from graspsrl.rl.use.evaluate import (
        BASELINE_POLICIES,
        baseline_acting,
        check_bin_trials,
        play_policy,
    )

    if bin_trials > 1:
        paired = True
    check_bin_trials(bin_trials, paired, episodes, cli=True)
    builtin = BASELINE_POLICIES
    if noise is not None and policy not in builtin:
        raise ConfigError("--noise applies to a world policy (scripted, scripted-clean, expert)")
    world_sets, rest = take_section(parse_sets(sets), "world")
    if rest:
        raise ConfigError(f"rollout takes --set world.FIELD=VALUE only, got {', '.join(rest)}")
    if policy in builtin:
        cfg = replace(resolve(world_config, preset, config), world_sets, prefix="world.")
        cfg = replace(cfg, {"split": split} if split is not None else {})
        act, observe = baseline_acting(policy, seed, noise)
        label = policy
    else:
        import dataclasses

        from graspsrl.rl.use.policy import load_policy

        if not Path(policy).exists():
            raise ConfigError(
                f"unknown policy {policy!r}: not {', '.join(builtin)} nor an RL run directory"
            )
        loaded = load_policy(policy)
        cfg = replace(loaded.spec.world, world_sets, prefix="world.")
        cfg = dataclasses.replace(cfg, split=split or "test")

        def act(o, i, latent, state):  # type: ignore[no-untyped-def]
            return loaded.actor.act(latent, state, noise=False)

        observe = loaded.observe
        label = f"{Path(policy).name} (step {loaded.learner_step})"
    with progress(transient=as_json) as bar:
        on_episode = episode_task(bar, f"rollout {label}", episodes)
        out = play_policy(
            cfg,
            act,
            observe,  # type: ignore[arg-type]
            episodes=episodes,
            seed=seed,
            paired=paired,
            bin_trials=bin_trials,
            record_to=record,
            record_config={"source": "rollout", "policy": policy, "noise": noise},
            on_episode=on_episode,
        )
    stats = out["stats"]
    if as_json:
        from graspsrl.core.stats import wilson_interval

        n = stats.episodes
        print_json(
            {
                "policy": policy,
                **stats.to_json(),
                "target_success_rate": out["target"] / n,
                "target_ci95": list(wilson_interval(out["target"], n)),
                "any_success_rate": out["any"] / n,
                "any_ci95": list(wilson_interval(out["any"], n)),
                "termination_rate": out["terminate"] / n,
                "close_rate": out["close"] / n,
                "paired": paired,
                "bin_trials": bin_trials,
                "seed": seed,
                "world_version": cfg.world_version,
                "outcomes": out["outcomes"],
                "per_episode": out["per_episode"],
            }
        )
        return
    lo, hi = stats.ci95
    typer.echo(
        f"{label} on {cfg.split} objects ({preset}): success {stats.success_rate:.1%} "
        f"[{lo:.1%}, {hi:.1%}] (Wilson 95%) over {stats.episodes} episodes; "
        f"mean length {stats.mean_length:.2f} steps; {stats.steps_per_s:.2f} steps/s; "
        f"{stats.collisions} collisions; {stats.respawns} bin fills"
    )


def register(app: typer.Typer) -> None:
    app.command("rollout")(rollout_cmd)
