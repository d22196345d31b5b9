"""``graspsrl rl train|eval|plot|diagnose|behaviour`` and ``graspsrl compare``."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from graspsrl.cli.common import SET_HELP, console, episode_task, print_json, progress

rl_app = typer.Typer(
    help="Online RL on SRL encoders: D4PG/DDPG with parallel robots (frozen, interleaved, pure).",
    no_args_is_help=True,
)


@rl_app.command("train")
def train_cmd(
    encoder: Path = typer.Option(
        None,
        "--encoder",
        "-e",
        help="SRL run directory: the frozen encoder, the interleaved SRL model, or pure's "
        "network preset (pure may omit it when the config sets encoder_network). "
        "Baselines: 'truth' (ground-truth state from info), 'truth-scene' (that and the "
        "expert's inputs: the target's extent and axis, its neighbours, the walls), "
        "'truth-plan' (truth-scene and that geometry in the action's units) or "
        "'random' (an untrained encoder of --network on --level).",
    ),
    prefill: str = typer.Option(
        None,
        "--prefill",
        help="Dataset of scripted episodes (levels materialized) inserted into the replay "
        "before any robot acts; counts toward the warm-up.",
    ),
    network: str = typer.Option(
        None,
        "--network",
        help="Network preset of --encoder random (default: the SRL preset's of --preset).",
    ),
    coord_conv: bool = typer.Option(
        False,
        "--coord-conv",
        help="With --encoder random: the untrained encoder reads two coordinate channels "
        "more, like SRL runs trained with coord_conv.",
    ),
    n_step: int = typer.Option(None, "--n-step", help="n-step TD targets (default 1)."),
    any_object: bool = typer.Option(
        None,
        "--any-object/--target-only",
        help="Success rule of training (default: any object on L0, the target otherwise).",
    ),
    learner_threads: int = typer.Option(
        None, "--learner-threads", help="Learner torch threads (0: cores the robots leave)."
    ),
    level: str = typer.Option(None, "--level", "-l", help="Level L0..L3 (the encoder's)."),
    algo: str = typer.Option(None, "--algo", help="d4pg or ddpg."),
    out: Path = typer.Option(..., "--out", "-o", help="RL run directory to create (or resume)."),
    robots: int = typer.Option(None, "--robots", help="Robot processes (paper: 5)."),
    steps: int = typer.Option(None, "--steps", help="Learner updates of the run."),
    variant: str = typer.Option(None, "--variant", help="frozen, interleaved or pure."),
    preset: str = typer.Option("tiny", "--preset", help="tiny, cpu or paper (RL and world)."),
    seed: int = typer.Option(None, "--seed", help="Seed of networks, replay and robots."),
    log: str = typer.Option(
        None, "--log", help="Mirror metrics.jsonl into RUN/tensorboard (tensorboard) or not (none)."
    ),
    device: str = typer.Option(None, "--device", help="Learner device: auto, cpu, cuda[:N]."),
    config: Path = typer.Option(None, "--config", help="YAML/JSON file overriding the preset."),
    world: Path = typer.Option(
        None,
        "--world",
        help="YAML/JSON file overriding the preset's world (its fields, or a `world:` section "
        "as `collect --config` takes): the world a --prefill dataset was collected in.",
    ),
    sets: list[str] = typer.Option(
        None, "--set", help=SET_HELP + " world.FIELD goes to the world (after --world)."
    ),
    backend: str = typer.Option(
        "process",
        "--backend",
        help="process, inline (robots in turn in this process: repeatable) or ray.",
    ),
    address: str = typer.Option(
        None, "--address", help="With --backend ray: auto or ray://HOST:PORT (default: local)."
    ),
    max_restarts: int = typer.Option(
        None,
        "--max-restarts",
        help="With --backend ray: times Ray restarts a lost robot (default 3; 0: a lost "
        "robot ends the run).",
    ),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out."),
) -> None:
    """Train D4PG/DDPG (on frozen latents, or with the conv trained: interleaved, pure).

    Evaluations go to RUN/metrics.jsonl.
    """
    from graspsrl.collect import world_config
    from graspsrl.collect.config import world_from_file
    from graspsrl.config import parse_sets, replace, resolve, take_section
    from graspsrl.rl import Backend, TrainProgress, new_run, rl_config, train

    world_sets, rl_sets = take_section(parse_sets(sets), "world")
    the_world = world_config(preset) if world is None else world_from_file(preset, world)
    if world_sets:
        the_world = replace(the_world, world_sets, prefix="world.")
    cfg = resolve(
        rl_config,
        preset,
        config,
        {
            "level": level,
            "algo": algo,
            "robots": robots,
            "steps": steps,
            "variant": variant,
            "seed": seed,
            "device": device,
            "n_step": n_step,
            "any_object_success": any_object,
            "learner_threads": learner_threads,
            "log": log,
        },
        rl_sets,
    )
    if network is None:
        from graspsrl.srl import srl_config

        network = srl_config(preset).network
    run = new_run(
        cfg,
        encoder,
        world=the_world,
        prefill=prefill,
        network=network,
        coord_conv=coord_conv,
        backend=Backend(backend, address, max_restarts),
    )
    with progress() as bar:
        variant = "" if cfg.variant == "frozen" else f" {cfg.variant}"
        label = f"rl {cfg.algo} {cfg.level}{variant}"
        task = bar.add_task(label, total=cfg.steps, info="")

        def on_progress(p: TrainProgress) -> None:
            ev = "–" if p.mean_success_rate is None else f"{p.mean_success_rate:.0%}"
            info = f"{p.transitions} transitions, {p.episodes} episodes, eval {ev}"
            bar.update(task, completed=p.step, total=p.total, info=info)

        result = train(run, out, resume=resume, callback=on_progress)
    ev = "none yet" if result.mean_success_rate is None else f"{result.mean_success_rate:.1%}"
    console.print(
        f"[green]step {result.steps}[/]: {result.episodes} episodes, {result.transitions} "
        f"transitions, last eval {ev}, {result.elapsed_s:.0f} s → {result.run_dir}",
        highlight=False,
    )


@rl_app.command("eval")
def eval_cmd(
    run: Path = typer.Argument(..., help="RL run directory written by `graspsrl rl train`."),
    episodes: int = typer.Option(100, "--episodes", "-n", help="Test episodes."),
    policy: str = typer.Option(
        "actor",
        "--policy",
        help="actor (the run's, noise-free), scripted (sigma 0.05 as collected), "
        "scripted-clean (noise-free) or expert (the privileged grasp planner, the world's "
        "ceiling).",
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the test scenes."),
    paired: bool = typer.Option(
        True,
        "--paired/--persistent",
        help="Episode k of every policy starts from the same seeded bin (default), or one "
        "persistent pile seeded once.",
    ),
    bin_trials: int = typer.Option(
        1,
        "--bin-trials",
        help="Trials per seeded bin: 1 gives every episode a fresh bin; 10 is the paper's "
        "evaluation (10 grasps in one bin of test objects, a grasped object leaves it; the "
        "in-training protocol). Recorded in RUN/episodes[-POLICY]-binsK.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON on stdout."),
) -> None:
    """Success rate (Wilson 95 % interval) of the run's actor on test objects."""
    from graspsrl.rl import read_run
    from graspsrl.rl.use.evaluate import check_bin_trials, evaluate

    read_run(run)  # a wrong path or value fails before the progress bar shows
    check_bin_trials(bin_trials, paired, episodes, cli=True)
    with progress(transient=as_json) as bar:
        on_episode = episode_task(bar, f"eval {policy}", episodes)
        result = evaluate(
            run,
            episodes=episodes,
            policy=policy,
            seed=seed,
            paired=paired,
            bin_trials=bin_trials,
            on_episode=on_episode,
        )
    if as_json:
        print_json(result.to_json())
        return
    s = result.stats
    lo, hi = s.ci95
    console.print(
        f"[bold]{policy}[/] (step {result.learner_step}) on test objects: success "
        f"{s.success_rate:.1%} [{lo:.1%}, {hi:.1%}] 95% CI over {s.episodes} episodes "
        f"(target {result.target_successes}, any object {result.any_successes}"
        f"{f'; {bin_trials} trials per bin' if bin_trials > 1 else ''}); "
        f"mean length {s.mean_length:.2f}",
        highlight=False,
    )
    if result.outcomes is not None:  # how the failures end
        console.print(
            "  outcomes: " + ", ".join(f"{k} {v}" for k, v in result.outcomes.items()),
            highlight=False,
        )


