"""How much better than the script can a policy with the truth state do? (issue 10 evidence)

    python scripts/grasp_headroom.py [--episodes 100] [--preset cpu] [--seed 7]
        [--modes script,collected,perpendicular,retry] [--set gripper_force=20 ...]

Plays scripted variants on the same paired test bins as ``graspsrl rl eval
--seed 7`` (``episode_seed(seed, k)``) and prints one JSON object of target success rates
with 95 % Wilson intervals:

- ``script``: the noise-free script (``--policy scripted-clean``);
- ``collected``: the script as the datasets collect it (σ = 0.05, ``--policy scripted``);
- ``perpendicular``: the same with the wrist yaw set across the target's yaw (the truth state
  holds their difference as sin/cos 2Δ, so a truth policy can learn this);
- ``retry``: the script, and when the pads hold nothing after the close, the gripper
  reopens and a second script runs from there (a new yaw), inside the T = 15 steps (the
  truth state's held flag shows whether a grasp holds).

These are scripted upper references, not learned policies: they bound what the truth
baseline could gain over the script without changing the world.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np
import pybullet as p
import torch

from graspsrl.collect.config import world_config
from graspsrl.collect.env import ClutterGraspEnv
from graspsrl.collect.scripted import DESCENT_STEPS, NOISE_STD, ScriptedPolicy
from graspsrl.collect.world import WORKSPACE
from graspsrl.core.stats import wilson_interval
from graspsrl.rl.evaluate import episode_seed

OUTCOMES = ("success", "empty_close", "other_object", "target_lost")


def play(env: ClutterGraspEnv, mode: str, seed: int, k: int) -> tuple[bool, bool, str]:
    """(target success, whether a second script ran, outcome) of paired episode ``k``.

    The outcome classifies the (last) grasp by what the pads held right after the close:
    ``success``; ``empty_close`` (nothing); ``other_object`` (another body: the target's
    neighbour); ``target_lost`` (the target, gone by the end: it slipped on the way up)."""
    policy = ScriptedPolicy(seed=k, noise_std=NOISE_STD if mode == "collected" else 0.0)
    obs, info = env.reset(seed=episode_seed(seed, k))
    start = info["gripper_pose"]  # a new script plans from the starting height again
    offset = 0  # the step the current script started at
    done = False
    held_after_close = -1
    while not done:
        if info["step"] - offset == DESCENT_STEPS + 1:
            held_after_close = int(info["held_id"])
        if mode == "retry" and info["step"] - offset == DESCENT_STEPS + 1 and info["held_id"] < 0:
            offset = int(info["step"])  # nothing held after the close: start a new script
        action = policy.act(
            obs, {**info, "step": int(info["step"]) - offset, "gripper_pose": start}
        )
        if mode == "perpendicular":
            tq = info["target_pose"][3:]
            yaw = p.getEulerFromQuaternion([float(q) for q in tq])[2] + math.pi / 2
            yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2  # a parallel gripper: mod π
            action[3] = np.clip(yaw / WORKSPACE.yaw_range, -1.0, 1.0)
        obs, _, term, trunc, info = env.step(action)
        done = term or trunc
    if info["success"]:
        outcome = "success"
    elif held_after_close < 0:
        outcome = "empty_close"
    elif held_after_close == int(info["target_id"]):
        outcome = "target_lost"
    else:
        outcome = "other_object"
    return bool(info["success"]), offset > 0, outcome


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--modes", default="script,perpendicular,retry")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a world field to change, e.g. gripper_force=20 (repeatable)",
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    world = dataclasses.replace(world_config(args.preset), split="test")
    changes = {}
    for item in args.set:
        key, _, value = item.partition("=")
        changes[key] = type(getattr(world, key))(value)
    world = dataclasses.replace(world, **changes)
    env = ClutterGraspEnv(config=world)
    out: dict[str, object] = {
        "preset": args.preset,
        "episodes": args.episodes,
        "seed": args.seed,
        "world_changes": changes,
    }
    for mode in args.modes.split(","):
        runs = [play(env, mode, args.seed, k) for k in range(args.episodes)]
        wins = sum(w for w, _, _ in runs)
        lo, hi = wilson_interval(wins, args.episodes)
        out[mode] = {
            "success_rate": wins / args.episodes,
            "ci95": [round(lo, 3), round(hi, 3)],
            "second_attempts": sum(r for _, r, _ in runs),
            "outcomes": {o: sum(1 for *_, x in runs if x == o) for o in OUTCOMES},
        }
    env.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
