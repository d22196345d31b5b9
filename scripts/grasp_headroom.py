"""How much better than the script can a policy with the truth state do? (issue 10 evidence)

    python scripts/grasp_headroom.py [--episodes 100] [--preset cpu] [--seed 7]
        [--modes script,collected,perpendicular,retry] [--set gripper_force=20 ...]

Plays scripted variants on the same paired test bins as ``graspsrl rl eval
--seed 7`` (``bin_seed(seed, k)``) and prints one JSON object of target success rates
with 95 % Wilson intervals:

- ``script``: the noise-free script (``--policy scripted-clean``);
- ``collected``: the script as the datasets collect it (σ = 0.05, ``--policy scripted``);
- ``perpendicular``: the same with the wrist yaw set across the target's yaw (the truth state
  holds their difference as sin/cos 2Δ, so a truth policy can learn this);
- ``retry``: the script, and when the pads hold nothing after the close, the gripper
  reopens and a second script runs from there (a new yaw), inside the T = 15 steps (the
  truth state's held flag shows whether a grasp holds);
- ``offset_retry``: the noise-free script's first grasp; when the pads hold nothing, the
  gripper reopens, rises 3.5 cm, moves 2.5 cm across the fingers' closing axis, descends and
  closes again, then once more 2.5 cm to the other side (up to 3 grasps in T = 15 steps);
- ``slow_lift``: the noise-free script, but after the close the gripper holds one step and
  lifts in ``--lift-steps`` (8) even steps instead of 3 random ones (a slip is a lift
  effect or it is not);
- ``retry_slow_lift``: both, inside T = 15: one offset retry, then the hold and the slow
  lift (``--lift-steps`` capped so the episode fits).

The ``play`` variants change only what the policy chooses, never the world, so any gain is
room a policy with the truth state could learn. The paper's reward (−0.05 per step, +1 on
success) charges each extra step: a variant's expected return is printed beside its rate.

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
from graspsrl.rl.use.evaluate import bin_seed

OUTCOMES = ("success", "empty_close", "other_object", "target_lost")
PLANNED = ("offset_retry", "slow_lift", "retry_slow_lift")
LIFT_STEPS = [8]  # --lift-steps


def outcome_of(info: dict, held_after_close: int) -> str:
    """The episode's class (see :func:`play`) from its last ``info`` and what the pads held
    right after the (last) close."""
    if info["success"]:
        return "success"
    if held_after_close < 0:
        return "empty_close"
    return "target_lost" if held_after_close == int(info["target_id"]) else "other_object"


def play(env: ClutterGraspEnv, mode: str, seed: int, k: int) -> tuple[bool, bool, str, int]:
    """(target success, whether a second grasp ran, outcome, steps) of paired episode ``k``.

    The outcome classifies the (last) grasp by what the pads held right after the close:
    ``success``; ``empty_close`` (nothing); ``other_object`` (another body: the target's
    neighbour); ``target_lost`` (the target, gone by the end: it slipped on the way up)."""
    policy = ScriptedPolicy(seed=k, noise_std=NOISE_STD if mode == "collected" else 0.0)
    obs, info = env.reset(seed=bin_seed(seed, k))
    if mode in PLANNED:
        return _play_planned(env, mode, policy, obs, info)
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
    return bool(info["success"]), offset > 0, outcome_of(info, held_after_close), int(info["step"])


def _play_planned(  # noqa: C901 (one straight sequence of grasp phases)
    env: ClutterGraspEnv, mode: str, policy: ScriptedPolicy, obs: dict, info: dict
) -> tuple[bool, bool, str, int]:
    """``offset_retry`` and ``slow_lift`` (see the module doc): the script's target point and
    yaw, then a fixed sequence of absolute actions; returns what :func:`play` returns."""
    plan = policy._make_plan(obs, info)  # the noise-free script's (x, y, yaw) for this bin
    x, y, yaw_a = float(plan[0, 0]), float(plan[0, 1]), float(plan[0, 3])
    yaw = yaw_a * WORKSPACE.yaw_range
    # The pads close along the tool's y axis; "across" it is the tool's x axis in the world.
    across = np.array([math.cos(yaw), math.sin(yaw)]) * 0.025 / WORKSPACE.half_extent
    rise = 2 * 0.035 / (WORKSPACE.z_high - WORKSPACE.z_low)  # 3.5 cm in action units

    def act(xy: np.ndarray, z: float, open_: bool, end: bool = False) -> np.ndarray:
        a = (xy[0], xy[1], z, yaw_a, 1.0 if open_ else -1.0, 1.0 if end else -1.0)
        return np.clip(np.array(a, dtype=np.float32), -1.0, 1.0)

    xy0 = np.array([x, y])
    done, retried, held_after_close = False, False, -1

    def run(actions: list[np.ndarray]) -> None:
        nonlocal obs, info, done
        for a in actions:
            if done:
                return
            obs, _, term, trunc, info = env.step(a)
            done = term or trunc

    run([act(xy0, float(plan[i, 2]), True) for i in range(DESCENT_STEPS)] + [act(xy0, -1, False)])
    held_after_close = int(info["held_id"]) if not done else -1
    xy = xy0
    if mode in ("offset_retry", "retry_slow_lift"):
        for shift in (across, -across)[: 2 if mode == "offset_retry" else 1]:
            if done or info["held_id"] >= 0:
                break
            retried, xy = True, xy0 + shift
            run([act(xy0, -1 + rise, True), act(xy, -1 + rise, True)])
            run([act(xy, -1, True), act(xy, -1, False)])
            held_after_close = int(info["held_id"]) if not done else held_after_close
    if mode == "offset_retry":
        run([act(xy, z, False) for z in (-0.5, 0.0)] + [act(xy, float(plan[-1, 2]), False, True)])
    else:
        steps = min(LIFT_STEPS[0], env.config.max_steps - int(info["step"]) - 1)
        lift = np.linspace(-1.0, float(plan[-1, 2]), steps + 1)[1:]
        last = len(lift) - 1
        hold = [act(xy, -1, False)]
        run(hold + [act(xy, float(z), False, i == last) for i, z in enumerate(lift)])
    while not done:  # the env ends the episode at T at the latest
        run([act(xy, float(plan[-1, 2]), False, True)])
    return bool(info["success"]), retried, outcome_of(info, held_after_close), int(info["step"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--modes", default="script,perpendicular,retry")
    ap.add_argument("--lift-steps", type=int, default=8, help="slow_lift's even lift steps")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a world field to change, e.g. gripper_force=20 (repeatable)",
    )
    args = ap.parse_args()
    LIFT_STEPS[0] = args.lift_steps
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
        "lift_steps": args.lift_steps,
    }
    for mode in args.modes.split(","):
        runs = [play(env, mode, args.seed, k) for k in range(args.episodes)]
        wins = sum(r[0] for r in runs)
        lo, hi = wilson_interval(wins, args.episodes)
        out[mode] = {
            "success_rate": wins / args.episodes,
            "ci95": [round(lo, 3), round(hi, 3)],
            "second_attempts": sum(r[1] for r in runs),
            "outcomes": {o: sum(1 for r in runs if r[2] == o) for o in OUTCOMES},
            "mean_steps": round(float(np.mean([r[3] for r in runs])), 2),
            # the paper's return: +1 on success, -0.05 on every step (the world's fields)
            "mean_return": round(
                float(
                    np.mean([r[0] * world.success_reward - world.step_penalty * r[3] for r in runs])
                ),
                4,
            ),
        }
    env.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