@rl_app.command("plot")
def plot_cmd(
    runs: list[Path] = typer.Argument(..., help="One or more RL run directories."),
    out: Path = typer.Option(..., "--out", "-o", help="PNG file to write."),
    baseline: float = typer.Option(None, "--baseline", help="Scripted success to draw, 0..1."),
    window: int = typer.Option(None, "--window", help="Points in the moving average."),
    x: str = typer.Option(
        "steps",
        "--x",
        help="x axis: steps (learner updates), transitions (online) or time (the run's "
        "wall-clock minutes).",
    ),
    label: list[str] = typer.Option(None, "--label", help="Legend label per run (in order)."),
    line: list[str] = typer.Option(
        None, "--line", help="Extra dashed baseline NAME=RATE (0..1), repeatable."
    ),
    title: str = typer.Option(None, "--title", help="Figure title."),
) -> None:
    """Raw and smoothed success curves of several runs, overlaid (like the paper's figure)."""
    from graspsrl.errors import ConfigError
    from graspsrl.rl.use.plot import plot_runs

    lines = _lines(line)
    if label and len(label) != len(runs):
        raise ConfigError(f"--label given {len(label)} times for {len(runs)} runs")
    path = plot_runs(
        runs,
        out,
        baseline=baseline,
        baselines=lines,
        window=window,
        labels=label or None,
        x=x,
        title=title,
    )
    console.print(f"[green]wrote[/] {path}")


