"""How a policy grasps, from its recorded episodes: ``graspsrl rl behaviour DATASET...``.

Reads any graspsrl dataset: a collected one, or the recording ``rl eval`` leaves in
``RUN/episodes`` (the actor) and ``RUN/episodes-<policy>`` (a script), truth vectors only.
For each episode's first close (the first ``action[4] <= 0.5`` with the gripper open) it
takes the frame right after the close; :func:`behaviour` gives, per dataset (the command
prints one JSON line each):

- ``closes``: the share of episodes that reach a close (the rest ended earlier: a collision
  with the bin, or the policy's own termination);
- ``close_height_cm``: median tool-point height above the bin floor at the close (table
  level is 3.5 cm);
- ``xy_to_target_cm``: median and 90th percentile of the horizontal distance between the
  tool point at the close and the target's position one frame earlier;
- ``held_after_close``: the share of closes after which the pads hold a body;
- ``success`` and ``success_given_held`` (the recording's rule: any-object for an L0 run).

A recording of the paper's protocol (``rl eval --bin-trials K``: K trials in each persisting
bin) adds:

- ``success_by_trial``: success of trial ``t`` (0 .. K-1) over the bins; trial 0 meets the
  fresh seeded bin, the later ones the pile the earlier trials left;
- ``close_xy_step_cm``: median and 90th percentile of the horizontal distance between the
  tool point at the close of one trial and at the close of the next trial in the same bin
  (small: the policy grasps where it grasped before).
"""

from __future__ import annotations

import numpy as np

from graspsrl.collect.world import FLOOR_Z
from graspsrl.datasets import open_dataset
from graspsrl.errors import DatasetError

NAMES = ["state", "action", "truth/gripper_pose", "truth/target_pose", "truth/held_id"]


def behaviour(url: str) -> dict[str, object]:
    """The figures of the module doc for one dataset."""
    ds = open_dataset(url)
    missing = [n for n in NAMES if n not in ds.frame_arrays]
    if missing:
        raise DatasetError(f"{url} has no {missing[0]} (format 1.1 or later is needed)")
    if not ds.episodes:
        raise DatasetError(f"{url} holds no committed episode")
    closes, height, dxy, held, ok = 0, [], [], [], []
    at_close: list[np.ndarray | None] = []  # per episode: tool-point xy at its close
    for k, ep in enumerate(ds.episodes):
        a = ds.episode_arrays(k, NAMES)
        c = np.flatnonzero((a["action"][:-1, 4] <= 0.5) & (a["state"][:-1, 0] > 0.5))
        at_close.append(None)
        if len(c):
            t = int(c[0])
            closes += 1
            grip = a["truth/gripper_pose"][t + 1]
            at_close[-1] = grip[:2].astype(np.float64)
            height.append((grip[2] - FLOOR_Z) * 100)
            dxy.append(float(np.linalg.norm(grip[:2] - a["truth/target_pose"][t, :2])) * 100)
            held.append(bool(a["truth/held_id"][t + 1] >= 0))
            ok.append(bool(ep.success))
    n = len(ds.episodes)
    wins = sum(1 for ep in ds.episodes if ep.success)
    held_ok = [s for s, h in zip(ok, held, strict=True) if h]
    out = {
        "dataset": url,
        "episodes": n,
        "closes": round(closes / n, 3),
        "close_height_cm": round(float(np.median(height)), 2) if height else None,
        "xy_to_target_cm": [
            round(float(np.median(dxy)), 2),
            round(float(np.percentile(dxy, 90)), 2),
        ]
        if dxy
        else None,
        "held_after_close": round(float(np.mean(held)), 3) if held else None,
        "success": round(wins / n, 3),
        "success_given_held": round(float(np.mean(held_ok)), 3) if held_ok else None,
    }
    k_trials = int(ds.config.get("bin_trials", 1))
    if k_trials > 1 and n % k_trials == 0:
        wins_t = np.array([float(ep.success) for ep in ds.episodes]).reshape(-1, k_trials)
        steps = [
            float(np.linalg.norm(p1 - p0)) * 100
            for i, (p0, p1) in enumerate(zip(at_close[:-1], at_close[1:], strict=True))
            if (i + 1) % k_trials and p0 is not None and p1 is not None
        ]
        out["bin_trials"] = k_trials
        out["success_by_trial"] = wins_t.mean(axis=0).round(3).tolist()
        out["close_xy_step_cm"] = (
            [round(float(np.median(steps)), 2), round(float(np.percentile(steps, 90)), 2)]
            if steps
            else None
        )
    return out
