"""RL throughput: learner updates/s, and a robot step split into its parts.

**Learner** (at the preset's batch, 256 but tiny's 32, unless ``--batch``): fills a replay
with random latent transitions (256-d latents, the task's dims), runs a few warm-up
updates, then times ``updates`` updates per algorithm — batch sampling included, since
the learner pays for it too.

**Robot** (``--robot-steps N``, 0 to skip): one :class:`~graspsrl.rl.loop.robots.RLRobot` in the
world of ``--world-preset`` plays scripted episodes (learner step 0: every episode is
scripted) and its wall time per step (resets included) is split into physics (substeps),
render, ``disentangle``, ``encode``, acting and the rest. ``encode`` runs the frozen encoder
of ``--encoder RUN``, or a freshly initialised one of ``--srl-preset`` (the same cost).
**Variants** (``--variant-updates N``, 0 to skip): the learners that train the conv
(:class:`~graspsrl.rl.agent.pixel.PixelLearner`) on an image replay of random uint8 level
tensors — ``interleaved`` (``--variant-model``, default fm_ae: FM+AE+D4PG) and ``pure`` —
at each conv preset of ``--variant-nets`` (default tiny,cpu), batch ``--variant-batch``
(default 32), the RL heads of ``--preset``, the default ``actor_trains_encoder``.

Prints JSON::

    {"preset", "batch_size", "threads", "device", "actor_hidden", "critic_hidden",
     "num_atoms", "learner": {"d4pg": {"updates_per_s", "ms_per_update"}, "ddpg": {...}},
     "robot": {"world_preset", "srl_preset", "level", "steps", "step_ms", "physics_ms",
               "render_ms", "disentangle_ms", "encode_ms", "act_ms", "other_ms",
               "disentangle_encode_fraction"},
     "variants": {"algo", "batch_size", "level", "srl_model", "updates",
                  "interleaved": {"tiny": {"updates_per_s", "ms_per_update"}, "cpu": {...}},
                  "pure": {...}}}

Usage: ``python bench/rl.py [--preset cpu] [--updates 200] [--batch 256] [--threads 1]
[--robot-steps 60 --world-preset cpu --srl-preset cpu --level L3 [--encoder RUN]]
[--variant-updates 5 --variant-batch 32 --variant-nets tiny,cpu --variant-model fm_ae]
[--write-costs]`` (``--write-costs``: the D4PG rate and each variant's seconds per update become
the dry run's ``rl_updates_per_s`` and ``pixel_update_s`` in ``experiments/costs.json``)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

import numpy as np
import torch

from graspsrl.collect import world_config
from graspsrl.collect.env import TimedEnv
from graspsrl.experiment.costs import WRITE_COSTS_HELP, bench_command, record_cost
from graspsrl.rl import ALGOS, ImageReplay, Replay, make_learner, new_run, rl_config
from graspsrl.rl.agent.networks import ACTION_DIM, LATENT_DIM, STATE_DIM
from graspsrl.rl.loop.robots import RLRobot


def random_replay(n: int, seed: int) -> Replay:
    """``n`` transitions with latents ~ N(0, 1), actions ~ U(-1, 1), 10 % terminal."""
    rng = np.random.default_rng(seed)
    replay = Replay(n, seed=seed)
    replay.add(
        rng.normal(size=(n, LATENT_DIM)),
        rng.uniform(0, 1, (n, STATE_DIM)),
        rng.uniform(-1, 1, (n, ACTION_DIM)),
        rng.choice([-0.05, 1.0], size=n, p=[0.9, 0.1]),
        (rng.random(n) > 0.1).astype(np.float32),
        rng.normal(size=(n, LATENT_DIM)),
        rng.uniform(0, 1, (n, STATE_DIM)),
    )
    return replay


def learner_throughput(
    algo: str, preset: str, *, updates: int, batch_size: int, device: str
) -> dict[str, float]:
    cfg = dataclasses.replace(rl_config(preset), algo=algo, batch_size=batch_size)
    replay = random_replay(max(4 * batch_size, 10_000), seed=0)
    learner = make_learner(cfg, device=device)
    for _ in range(10):
        learner.sgd_step(replay.sample(batch_size))
    start = time.perf_counter()
    for _ in range(updates):
        learner.sgd_step(replay.sample(batch_size))
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    seconds = time.perf_counter() - start
    return {
        "updates_per_s": round(updates / seconds, 1),
        "ms_per_update": round(1e3 * seconds / updates, 2),
    }


def random_image_replay(n: int, channels: int, seed: int) -> ImageReplay:
    """``n`` transitions of random uint8 images ``(channels, 128, 128)``, 10 % terminal."""
    rng = np.random.default_rng(seed)
    replay = ImageReplay(n, channels=channels, seed=seed)
    shape = (n, channels, 128, 128)
    replay.add(
        rng.integers(0, 256, shape, dtype=np.uint8),
        rng.uniform(0, 1, (n, STATE_DIM)),
        rng.uniform(-1, 1, (n, ACTION_DIM)),
        rng.choice([-0.05, 1.0], size=n, p=[0.9, 0.1]),
        (rng.random(n) > 0.1).astype(np.float32),
        rng.integers(0, 256, shape, dtype=np.uint8),
        rng.uniform(0, 1, (n, STATE_DIM)),
    )
    return replay


def variant_throughput(
    preset: str,
    *,
    nets: list[str],
    model: str,
    level: str,
    updates: int,
    batch_size: int,
    device: str,
) -> dict[str, object]:
    """Updates/s of the interleaved and pure learners (d4pg) at each conv preset."""
    from graspsrl.datasets import LEVEL_CHANNELS
    from graspsrl.rl import EncoderSpec, PixelLearner

    channels = LEVEL_CHANNELS[level]
    replay = random_image_replay(max(2 * batch_size, 64), channels, seed=0)
    out: dict[str, object] = {
        "algo": "d4pg",
        "batch_size": batch_size,
        "level": level,
        "srl_model": model,
        "updates": updates,
    }
    for variant in ("interleaved", "pure"):
        cfg = dataclasses.replace(
            rl_config(preset), algo="d4pg", variant=variant, batch_size=batch_size
        )
        per_net: dict[str, dict[str, float]] = {}
        for net in nets:
            spec = EncoderSpec(net, channels, model if variant == "interleaved" else None)
            learner = PixelLearner(cfg, spec, device=device)
            learner.sgd_step(replay.sample(batch_size))  # first-call allocations: not timed
            start = time.perf_counter()
            for _ in range(updates):
                learner.sgd_step(replay.sample(batch_size))
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            seconds = time.perf_counter() - start
            per_net[net] = {
                "updates_per_s": round(updates / seconds, 3),
                "ms_per_update": round(1e3 * seconds / updates, 1),
            }
        out[variant] = per_net
    return out


def step_split_ms(t: Any, env: TimedEnv, total_s: float) -> dict[str, float]:
    """A robot's mean step [ms] over its ``t.steps`` steps (``total_s`` s of wall time, resets
    included) split into physics, render, disentangle, encode, act and the rest."""
    n = t.steps
    ms = {
        "step_ms": 1e3 * total_s / n,
        "physics_ms": 1e3 * env.physics_s / n,
        "render_ms": 1e3 * env.render_s / n,
        "disentangle_ms": 1e3 * t.disentangle / n,
        "encode_ms": 1e3 * t.encode / n,
        "act_ms": 1e3 * t.act / n,
    }
    # Everything else: IK, contact queries, resets' bookkeeping, the robot's own Python.
    ms["other_ms"] = ms["step_ms"] - sum(v for k, v in ms.items() if k != "step_ms")
    return ms


def robot_split(
    steps: int, *, world_preset: str, srl_preset: str, level: str, encoder_run: str | None
) -> dict[str, object]:
    cfg = dataclasses.replace(rl_config("cpu"), level=level, eval_trials=0)
    # The SRL run's encoder, or an untrained one of ``srl_preset`` (seed 0): a robot's cost
    # does not depend on the weights.
    encoder = "random" if encoder_run is None else encoder_run
    run = new_run(cfg, encoder, world=world_config(world_preset), network=srl_preset)
    robot = RLRobot(run, 0)
    robot.env.close()
    env = TimedEnv(config=robot.world)
    robot.env = env
    robot.run_episode()  # the first reset builds the scene: not timed
    t = robot.timings
    t.env = t.disentangle = t.encode = t.act = 0.0
    t.steps = 0
    env.physics_s = env.render_s = 0.0
    start = time.perf_counter()
    while t.steps < steps:
        robot.run_episode()
    total = time.perf_counter() - start  # resets included: they are part of a robot's work
    robot.close()
    n = t.steps
    ms = step_split_ms(t, env, total)
    return {
        "world_preset": world_preset,
        "srl_preset": srl_preset if encoder_run is None else f"run {encoder_run}",
        "level": level,
        "steps": n,
        **{k: round(v, 2) for k, v in ms.items()},
        "disentangle_encode_fraction": round(
            (ms["disentangle_ms"] + ms["encode_ms"]) / ms["step_ms"], 3
        ),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="cpu", choices=("tiny", "cpu", "paper"))
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--batch", type=int, default=None, help="default: the preset's")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: as is)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--robot-steps", type=int, default=0, help="0: skip the robot split")
    parser.add_argument("--world-preset", default="cpu", choices=("tiny", "cpu", "paper"))
    parser.add_argument("--srl-preset", default="cpu", choices=("tiny", "cpu", "paper"))
    parser.add_argument("--level", default="L3", choices=("L0", "L1", "L2", "L3"))
    parser.add_argument("--encoder", default=None, help="SRL run (default: a fresh encoder)")
    parser.add_argument("--variant-updates", type=int, default=5, help="0: skip the variants")
    parser.add_argument("--variant-batch", type=int, default=32)
    parser.add_argument("--variant-nets", default="tiny,cpu", help="conv presets, comma-separated")
    parser.add_argument("--variant-model", default="fm_ae", help="SRL model of interleaved")
    parser.add_argument("--variant-level", default="L3", choices=("L0", "L1", "L2", "L3"))
    parser.add_argument("--write-costs", action="store_true", help=WRITE_COSTS_HELP)
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    cfg = rl_config(args.preset)
    if args.batch is None:
        args.batch = cfg.batch_size
    result = {
        "preset": args.preset,
        "batch_size": args.batch,
        "threads": torch.get_num_threads(),
        "device": args.device,
        "actor_hidden": list(cfg.actor_hidden),
        "critic_hidden": list(cfg.critic_hidden),
        "num_atoms": cfg.num_atoms,
        "learner": {
            algo: learner_throughput(
                algo, args.preset, updates=args.updates, batch_size=args.batch, device=args.device
            )
            for algo in ALGOS
        },
    }
    if args.robot_steps > 0:
        result["robot"] = robot_split(
            args.robot_steps,
            world_preset=args.world_preset,
            srl_preset=args.srl_preset,
            level=args.level,
            encoder_run=args.encoder,
        )
    if args.variant_updates > 0:
        result["variants"] = variant_throughput(
            args.preset,
            nets=args.variant_nets.split(","),
            model=args.variant_model,
            level=args.variant_level,
            updates=args.variant_updates,
            batch_size=args.variant_batch,
            device=args.device,
        )
    if args.write_costs:
        write_costs(result)
    print(json.dumps(result))


def write_costs(result: dict) -> None:
    """The dry run's ``rl_updates_per_s`` (D4PG, this preset) and ``pixel_update_s`` (each
    variant and conv network at this batch) into ``experiments/costs.json``."""
    note = f"{result['threads']} torch thread(s), {result['device']}"
    record_cost(
        "rl_updates_per_s", result["preset"], result["learner"]["d4pg"]["updates_per_s"],
        unit="updates/s", command=bench_command(),
        note=f"D4PG, batch {result['batch_size']}, {note}",
    )  # fmt: skip
    variants = result.get("variants") or {}
    for variant in ("interleaved", "pure"):
        for net, row in (variants.get(variant) or {}).items():
            key = f"{variant}/{net}/{variants['batch_size']}"
            record_cost("pixel_update_s", key, row["ms_per_update"] / 1e3, unit="s/update",
                        command=bench_command(), note=note)  # fmt: skip


if __name__ == "__main__":
    main()
