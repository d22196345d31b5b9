"""Collection throughput: bare env loop vs collector, 1 vs 2 workers, reader frames/s.

    python bench/collect.py [--preset cpu] [--episodes 6]
    python bench/collect.py --compare backends --preset tiny --episodes 80   # process vs ray
    python bench/collect.py --compare stores --preset tiny --episodes 40     # disk vs S3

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
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.s3_server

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


def timed_collect(base, out: str, *, episodes: int, workers: int, backend: str) -> dict:
    """One collection of the same ``episodes`` (same seed: the same episodes every time)."""
    cfg = dataclasses.replace(base, episodes=episodes, workers=workers, backend=backend)
    res = collect(cfg, out)
    return {
        "backend": backend,
        "episodes": res.episodes,
        "steps": res.steps,
        "seconds": round(res.seconds, 2),
        "episodes_per_s": round(res.episodes / res.seconds, 3),
        "steps_per_s": round(res.steps / res.seconds, 2),
    }


def compare_backends(args) -> dict:
    """process / ray / process on the same episodes (A-B-A bounds the machine's drift);
    Ray's start-up is timed on its own, before the first Ray collection."""
    from graspsrl.core.ray_backend import connect

    base = collect_config(args.preset)
    kw = {"episodes": args.episodes, "workers": args.workers}
    with tempfile.TemporaryDirectory() as tmp:
        first = timed_collect(base, f"{tmp}/p1", backend="process", **kw)
        t0 = time.perf_counter()
        ray = connect(None, num_cpus=args.workers)
        startup = time.perf_counter() - t0
        on_ray = timed_collect(base, f"{tmp}/r", backend="ray", **kw)
        ray.shutdown()
        second = timed_collect(base, f"{tmp}/p2", backend="process", **kw)
    process_rate = (first["episodes_per_s"] + second["episodes_per_s"]) / 2
    return {
        "preset": args.preset,
        "workers": args.workers,
        "process_1": first,
        "ray": on_ray,
        "process_2": second,
        "ray_startup_s": round(startup, 2),
        "ray_over_process": round(on_ray["episodes_per_s"] / process_rate, 3),
    }


def compare_stores(args) -> dict:
    """The same episodes collected to a local directory and to a real S3 server (moto's
    server mode on 127.0.0.1, through s3fs and Zarr's fsspec store), process backend."""
    from tests.s3_server import s3_server

    base = collect_config(args.preset)
    kw = {"episodes": args.episodes, "workers": args.workers, "backend": "process"}
    with s3_server("bench", "bench", "bench"), tempfile.TemporaryDirectory() as tmp:
        local_1 = timed_collect(base, f"{tmp}/l1", **kw)
        on_s3 = timed_collect(base, "s3://bench/ds", **kw)
        local_2 = timed_collect(base, f"{tmp}/l2", **kw)
        info = __import__("graspsrl.datasets.inspection", fromlist=["summary"]).summary(
            "s3://bench/ds"
        )
    local_rate = (local_1["episodes_per_s"] + local_2["episodes_per_s"]) / 2
    return {
        "preset": args.preset,
        "local_1": local_1,
        "s3_loopback": on_s3,
        "local_2": local_2,
        "s3_over_local": round(on_s3["episodes_per_s"] / local_rate, 3),
        "s3_inspect_episodes": info["episodes"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--episodes", type=int, default=6, help="episodes per worker")
    ap.add_argument("--workers", type=int, default=2, help="with --compare: workers")
    ap.add_argument(
        "--compare",
        choices=("backends", "stores"),
        help="backends: process against ray on the same --episodes (total); stores: local "
        "disk against a loopback S3 server",
    )
    args = ap.parse_args()
    if args.compare:
        fn = compare_backends if args.compare == "backends" else compare_stores
        print(json.dumps(fn(args), indent=2))
        return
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
