"""Where does a policy fail: near the bin's walls or in the open?

    graspsrl rl eval RUN --episodes 40 --seed 7 --json > EVAL.json      # records RUN/episodes
    python scripts/wall_failures.py RUN/episodes EVAL.json [--bands 4,8]

Reads an ``rl eval`` recording (its episodes in the order played) and the evaluation JSON of
the same run (its ``per_episode.outcome`` classes: success, empty, other, lost, collision) and
bands the episodes by how far the target's base lay from the nearest inner wall of the bin
at the episode's start (cm; the bin is :data:`graspsrl.collect.world.BIN_INNER` wide, centred
at :data:`~graspsrl.collect.world.BIN_CENTER`). Prints one JSON object: for each band
``[lo, hi)`` the episodes, their outcome classes and success rate; and for the collisions, the
tool's distance to the nearest wall at the episode's end (cm, median and range) and the last
action's height command (``z``, -1 is the workspace's floor).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from graspsrl.collect.rollout import OUTCOMES
from graspsrl.collect.world import BIN_CENTER, BIN_INNER
from graspsrl.datasets import open_dataset


def wall_distance(x: float, y: float) -> float:
    """Distance [m] from ``(x, y)`` to the nearest inner wall of the bin (negative: outside)."""
    half = BIN_INNER / 2
    return float(half - max(abs(x - BIN_CENTER[0]), abs(y - BIN_CENTER[1])))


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
    tool_cm, z_cmd = [], []
    for i, outcome in enumerate(outcomes):
        a = ds.episode_arrays(i)
        d = 100 * wall_distance(*a["truth/target_pose"][0][:2])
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
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
