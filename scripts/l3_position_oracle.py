"""How well can the target's position be read from L3's position images at all?

    python scripts/l3_position_oracle.py DATA [--runs SRL_RUN ...]

An upper reference for the SRL probes of ``graspsrl srl eval RUN DATA``. Instead of a
latent, it reads the L3 tensors' two position images exactly: for the robot box (channel
0) and the world box (channel 6, the focused region around the target) the centroid, the
extents and a present flag, 14 numbers per frame in output pixels / 128. These are fitted
to the ground-truth target and gripper positions with the same ridge probe and the same
split as ``srl eval`` on a foreign dataset (episode halves, seed 0): linearly, and with
every pairwise product added (quadratic). An encoder whose probe reaches the linear
oracle has read the boxes as well as a linear map of the boxes can; what is left is
not in those images (the target's height, occlusion by the gripper, the box's margin and
perspective).

``--runs`` adds those SRL runs' probes on the same frames, in xyz and in xy (the table
plane: what placing the gripper needs). ``--fit-data TRAIN`` also fits each run's probe on
1,000 … 4,000 frames of another dataset (evenly spaced, say the run's own training data)
and scores it on the same test frames: how much of a probe's error is its small fit set.
Prints one JSON object; positions in cm.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from graspsrl.srl.data import episode_indices, load_all, open_source, split_episodes
from graspsrl.srl.evaluate import probe_error_cm, probe_r2, ridge_fit, ridge_predict
from graspsrl.srl.train import level_dataset

ROBOT_POSITION, WORLD_POSITION = 0, 6  # first channel of each position image in L3


def box_features(x: np.ndarray) -> np.ndarray:
    """``(B, 12, 128, 128)`` L3 in [-1, 1] -> ``(B, 14)``: per position image the box's
    centroid (x, y), extents (x0, x1, y0, y1) in pixels / 128, and 1 if it is drawn."""
    out = np.zeros((x.shape[0], 14))
    for k in range(x.shape[0]):
        for j, ch in enumerate((ROBOT_POSITION, WORLD_POSITION)):
            ys, xs = np.nonzero(x[k, ch] < 0)  # the box is black, the rest white
            if xs.size:
                v = [xs.mean(), ys.mean(), xs.min(), xs.max(), ys.min(), ys.max(), 128.0]
                out[k, 7 * j : 7 * j + 7] = np.array(v) / 128.0
    return out


def quadratic(f: np.ndarray) -> np.ndarray:
    """``(N, F)`` -> ``(N, F + F(F+1)/2)``: the features and all their pairwise products."""
    i, j = np.triu_indices(f.shape[1])
    return np.concatenate((f, f[:, i] * f[:, j]), axis=1)


def xy_error_cm(zf: np.ndarray, yf: np.ndarray, zt: np.ndarray, yt: np.ndarray) -> float:
    """RMS error [cm] of a ridge probe of the (x, y) table-plane position alone."""
    y_hat = ridge_predict(ridge_fit(zf, yf[:, :2]), zt)
    return float(np.sqrt(((yt[:, :2] - y_hat) ** 2).sum(1).mean()) * 100.0)


def scores(zf: np.ndarray, yf: np.ndarray, zt: np.ndarray, yt: np.ndarray) -> dict[str, float]:
    return {
        "r2": probe_r2(zf, yf, zt, yt),
        "err_cm": probe_error_cm(zf, yf, zt, yt),
        "xy_err_cm": xy_error_cm(zf, yf, zt, yt),
    }


def arrays(frames: object, idx: list[int]) -> dict[str, np.ndarray]:
    """Frames ``idx`` of a level dataset: ``x (N, C, 128, 128)`` in [-1, 1], ``target`` and
    ``gripper`` positions ``(N, 3)`` in m."""
    xs, target, gripper = [], [], []
    for b in load_all(frames, idx, 64):  # type: ignore[arg-type]
        xs.append(b.x.numpy())
        target.append(b.target_pos.double().numpy())
        gripper.append(b.gripper_pos.double().numpy())
    return {"x": np.concatenate(xs), "target": np.concatenate(target),
            "gripper": np.concatenate(gripper)}  # fmt: skip


def read(ds: object, episodes: list[int], level: str = "L3") -> dict[str, np.ndarray]:
    """Every frame of ``episodes``."""
    frames = level_dataset(ds, level, "frames", episodes)  # type: ignore[arg-type]
    return arrays(frames, list(range(len(frames))))  # type: ignore[arg-type]


def encode_all(model: object, x: np.ndarray) -> np.ndarray:
    """``(N, C, 128, 128)`` in [-1, 1] -> the latent means ``(N, 256)``, 64 at a time."""
    import torch

    with torch.no_grad():
        parts = [model.encode(torch.from_numpy(x[i : i + 64])) for i in range(0, len(x), 64)]  # type: ignore[attr-defined]
    return np.concatenate([p.double().numpy() for p in parts])


FIT_SIZES = (1000, 2000, 4000)


def read_evenly(ds: object, level: str, n: int) -> dict[str, np.ndarray]:
    """Up to ``n`` frames of all of ``ds``'s episodes, evenly spaced."""
    from graspsrl.srl.data import evenly_spaced

    frames = level_dataset(ds, level, "frames", episode_indices(ds))  # type: ignore[arg-type]
    return arrays(frames, evenly_spaced(len(frames), n))  # type: ignore[arg-type]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", help="a dataset with L3 materialized (e.g. the test-object one)")
    ap.add_argument("--runs", nargs="*", default=[], help="SRL runs to probe on the same frames")
    ap.add_argument("--fit-data", help="a dataset whose frames also fit the runs' probes")
    args = ap.parse_args()
    ds = open_source(args.data)
    fit_eps, test_eps = split_episodes(episode_indices(ds), 0.5, 0)  # srl eval's split
    fit, test = read(ds, fit_eps), read(ds, test_eps)
    ff, ft = box_features(fit["x"]), box_features(test["x"])
    yt = test["target"]
    out: dict[str, object] = {
        "data": args.data,
        "fit_frames": len(ff),
        "test_frames": len(ft),
        "target_spread_cm": float(np.sqrt(((yt - yt.mean(0)) ** 2).sum(1).mean()) * 100),
        "target_z_std_cm": float(yt[:, 2].std() * 100),
        "oracle_linear_target": scores(ff, fit["target"], ft, yt),
        "oracle_quadratic_target": scores(quadratic(ff), fit["target"], quadratic(ft), yt),
        "oracle_quadratic_gripper": scores(
            quadratic(ff), fit["gripper"], quadratic(ft), test["gripper"]
        ),
    }
    if args.runs:
        import torch

        from graspsrl.srl.checkpoint import load_model

        torch.set_num_threads(1)
        for run in args.runs:
            model, info, step = load_model(run)
            level = info.config.level
            f, t = (
                (fit, test)
                if level == "L3"
                else (read(ds, fit_eps, level), read(ds, test_eps, level))
            )
            zf, zt = encode_all(model, f["x"]), encode_all(model, t["x"])
            out[run] = {"level": level, "step": step, **scores(zf, f["target"], zt, t["target"])}
            if args.fit_data:
                big = read_evenly(open_source(args.fit_data), level, max(FIT_SIZES))
                zb = encode_all(model, big["x"])
                for n in FIT_SIZES:
                    pick = np.linspace(0, len(zb) - 1, min(n, len(zb))).round().astype(int)
                    out[run][f"fit_{len(pick)}_frames"] = scores(
                        zb[pick], big["target"][pick], zt, t["target"]
                    )
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
