"""Collection throughput: bare env loop vs collector, 1 vs 2 workers, reader frames/s.

    python bench/collect.py [--preset cpu] [--episodes 6]

Prints one JSON object. Ratios are measured in the same run (absolute times drift on a
shared machine):
- ``collector_overhead``: 1 − (collector steps/s, inline, 1 worker) / (bare env loop steps/s)
- ``scaling_2_workers``: (steps/s with 2 worker processes) / (steps/s with 1 worker process)
- ``reader_frames_per_s``: random batches of 64 frames (rgb + mask) via ``ds.frame``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from graspsrl.collect import ClutterGraspEnv, ScriptedPolicy
from graspsrl.collect.collector import collect, collect_config, episode_seed
from graspsrl.datasets import open_dataset


def bare_loop(cfg, episodes: int) -> float:
    """Steps/s of env + scripted policy alone (same seeds as the collector, no writing)."""
    env = ClutterGraspEnv(config=cfg.world)
    steps, t0 = 0, time.perf_counter()
    for e in range(episodes):
        seed = episode_seed(cfg.seed, 0, e)
        obs, info = env.reset(seed=seed)
        policy = ScriptedPolicy(seed=seed)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(policy.act(obs, info))
            steps += 1
            done = term or trunc
    env.close()
    return steps / (time.perf_counter() - t0)


def collector_rate(cfg, out: Path) -> float:
    res = collect(cfg, out)
    return res.steps / res.seconds


def reader_rate(path: Path, batches: int = 5) -> float:
    ds = open_dataset(path)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    n = 0
    for _ in range(batches):
        for i in rng.integers(0, ds.num_frames, 64):
            f = ds.frame(int(i))
            n += int(f["rgb"].shape[0] > 0)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--episodes", type=int, default=6, help="episodes per worker")
    args = ap.parse_args()
    base = collect_config(args.preset)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        bare = bare_loop(base, args.episodes)
        inline = collector_rate(
            dataclasses.replace(base, episodes=args.episodes, workers=1, backend="inline"),
            root / "inline",
        )
        one = collector_rate(
            dataclasses.replace(base, episodes=args.episodes, workers=1), root / "one"
        )
        two = collector_rate(
            dataclasses.replace(base, episodes=2 * args.episodes, workers=2), root / "two"
        )
        reader = reader_rate(root / "two")
        from graspsrl.datasets.inspection import summary

        info = summary(str(root / "two"))
    print(
        json.dumps(
            {
                "preset": args.preset,
                "episodes_per_worker": args.episodes,
                "bare_env_steps_per_s": round(bare, 2),
                "collector_inline_steps_per_s": round(inline, 2),
                "collector_overhead": round(1 - inline / bare, 4),
                "workers_1_steps_per_s": round(one, 2),
                "workers_2_steps_per_s": round(two, 2),
                "scaling_2_workers": round(two / one, 3),
                "reader_frames_per_s": round(reader, 1),
                "bytes_per_frame": round(info["bytes_per_frame"], 1),
                "bytes_per_frame_raw": info["bytes_per_frame_raw"],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
