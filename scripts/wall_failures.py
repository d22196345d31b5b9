"""Where does a policy fail: near the bin's walls or in the open?

    graspsrl rl eval RUN --episodes 40 --seed 7 --json > EVAL.json      # records RUN/episodes
    python scripts/wall_failures.py RUN/episodes EVAL.json [--bands 4,8]

Reads an ``rl eval`` recording (its episodes in the order played) and the evaluation JSON of
the same run (its ``per_episode.outcome`` classes: success, empty, other, lost, collision) and
bands the episodes by how far the target's base lay from the nearest inner wall of the bin
at the episode's start (cm; the bin is :data:`graspsrl.collect.world.BIN_INNER` wide, centred
at :data:`~graspsrl.collect.world.BIN_CENTER`). Prints one JSON object: for each band
``[lo, hi)`` the episodes, their outcome classes and success rate; for the collisions, the
tool's distance to the nearest wall at the episode's end (cm, median and range) and the last
action's height command (``z``, -1 is the workspace's floor); and for the episodes whose
target lay nearer a wall than the last band edge (8 cm by default), the angle at the first
close between the direction the fingers open along and that wall's normal (deg; 0: the
fingers open towards the wall, 90: along it), each episode's with its outcome.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from graspsrl.collect.rollout import OUTCOMES
from graspsrl.collect.world import close_angle, wall_distance, wall_normal
from graspsrl.datasets import open_dataset


def first_close_angle(actions: np.ndarray, gripper_pose: np.ndarray, normal: np.ndarray) -> float:
    """Degrees [0, 90] between the fingers' opening direction at the first close (the wrist
    yaw after the first action with ``g <= 0.5``, else the last) and ``normal``. ``actions``
    (T, 6) are the actions taken, ``gripper_pose`` (T + 1, 4) the tool's pose at each frame."""
    closes = [k for k in range(len(actions)) if actions[k][4] <= 0.5]
    k = closes[0] if closes else len(actions) - 1
    return close_angle(float(gripper_pose[min(k + 1, len(gripper_pose) - 1)][3]), normal)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording")
    ap.add_argument("eval_json")
    ap.add_argument("--bands", default="4,8", help="band edges in cm (ascending)")
    args = ap.parse_args()
    outcomes = json.loads(Path(args.eval_json).read_text()).get("per_episode", {}).get("outcome")
    if not outcomes:
        sys.exit(f"error: {args.eval_json} holds no per_episode outcome classes")
    ds = open_dataset(args.recording)
    if len(ds.episodes) != len(outcomes):
        sys.exit(f"error: {args.recording} has {len(ds.episodes)} episodes, "
                 f"{args.eval_json} {len(outcomes)}: not the same evaluation")  # fmt: skip
    edges = [0.0, *(float(e) for e in args.bands.split(",")), float("inf")]
    bands = {f"[{lo:g}, {hi:g})": {"episodes": 0, **dict.fromkeys(OUTCOMES, 0)}
             for lo, hi in zip(edges[:-1], edges[1:], strict=True)}  # fmt: skip
    tool_cm, z_cmd, angles = [], [], []
    for i, outcome in enumerate(outcomes):
        a = ds.episode_arrays(i)
        x, y = (float(v) for v in a["truth/target_pose"][0][:2])
        d = 100 * wall_distance(x, y)
        if d < edges[-2]:
            taken = a["action"][:-1]  # the last row is s_T's, with no action
            angle = first_close_angle(taken, a["truth/gripper_pose"], wall_normal(x, y))
            angles.append([round(angle), outcome])
        for (lo, hi), key in zip(zip(edges[:-1], edges[1:], strict=True), bands, strict=True):
            if lo <= d < hi or (lo == 0.0 and d < 0):
                bands[key]["episodes"] += 1
                bands[key][outcome] += 1
        if outcome == "collision":
            tool_cm.append(100 * wall_distance(*a["truth/gripper_pose"][-1][:2]))
            z_cmd.append(float(a["action"][-2][2]))  # the last action taken (the last row is s_T)
    for b in bands.values():
        b["success_rate"] = round(b["success"] / b["episodes"], 3) if b["episodes"] else None
    out = {
        "recording": args.recording,
        "episodes": len(outcomes),
        "bands_cm": bands,
        "collisions": {
            "n": len(tool_cm),
            "tool_to_wall_cm": {"median": round(float(np.median(tool_cm)), 1),
                                "min": round(min(tool_cm), 1), "max": round(max(tool_cm), 1)}
            if tool_cm else None,
            "last_z_command_median": round(float(np.median(z_cmd)), 3) if z_cmd else None,
        },  # fmt: skip
        "near_wall_close_angle_deg": {
            "target_to_wall_below_cm": edges[-2],
            "by_outcome_median": {c: round(float(np.median([g for g, o in angles if o == c])))
                                  for c in OUTCOMES if any(o == c for _, o in angles)},
            "episodes": angles,
        },  # fmt: skip
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
