"""How precisely can the truth actor's network aim by behaviour cloning alone?

`python scripts/bc_aim_probe.py DATASET [--steps N] [--lr LR] [--normalize] [--no-batch-norm]`

Trains the truth baseline's actor network (:class:`graspsrl.rl.agent.networks.Actor`, the `cpu`
preset's 256-256 with BatchNorm) on the (12,) truth state of
:func:`graspsrl.rl.agent.encoders.truth_state` (as the prefill computes it) plus the gripper
state, by plain regression on the stored scripted actions, ``‖π(s) − a‖²`` with Adam, no
critic at all. The last tenth of the
episodes is held out. Every ``steps / 6`` updates it prints one JSON line with the
training loss and the **aim error** on the held-out episodes' first steps: the horizontal
distance [cm] between where the actor's action ``(x, y)`` puts the tool point
(:meth:`Workspace.to_world`) and the target's position, which is where the noise-free
script aims (it aims at the target's position at reset). ``--normalize`` standardises every
input dimension by the training episodes' mean and standard deviation.

A floor for the RL runs' placement: if cloning alone cannot aim closer than this, the
critic is not what keeps the actor off the target.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from graspsrl.collect.world import WORKSPACE
from graspsrl.datasets.reader import open_dataset
from graspsrl.rl.agent.encoders import encode_frames
from graspsrl.rl.agent.networks import Actor

NAMES = ["state", "action", "truth/gripper_pose", "truth/target_pose", "truth/held_id"]


def load(url: str) -> tuple[np.ndarray, ...]:
    """Each transition's truth state (N, 12), gripper state (N, 2), action (N, 6), episode (N,)."""
    ds = open_dataset(url)
    s, st, a, ep = [], [], [], []
    for k in range(len(ds.episodes)):
        arr = ds.episode_arrays(k, NAMES)
        n = len(arr["action"])
        s.append(encode_frames(None, arr, "L3")[:n])  # the truth state, as the prefill computes it
        st.append(arr["state"][:n])
        a.append(arr["action"])
        ep.append(np.full(n, k))
    return tuple(np.concatenate(x) for x in (s, st, a, ep))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--lr", type=float, default=1e-4, help="Adam's (the cpu preset's actor: 1e-4)")
    ap.add_argument("--batch-size", type=int, default=256)
    ap.add_argument("--normalize", action="store_true")
    ap.add_argument("--no-batch-norm", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    s, st, a, ep = load(args.dataset)
    n_eps = int(ep.max()) + 1
    test = ep >= int(0.9 * n_eps)
    first = np.r_[True, ep[1:] != ep[:-1]]
    train = np.flatnonzero(~test)
    probe = np.flatnonzero(test & first)
    target_xy = (s[:, :3] + s[:, 5:8])[:, :2]  # relative target + tool point = target (m)
    if args.normalize:
        s = (s - s[train].mean(0)) / (s[train].std(0) + 1e-6)
        st = (st - st[train].mean(0)) / (st[train].std(0) + 1e-6)
    S, ST, A = (torch.from_numpy(x.astype(np.float32)) for x in (s, st, a))

    actor = Actor((256, 256), latent_dim=s.shape[1], batch_norm=not args.no_batch_norm)
    opt = torch.optim.Adam(actor.parameters(), lr=args.lr)

    def aim_error_cm() -> float:
        actor.eval()
        with torch.no_grad():
            act = actor(S[probe], ST[probe]).numpy()
        actor.train()
        aim = np.stack([WORKSPACE.to_world(x)[0][:2] for x in act])
        return float(np.median(np.linalg.norm(aim - target_xy[probe], axis=1)) * 100)

    t0 = time.perf_counter()
    every = max(1, args.steps // 6)
    for i in range(args.steps + 1):
        b = rng.choice(train, args.batch_size)
        loss = (actor(S[b], ST[b]) - A[b]).pow(2).sum(1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i % every == 0:
            row = {
                "update": i,
                "loss": round(float(loss.detach()), 4),
                "aim_error_cm": round(aim_error_cm(), 2),
                "held_out_first_steps": int(len(probe)),
                "normalize": args.normalize,
                "batch_norm": not args.no_batch_norm,
                "lr": args.lr,
                "seconds": round(time.perf_counter() - t0, 1),
            }
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
