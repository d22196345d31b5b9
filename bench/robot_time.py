"""Robot time: RL robot transitions per second per core, a world against itself with the speed
changes, side by side in one run.

Two :class:`~graspsrl.rl.loop.robots.RLRobot` s play scripted episodes (learner step 0: every
episode is the paper's exploration script) in the world of ``--preset`` (``cpu``: 360² frames,
EGL) with ``--set`` changes, one as it is (``base``) and one with ``--speed`` changes on top
(default ``object_collision=hull``: each object collides as its mesh's convex hull vertices
only, the same geometry). Both use the same renderer, level, encoder and seeded bins, and take
turns episode by episode, so both see the same load on a shared machine. Every transition a
robot makes is timed in wall time and in this process's CPU time (all its threads: what a
transition costs a core), resets included, split as ``bench/rl.py`` splits it.

Prints JSON::

    {"preset", "level", "srl_preset", "encoder", "changes", "speed", "episodes",
     "base": {"steps", "transitions_per_core_s", "transitions_per_s", "step_ms", "physics_ms",
              "render_ms", "disentangle_ms", "encode_ms", "act_ms", "other_ms"},
     "fast": {...},
     "speedup": {"per_core", "wall", "physics"}}

``speedup`` is fast / base of the rates (and base / fast of ``physics_ms``). The task the two
worlds pose must be the same: ``scripts/world_calibration.py`` plays both on 300 paired bins.

Usage: ``python bench/robot_time.py [--preset cpu] [--steps 60] [--level L3]
[--srl-preset cpu] [--set num_objects=55 ...] [--speed object_collision=hull]
[--encoder random|truth|truth-scene]``. A truth run's robots render no camera
(``render_images=false``): ``--encoder truth --speed render_images=false`` times that
change against the same robots rendering it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch

from graspsrl.collect import world_config
from graspsrl.collect.env import TimedEnv
from graspsrl.config import parse_sets, replace
from graspsrl.rl import new_run, rl_config
from graspsrl.rl.loop.robots import RLRobot

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.rl import step_split_ms  # noqa: E402  (bench/ is not a package: the repo root is)


def _changes(items: list[str]) -> dict[str, Any]:
    """``["num_objects=55"]`` -> ``{"num_objects": 55}`` (YAML scalars, as ``--set`` reads them)."""
    return parse_sets(items)


def _robot(world: Any, level: str, srl_preset: str, encoder: str) -> tuple[RLRobot, TimedEnv]:
    cfg = dataclasses.replace(rl_config("cpu"), level=level, eval_trials=0)
    run = new_run(cfg, encoder, world=world, network=srl_preset)  # the cost is the weights'
    # the world as given (a truth run turns its camera off: the speed change to time)
    run = dataclasses.replace(run, world=dataclasses.replace(
        run.world, render_images=world.render_images))  # fmt: skip
    robot = RLRobot(run, 0)
    robot.env.close()
    env = TimedEnv(config=robot.world)
    robot.env = env
    return robot, env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--steps", type=int, default=60, help="transitions timed per world")
    ap.add_argument("--level", default="L3")
    ap.add_argument("--srl-preset", default="cpu")
    ap.add_argument("--set", action="append", default=[], help="a world field for both: K=V")
    ap.add_argument("--speed", action="append", default=None, help="the speed change: K=V")
    ap.add_argument(
        "--encoder", default="random", help="random (an untrained --srl-preset), truth, truth-scene"
    )
    args = ap.parse_args()
    torch.set_num_threads(1)  # one core per robot, as rl train runs them
    changes = _changes(args.set)
    speed = _changes(args.speed or ["object_collision=hull"])
    base_world = replace(world_config(args.preset), changes)
    worlds = {"base": base_world, "fast": replace(base_world, speed)}
    robots = {
        name: _robot(w, args.level, args.srl_preset, args.encoder) for name, w in worlds.items()
    }
    cpu = dict.fromkeys(robots, 0.0)
    wall = dict.fromkeys(robots, 0.0)
    for robot, _ in robots.values():
        robot.run_episode()  # the first reset builds the scene: not timed
        t = robot.timings
        t.env = t.disentangle = t.encode = t.act = 0.0
        t.steps = 0
    for _, env in robots.values():
        env.physics_s = env.render_s = 0.0
    episodes = 0
    while min(r.timings.steps for r, _ in robots.values()) < args.steps:
        for name, (robot, _) in robots.items():
            c0, w0 = time.process_time(), time.perf_counter()
            robot.run_episode()  # resets included: they are part of a robot's work
            cpu[name] += time.process_time() - c0
            wall[name] += time.perf_counter() - w0
        episodes += 1
    out: dict[str, Any] = {}
    for name, (robot, env) in robots.items():
        n = robot.timings.steps
        ms = step_split_ms(robot.timings, env, wall[name])
        out[name] = {
            "steps": n,
            "transitions_per_core_s": round(n / cpu[name], 3),
            "transitions_per_s": round(n / wall[name], 3),
            **{k: round(v, 2) for k, v in ms.items()},
        }
        robot.close()
    print(json.dumps({
        "preset": args.preset, "level": args.level, "srl_preset": args.srl_preset,
        "encoder": args.encoder,
        "changes": changes, "speed": speed, "episodes": episodes, **out,
        "speedup": {
            "per_core": round(out["fast"]["transitions_per_core_s"]
                              / out["base"]["transitions_per_core_s"], 3),
            "wall": round(out["fast"]["transitions_per_s"] / out["base"]["transitions_per_s"], 3),
            "physics": round(out["base"]["physics_ms"] / out["fast"]["physics_ms"], 3),
        },
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
