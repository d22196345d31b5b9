"""How much does the wrist yaw at the close decide a grasp? `yaw_effect.py DATASET`.

Reads the stored episodes of a dataset (truth vectors only, no images) and, for each
episode's first closing step (the first ``action[4] <= 0`` while the gripper is open), the
target's yaw relative to the wrist, as the truth state holds it (``cos 2Δ``: +1 with the
pads closing along the target's base yaw, -1 across it). Prints one JSON object: target
success (Wilson 95 %) in four equal-width bins of ``cos 2Δ``, and the rate across
(``cos 2Δ < 0``) against along. The script draws its yaw uniformly, independent of the
state, so these bins are a randomized comparison: their difference is the most a policy
that only chooses the yaw (from the truth state) can gain over the script in this world.

A second randomized comparison: the script's first lift after the close goes to a random
height (the lowest of two uniform draws), so success by quartile of that height says
whether a slower start of the lift keeps more targets.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from graspsrl.core.stats import wilson_interval
from graspsrl.datasets.reader import open_dataset
from graspsrl.rl.agent.encoders import truth_state


def close_alignment(ds_url: str) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """``(cos 2Δ at each episode's first close (E,), success (E,) bool, episodes that ended
    before any close, first lift height (E,) in action units, NaN where the episode ended at
    the close)``; episodes that ended before a close are left out of the arrays (the script
    never ends an episode before its close, so they ended in a collision with the bin)."""
    ds = open_dataset(ds_url)
    names = ["state", "action", "truth/gripper_pose", "truth/target_pose"]
    c2, ok, early, lift = [], [], 0, []
    for k, ep in enumerate(ds.episodes):
        a = ds.episode_arrays(k, names)
        closing = np.flatnonzero((a["action"][:-1, 4] <= 0) & (a["state"][:-1, 0] > 0.5))
        if len(closing) == 0:
            early += 1
            continue
        t = int(closing[0])
        s = truth_state(a["truth/gripper_pose"][t], a["truth/target_pose"][t], 1.0)
        c2.append(float(s[4]))
        ok.append(bool(ep.success))
        lift.append(float(a["action"][t + 1, 2]) if t + 1 < ep.length else math.nan)
    return np.asarray(c2), np.asarray(ok), early, np.asarray(lift)


def rate(ok: np.ndarray) -> dict[str, object]:
    """Success rate of a group with its Wilson 95 % interval."""
    n, w = len(ok), int(ok.sum())
    lo, hi = wilson_interval(w, n) if n else (0.0, 0.0)
    return {"n": n, "success": round(w / n, 4) if n else None, "ci95": [round(lo, 3), round(hi, 3)]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    args = ap.parse_args()
    c2, ok, early, lift = close_alignment(args.dataset)
    has_lift = ~np.isnan(lift)
    q = np.quantile(lift[has_lift], [0.0, 0.25, 0.5, 0.75, 1.0])
    lift_bin = np.clip(np.digitize(lift, q[1:-1]), 0, 3)
    edges = np.linspace(-1.0, 1.0, 5)
    which = np.clip(np.digitize(c2, edges[1:-1]), 0, 3)
    out = {
        "dataset": args.dataset,
        "episodes_with_a_close": len(ok),
        "ended_before_a_close": early,
        "all": rate(ok),
        "bins_cos2delta": {
            f"[{edges[b]:+.1f}, {edges[b + 1]:+.1f})": rate(ok[which == b]) for b in range(4)
        },
        "across (cos 2Δ < 0)": rate(ok[c2 < 0]),
        "along (cos 2Δ ≥ 0)": rate(ok[c2 >= 0]),
        "by_first_lift_height": {
            f"[{q[b]:+.2f}, {q[b + 1]:+.2f}]": rate(ok[has_lift & (lift_bin == b)])
            for b in range(4)
        },
    }
    print(json.dumps(out, ensure_ascii=False))


if __name__ == "__main__":
    main()