def _lines(items: list[str] | None) -> dict[str, float]:
    """``--line NAME=RATE`` options as ``{NAME: RATE}`` (one-line ConfigError otherwise)."""
    from graspsrl.errors import ConfigError

    lines = {}
    for item in items or []:
        name, _, value = item.rpartition("=")
        try:
            lines[name] = float(value)
        except ValueError:
            raise ConfigError(f"--line expects NAME=RATE, got {item!r}") from None
    return lines


@rl_app.command("curve")
def curve_cmd(
    runs: list[Path] = typer.Argument(..., help="RL runs trained with snapshot_every > 0."),
    episodes: int = typer.Option(50, "--episodes", "-n", help="Paired test bins a snapshot."),
    seed: int = typer.Option(7, "--seed", help="Seed of the test bins (rl eval's)."),
    bin_trials: int = typer.Option(
        1, "--bin-trials", help="Trials per seeded bin (10: the paper's protocol)."
    ),
    every: int = typer.Option(1, "--every", help="Evaluate every N-th snapshot (the last always)."),
    out: Path = typer.Option(None, "--out", "-o", help="PNG: rate against steps and minutes."),
    line: list[str] = typer.Option(
        None, "--line", help="Dashed baseline NAME=RATE (0..1), repeatable."
    ),
    label: list[str] = typer.Option(None, "--label", help="Legend label per run (in order)."),
    rate: str = typer.Option(
        "success_rate",
        "--rate",
        help="success_rate (each run's rule), target_success_rate or any_success_rate.",
    ),
    title: str = typer.Option(None, "--title", help="Figure title."),
    as_json: bool = typer.Option(False, "--json", help="Print the curves as JSON on stdout."),
) -> None:
    """A learning curve with intervals: each kept snapshot's actor on the same paired test
    bins (RUN/curve/n<N>-s<SEED>.json; a killed curve resumes)."""
    from graspsrl.errors import ConfigError
    from graspsrl.rl import read_run
    from graspsrl.rl.use.curve import curve, plot_curves

    if label and len(label) != len(runs):
        raise ConfigError(f"--label given {len(label)} times for {len(runs)} runs")
    lines = _lines(line)
    for run in runs:
        read_run(run)  # every path checked before the first snapshot is played
    curves = {}
    for k, run in enumerate(runs):
        curves[label[k] if label else run.name] = curve(
            run, episodes=episodes, seed=seed, bin_trials=bin_trials, every=every,
            say=lambda text: console.print(text, highlight=False) if not as_json else None,
        )  # fmt: skip
    if out is not None:
        path = plot_curves(curves, out, baselines=lines, rate=rate, title=title)
        if not as_json:
            console.print(f"[green]wrote[/] {path}")
    if as_json:
        print_json(curves)
        return
    for name, data in curves.items():
        console.print(f"[bold]{name}[/] on {episodes} paired test bins (seed {seed}):")
        for p in data["points"]:
            lo, hi = p["ci95"]
            console.print(
                f"  step {p['step']:>7}  {p['time_s'] / 60:6.1f} min  "
                f"{p['online_transitions']:>7} transitions  {p['success_rate']:6.1%} "
                f"[{lo:.1%}, {hi:.1%}]",
                highlight=False,
            )


