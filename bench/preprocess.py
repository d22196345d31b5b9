"""Preprocess throughput per level, 1 and 2 workers, against the floor.

    python bench/preprocess.py [--preset cpu] [--episodes 8] [--write-costs]

The *floor* is what preprocessing cannot avoid: reading each episode's raw rgb + mask and
writing a level array of the same size, with no transform. ``ratio_to_floor`` =
(frames/s of preprocess) / (frames/s of the floor), same worker count, same run.
``--write-costs``: the one-worker rate (mean over the levels) becomes the dry run's
``preprocess_frames_per_s`` of the preset in ``experiments/costs.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from graspsrl.collect.collector import collect, collect_config
from graspsrl.datasets import LEVEL_CHANNELS, open_dataset, schema
from graspsrl.datasets.preprocess import PreprocessConfig, preprocess
from graspsrl.experiment.costs import WRITE_COSTS_HELP, bench_command, record_cost


def floor_rate(path: Path, level: str) -> float:
    """Frames/s of read raw + write an all-zero level, one process."""
    import zarr
    from zarr.codecs import BloscCodec

    ds = open_dataset(path)
    root = zarr.open_group(zarr.storage.LocalStore(str(path)), mode="r+")
    c, slot = LEVEL_CHANNELS[level], ds.slot_frames
    arrays = {}
    for shard in ds.shards:
        g = root[f"shards/{shard}"]
        rows = schema.array(g, "rgb").shape[0]
        arrays[shard] = g.create_array(
            f"floor_{level}",
            shape=(rows, c, 128, 128),
            dtype="uint8",
            chunks=(1, c, 128, 128),
            shards=(slot, c, 128, 128),
            compressors=BloscCodec(cname="zstd", clevel=3, shuffle="noshuffle"),
            overwrite=True,
        )
    t0 = time.perf_counter()
    frames = 0
    for ep in ds.episodes:
        raw = ds.episode_arrays(ep.index, ("rgb", "mask", "target"))
        buf = np.zeros((slot, c, 128, 128), np.uint8)
        buf[: ep.length + 1] = raw["rgb"][: ep.length + 1, :128, :128, :1].transpose(0, 3, 1, 2)
        arrays[ep.shard][ep.slot * slot : (ep.slot + 1) * slot] = buf
        frames += ep.length + 1
    return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--write-costs", action="store_true", help=WRITE_COSTS_HELP)
    args = ap.parse_args()
    out: dict = {"preset": args.preset, "episodes": args.episodes, "levels": {}}
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "src"
        cfg = dataclasses.replace(collect_config(args.preset), episodes=args.episodes, workers=2)
        collect(cfg, src)
        for level in ("L0", "L1", "L2", "L3"):
            row = {}
            for workers in (1, 2):
                work = Path(tmp) / f"w{level}{workers}"
                shutil.copytree(src, work)
                res = preprocess(PreprocessConfig(levels=(level,), workers=workers), work)
                row[f"workers_{workers}_frames_per_s"] = round(res.frames / res.seconds, 1)
                shutil.rmtree(work)
            work = Path(tmp) / "floor"
            shutil.copytree(src, work)
            fl = floor_rate(work, level)
            shutil.rmtree(work)
            row["floor_1_worker_frames_per_s"] = round(fl, 1)
            row["ratio_to_floor_1_worker"] = round(row["workers_1_frames_per_s"] / fl, 3)
            row["scaling_2_workers"] = round(
                row["workers_2_frames_per_s"] / row["workers_1_frames_per_s"], 3
            )
            out["levels"][level] = row
    if args.write_costs:
        rates = [row["workers_1_frames_per_s"] for row in out["levels"].values()]
        world = collect_config(args.preset).world.world_version
        record_cost("preprocess_frames_per_s", args.preset, sum(rates) / len(rates),
                    unit="frames/s", command=bench_command(), world=world,
                    note="one worker, the mean over L0-L3")  # fmt: skip
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
