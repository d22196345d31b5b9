"""How much better than the script can a policy with the truth state do? (issue 10 evidence)

    python scripts/grasp_headroom.py [--episodes 100] [--preset cpu] [--seed 7]

Plays three noise-free scripted variants on the same paired test bins as ``graspsrl rl eval
--seed 7`` (``episode_seed(seed, k)``) and prints one JSON object of target success rates
with 95 % Wilson intervals:

- ``script``: the noise-free script (``--policy scripted-clean``);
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
from graspsrl.collect.scripted import DESCENT_STEPS, ScriptedPolicy
from graspsrl.collect.world import WORKSPACE
from graspsrl.core.stats import wilson_interval
from graspsrl.rl.evaluate import episode_seed


def play(env: ClutterGraspEnv, mode: str, seed: int, k: int) -> tuple[bool, bool]:
    """(target success, whether a second script ran) of paired episode ``k``."""
    policy = ScriptedPolicy(seed=k, noise_std=0.0)
    obs, info = env.reset(seed=episode_seed(seed, k))
    start = info["gripper_pose"]  # a new script plans from the starting height again
    offset = 0  # the step the current script started at
    done = False
    while not done:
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
    return bool(info["success"]), offset > 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    torch.set_num_threads(1)
    env = ClutterGraspEnv(config=dataclasses.replace(world_config(args.preset), split="test"))
    out: dict[str, object] = {"preset": args.preset, "episodes": args.episodes, "seed": args.seed}
    for mode in ("script", "perpendicular", "retry"):
        runs = [play(env, mode, args.seed, k) for k in range(args.episodes)]
        wins = sum(w for w, _ in runs)
        lo, hi = wilson_interval(wins, args.episodes)
        out[mode] = {
            "success_rate": wins / args.episodes,
            "ci95": [round(lo, 3), round(hi, 3)],
            "second_attempts": sum(r for _, r in runs),
        }
    env.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
