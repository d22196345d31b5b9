"""Where does an RL run's actor close, against the expert's grasp point?

    python scripts/close_error.py RUN [--bins 30] [--seed 7]

Plays the run's actor noise-free on the first ``--bins`` paired test bins of ``--seed`` (the
bins ``rl eval --seed`` plays: :func:`graspsrl.rl.use.evaluate.bin_seed`) in the run's own
world, with the scene truth on (``info["scene_truth"]``: not physics). At every step where the
open gripper is told to close, it measures where the action sends the tool against the point
the privileged expert plans from: the centre of the target's top view, its narrow-axis yaw
and its top. Prints one JSON object:

- ``xy_cm``: the horizontal distance from the action's tool point to that centre (median, p90);
- ``yaw_deg``: the wrist's yaw against the narrow-axis yaw, folded to [0°, 90°] (a parallel
  gripper is symmetric under a half turn; a policy blind to the yaw has a median near 45°);
- ``dz_cm``: the action's height less the target's top (median).

The noise-free script aims at the target's base origin (``info["target_pose"]``), not at the
top view's centre; ``--policy scripted-clean`` measures it the same way.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np
import torch

from graspsrl.collect import ClutterGraspEnv
from graspsrl.rl.run import read_run
from graspsrl.rl.use.evaluate import bin_seed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--bins", type=int, default=30)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--policy", default="actor", choices=("actor", "scripted-clean"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    spec = read_run(args.run)
    world = dataclasses.replace(spec.world, split="test", scene_truth=True)
    if args.policy == "actor":
        from graspsrl.rl import load_policy

        policy = load_policy(args.run)
        act = policy.act
    else:
        from graspsrl.rl.use.evaluate import baseline_acting

        scripted, observe = baseline_acting("scripted-clean", args.seed)

        def act(o, i):  # type: ignore[no-untyped-def]
            latent, state = observe(o, i)
            return scripted(o, i, latent, state)

    env = ClutterGraspEnv(config=world)
    xy, yaw_err, dz = [], [], []
    try:
        for b in range(args.bins):
            obs, info = env.reset(seed=bin_seed(args.seed, b))
            done = False
            while not done:
                a = np.asarray(act(obs, info))
                if a[4] <= 0.5 and obs["state"][0] > 0.5:  # the open gripper is told to close
                    g, s = info["gripper_pose"].astype(np.float64), info["scene_truth"]
                    goal, yaw = env.workspace.to_world(a)
                    xy.append(float(np.linalg.norm(goal[:2] - (g[:2] + s[:2]))) * 100)
                    want = g[3] + 0.5 * math.atan2(float(s[4]), float(s[5]))
                    off = (yaw - want + math.pi / 2) % math.pi - math.pi / 2
                    yaw_err.append(abs(math.degrees(off)))
                    dz.append(float(goal[2] - (g[2] + s[2])) * 100)
                obs, _, terminated, truncated, info = env.step(a)
                done = terminated or truncated
    finally:
        env.close()
    out = {"run": args.run, "policy": args.policy, "bins": args.bins, "closes": len(xy)}
    if xy:
        out |= {
            "xy_cm": {"median": round(float(np.median(xy)), 2),
                      "p90": round(float(np.percentile(xy, 90)), 2)},
            "yaw_deg": {"median": round(float(np.median(yaw_err)), 1),
                        "p90": round(float(np.percentile(yaw_err, 90)), 1)},
            "dz_cm": {"median": round(float(np.median(dz)), 2)},
        }  # fmt: skip
    print(json.dumps(out))


if __name__ == "__main__":
    main()