@rl_app.command("diagnose")
def diagnose_cmd(
    run: Path = typer.Argument(..., help="RL run directory (variant frozen) with a checkpoint."),
    max_rows: int = typer.Option(5000, "--max-rows", help="Newest rows per replay group."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON on stdout."),
) -> None:
    """The critic's Q on successful, failed and other replay transitions, and the actor's."""
    from graspsrl.rl.use.diagnose import critic_diagnostics

    result = critic_diagnostics(run, max_rows=max_rows)
    if as_json:
        print_json(result)
        return
    for name, g in result["groups"].items():
        q = "–" if g["q_mean"] is None else f"{g['q_mean']:+.3f} ± {g['q_std']:.3f}"
        console.print(f"{name:16s} {g['count']:7d} transitions, Q {q}", highlight=False)


@rl_app.command("behaviour")
def behaviour_cmd(
    datasets: list[str] = typer.Argument(
        ..., help="Recordings of `rl eval` (RUN/episodes[-POLICY][-binsK]) or any dataset."
    ),
) -> None:
    """How a policy grasps: closes, close height, placement error, holds (one JSON line each)."""
    from graspsrl.rl.use.behaviour import behaviour

    for url in datasets:
        print(json.dumps(behaviour(url)))


COMPARE_HELP = (
    "Paired comparison of two sides on the bins both played (JSON on stdout).\n\n"
    "graspsrl compare --a REC... --b REC... [--by-run] [--resamples N] [--seed S] "
    "[--bands CM,CM [--walls FILE.json...]]\n\n"
    "Each REC is an `rl eval` recording (RUN/episodes for an actor, RUN/episodes-POLICY for "
    "a script) or an evaluation's JSON with its per_episode outcomes (`rl eval --json` saved "
    "to FILE.json, an experiment's ROOT/eval/*.json); bins are matched by their reset seed "
    "and the interval is a paired bootstrap over bins. --by-run: each recording is one "
    "training run, and the interval includes the spread between runs (with Welch's test "
    "over the runs). --bands 4,8: the same comparison within bands of the target's start "
    "distance to the bin's nearest wall [cm], read from the evaluation JSONs that keep "
    "per_episode.wall_cm (either side's, or --walls FILE.json: one evaluation of the same "
    "bins)."
)


def compare_cmd(ctx: typer.Context) -> None:
    from graspsrl.errors import ConfigError
    from graspsrl.rl.use.compare import compare

    sides: dict[str, list[str]] = {"--a": [], "--b": [], "--walls": []}
    options = {"--resamples": "10000", "--seed": "0", "--bands": ""}
    by_run, current = False, None
    args = list(ctx.args)
    while args:
        arg = args.pop(0)
        if arg in sides:
            current = sides[arg]
        elif arg in options:
            if not args:
                raise ConfigError(f"{arg} needs a value")
            options[arg] = args.pop(0)
        elif arg == "--by-run":
            by_run = True
        elif arg.startswith("-"):
            raise ConfigError(
                f"unknown option {arg!r}; known: --a, --b, --by-run, --resamples, --seed, "
                "--bands, --walls"
            )
        elif current is None:
            raise ConfigError(f"{arg!r}: name the side first (--a REC... --b REC...)")
        else:
            current.append(arg)
    try:
        resamples, seed = int(options["--resamples"]), int(options["--seed"])
    except ValueError:
        raise ConfigError("--resamples and --seed take whole numbers") from None
    bands = None
    if options["--bands"]:
        try:
            bands = [float(x) for x in options["--bands"].split(",")]
        except ValueError:
            raise ConfigError(
                f"--bands takes band edges in cm, comma-separated, got {options['--bands']!r}"
            ) from None
    elif sides["--walls"]:
        raise ConfigError("--walls names where the bins' wall distances come from: add --bands")
    out = compare(sides["--a"], sides["--b"], resamples=resamples, seed=seed, runs=by_run,
                  bands=bands, walls=sides["--walls"])  # fmt: skip
    print(json.dumps(out))


def register(app: typer.Typer) -> None:
    app.add_typer(rl_app, name="rl")
    app.command(
        "compare",
        help=COMPARE_HELP,
        context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    )(compare_cmd)
