"""What a truth run's actor and critic do with the target: `truth_actor_probe.py RUN`.

For the replay's first-step states of a ``--encoder truth`` run (gripper open, empty, at the
start height), sweeps the action's yaw over 41 values (the other five dimensions are the
actor's) and prints one JSON object:

- ``q_yaw_spread``: mean over states of ``max − min`` of ``Q`` along the sweep;
- ``critic_best_vs_across_deg``: mean angle (mod π) between the critic's best yaw and the
  yaw across the target (its base yaw + π/2);
- ``actor_vs_across_deg``: the same for the actor's own yaw;
- ``actor_yaw_std_deg``: the spread of the actor's yaw over those states.

45° is what a yaw unrelated to the target's gives (uniform angles mod π). And the actor's
placement on every stored state (up to ``--states``) of the replay, in cm:

- ``actor_xy_to_target_cm``: median and 90th percentile of the distance between the
  actor's (x, y) and the target's (the tool point plus the truth state's offset);
- ``stored_xy_to_target_cm``: the same for the replay's own actions (the script's, σ = 0.05
  in action units ≈ 1 cm per axis, and the actor's own once the robot acts).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from graspsrl.collect.world import FLOOR_Z, WORKSPACE
from graspsrl.rl.agent.learning import load_learner
from graspsrl.rl.agent.replay import Replay
from graspsrl.rl.run import CHECKPOINT_DIR, REPLAY_DIR, read_run


def mod_pi_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| mod π folded into [0, π/2] [rad]."""
    return np.abs((a - b + math.pi / 2) % math.pi - math.pi / 2)


@torch.no_grad()
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--states", type=int, default=2000, help="first-step states (yaw sweep)")
    ap.add_argument("--placement-rows", type=int, default=7000, help="replay rows (placement)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if read_run(args.run).encoder.kind != "truth":
        raise SystemExit(f"error: {args.run} is not an --encoder truth run")
    ckpt = Path(args.run) / CHECKPOINT_DIR
    learner = load_learner(ckpt)
    learner.actor.eval()
    learner.critic.eval()
    replay = Replay.load_any(ckpt / REPLAY_DIR)
    data, n = replay.arrays(), len(replay)
    lat, st = np.array(data["latent"][:n]), np.array(data["state"][:n])
    start = FLOOR_Z + WORKSPACE.z_high - 0.001
    rows = np.flatnonzero((lat[:, 10] > 0.5) & (lat[:, 11] < 0.5) & (lat[:, 7] > start))
    rows = rows[: args.states]
    latent, state = torch.as_tensor(lat[rows]), torch.as_tensor(st[rows])
    pi = learner.actor(latent, state)
    sweep = np.linspace(-1.0, 1.0, 41)
    q = []
    for y in sweep:
        a = pi.clone()
        a[:, 3] = float(y)
        q.append(learner.q_value(learner.critic, latent, state, a).numpy())
    qs = np.stack(q, 1)
    tl = lat[rows]
    # target yaw = wrist yaw + Δ; the state holds 2Δ as sin/cos, the wrist yaw as sin/cos
    target_yaw = (np.arctan2(tl[:, 3], tl[:, 4]) + 2 * np.arctan2(tl[:, 8], tl[:, 9])) / 2
    across = target_yaw + math.pi / 2
    best = sweep[qs.argmax(1)] * WORKSPACE.yaw_range
    actor_yaw = pi[:, 3].numpy() * WORKSPACE.yaw_range
    every = slice(0, min(args.placement_rows, n))
    actor_all = learner.actor(torch.as_tensor(lat[every]), torch.as_tensor(st[every])).numpy()
    target_xy = (
        lat[every, 0:2] + lat[every, 5:7] - np.array(WORKSPACE.center)
    ) / WORKSPACE.half_extent
    cm = WORKSPACE.half_extent * 100.0
    actor_err = np.linalg.norm(actor_all[:, :2] - target_xy, axis=1) * cm
    stored_err = np.linalg.norm(data["action"][every, :2] - target_xy, axis=1) * cm
    out = {
        "run": args.run,
        "states": len(rows),
        "q_yaw_spread": round(float((qs.max(1) - qs.min(1)).mean()), 4),
        "critic_best_vs_across_deg": round(float(np.degrees(mod_pi_gap(best, across)).mean()), 1),
        "actor_vs_across_deg": round(float(np.degrees(mod_pi_gap(actor_yaw, across)).mean()), 1),
        "actor_yaw_std_deg": round(float(np.degrees(actor_yaw).std()), 1),
        "unrelated_deg": 45.0,
        "actor_xy_to_target_cm": [
            round(float(np.median(actor_err)), 2),
            round(float(np.percentile(actor_err, 90)), 2),
        ],
        "stored_xy_to_target_cm": [
            round(float(np.median(stored_err)), 2),
            round(float(np.percentile(stored_err, 90)), 2),
        ],
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
