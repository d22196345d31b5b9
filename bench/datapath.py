"""The data path's throughput, all in one run on one dataset; prints one JSON object.

    nice -n 10 python bench/datapath.py [DATA] [--episodes 160] [--buffer 256] [--batch 64]
                                        [--epochs 1] [--srl-steps N]

Without DATA a dataset is made (``graspsrl collect --preset tiny`` + ``graspsrl preprocess
--levels L3``) in ``--workdir`` and reused by later runs with the same ``--episodes``; its
build time is reported apart (``dataset_build_s``, null when reused). The dataset must hold
at least 4x ``--buffer`` frames (tiny episodes have ~7 frames).

Each pass, ``cold`` (the dataset's files dropped from the page cache with
``posix_fadvise(DONTNEED)`` before every measurement) and then ``warm``, measures:

- ``floor``: TensorStore reading every committed episode's L3 rows as contiguous slabs;
- ``stream_w{0,1,2}``: the project's loader (``torch_stream`` = buffered shuffle +
  ``torchdata.loader``), random batches of ``--batch``, at 0 / 1 / 2 DataLoader workers;
- ``exact_w{0,2}``: exact random access (``torch_dataset`` + ``loader``, random batches).

Each measurement drains one loader for ``--epochs`` epochs (``set_epoch`` between them), as
a training run does: its workers are persistent, so their start is paid once. ``_fps`` is
frames/s over all epochs (the spawned workers' start included); ``_after_first_fps`` counts
from the first batch on (``_first_s`` is the time to it), which leaves out the workers'
start but also the first read unit or batch; ``_steady_fps`` (``--epochs`` >= 2) counts from
the second epoch on, what a training run of many epochs sees. Each has its
``_ratio`` to the same pass's floor. ``_cpu_share`` is the CPU seconds this process and its
workers got per wall second (2 = both cores throughout): on a shared machine a low share
says the rate measured the scheduler more than the code (a loader worker's CPU counts
only once the worker is reaped, so with workers the share is a lower bound).

Then preprocessing L3 on a copy of the dataset without its levels, against its floor: the
same slab reads (rgb, mask, target) and whole-slot L3 writes through the same engines and
worker count, without the transform; both timed with their workers' start, both cold.
``--preprocess-data DIR`` measures it on another dataset (a cpu-preset one has the paper's
360 px frames; on a ~1,000-frame tiny dataset the workers' ~2 s start is most of the time).
``--srl-steps N`` adds ``srl train`` samples/s (fm_ae, tiny networks, one thread) reading the
store in-process, with 2 loader workers, and from RAM, with the share of time spent waiting
on the loader; ``--srl-before DIR`` (e.g. ``git worktree add /tmp/before d3eb5d3``, the
commit before the fast path) runs the same three with that code, for a before/after.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np


def log(msg: str) -> None:
    print(f"[datapath {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def make_dataset(workdir: Path, episodes: int, workers: int) -> tuple[Path, float | None]:
    """A tiny-preset dataset with L3 of ``episodes`` episodes (reused when complete)."""
    from graspsrl.datasets import open_dataset

    path = workdir / f"tiny-e{episodes}-s0"
    if (path / "zarr.json").is_file():
        try:
            ds = open_dataset(path)
            if len(ds.episodes) >= episodes and "L3" in ds.levels:
                return path, None
        except Exception as exc:  # noqa: BLE001 - half made: make it anew
            log(f"rebuilding {path} ({type(exc).__name__})")
        shutil.rmtree(path)
    workdir.mkdir(parents=True, exist_ok=True)
    exe = [sys.executable, "-m", "graspsrl"]
    t0 = time.perf_counter()
    log(f"collecting {episodes} tiny episodes into {path}")
    collect = ["collect", str(path), "--preset", "tiny", "--episodes", str(episodes)]
    subprocess.run([*exe, *collect, "--workers", str(workers), "--seed", "0"], check=True)
    log("preprocessing L3")
    pre = ["preprocess", str(path), "--levels", "L3", "--workers", str(workers)]
    subprocess.run([*exe, *pre], check=True)
    return path, time.perf_counter() - t0


def warm_up_imports() -> None:
    """Import what the measurements use, so that no rate pays for a first import (torch,
    tensorstore and zarr take tens of seconds on a loaded machine)."""
    import tensorstore  # noqa: F401
    import zarr  # noqa: F401

    import graspsrl.datasets.preprocess  # noqa: F401
    import graspsrl.datasets.torchdata  # noqa: F401

    if importlib.util.find_spec("zarrs") is not None:
        import zarrs  # noqa: F401


def evict(path: Path) -> None:
    """Drop a dataset's files from the page cache (clean pages only; no root needed)."""
    for f in path.rglob("*"):
        if f.is_file():
            fd = os.open(f, os.O_RDONLY)
            try:
                os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
            finally:
                os.close(fd)


def floor(url: str) -> dict[str, float]:
    from graspsrl.datasets import open_dataset
    from graspsrl.datasets.fastread import SlabReader

    ds = open_dataset(url)
    r = SlabReader(ds, "tensorstore")
    t0 = time.perf_counter()
    n = sum(len(r.episode(ep, "levels/L3")) for ep in ds.episodes)
    return {"frames": n, "s": time.perf_counter() - t0}


def drain(batches: Any) -> dict[str, float]:
    """Iterate a loader: frames and seconds of the epoch, and of it after the first batch."""
    t0 = time.perf_counter()
    it = iter(batches)
    first = next(it)
    t1 = time.perf_counter()
    n1 = int(first["x"].shape[0])
    n = n1 + sum(int(b["x"].shape[0]) for b in it)
    t2 = time.perf_counter()
    return {"frames": n, "s": t2 - t0, "steady_frames": n - n1, "steady_s": t2 - t1}


def stream(url: str, workers: int, batch: int, buffer: int) -> Any:
    """One buffered-shuffle loader (workers persist across epochs): ``epoch(e)`` drains it."""
    from graspsrl.datasets import open_dataset
    from graspsrl.datasets.torchdata import loader

    s = open_dataset(url).torch_stream("L3", batch_size=batch, buffer=buffer, seed=0)
    dl = loader(s, workers=workers)

    def epoch(e: int) -> dict[str, float]:
        s.set_epoch(e)
        return drain(dl)

    return epoch


def exact(url: str, workers: int, batch: int) -> Any:
    """One exact random-access loader (its sampler reshuffles every epoch by itself)."""
    from graspsrl.datasets import open_dataset
    from graspsrl.datasets.torchdata import loader

    dl = loader(open_dataset(url).torch_dataset("L3"), batch_size=batch, workers=workers)
    return lambda e: drain(dl)


def cpu_seconds() -> float:
    """User + system CPU of this process and its reaped children (loader, pool workers)."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def measure(make: Any, epochs: int, cold: Path | None) -> dict[str, float]:
    """``make()`` -> ``epoch(e)``, run for ``epochs`` epochs on one loader (persistent
    workers start once), evicting ``cold`` before each. Frames/s over everything (``fps``,
    the workers' start included), the time to the first batch (``first_s``: the start-up),
    frames/s from then on (``after_first_fps``: what a training run sees once going), and
    the CPU seconds got per wall second (``cpu_share``: 2 = both cores all along)."""
    c0 = cpu_seconds()
    epoch = make()
    runs = []
    for e in range(epochs):
        if cold is not None:
            evict(cold)
        runs.append(epoch(e))
    del epoch  # the loader and its workers go
    cpu = cpu_seconds() - c0
    tot = {k: sum(r[k] for r in runs) for k in runs[0]}
    got = {"fps": tot["frames"] / tot["s"], "cpu_share": cpu / tot["s"]}
    if "steady_s" in runs[0]:
        first = runs[0]["s"] - runs[0]["steady_s"]
        head = runs[0]["frames"] - runs[0]["steady_frames"]
        got["first_s"] = first
        got["after_first_fps"] = (tot["frames"] - head) / (tot["s"] - first)
    if len(runs) > 1:  # from the second epoch on: a long training run's rate
        got["steady_fps"] = sum(r["frames"] for r in runs[1:]) / sum(r["s"] for r in runs[1:])
    return got


def passes(data: Path, args: argparse.Namespace) -> dict[str, dict[str, float]]:
    """Cold then warm: every measurement ``--repeats`` times, interleaved (floor, loaders,
    floor, loaders, ...), each reported as its median; a ratio is the median of each
    repeat's rate over the floor measured just before it (on a shared machine the rates
    drift by tens of percent between minutes; adjacent ones drift together)."""
    url = str(data)
    jobs: dict[str, Any] = {"floor": lambda: lambda e: floor(url)}
    for w in (0, 1, 2):
        jobs[f"stream_w{w}"] = lambda w=w: stream(url, w, args.batch, args.buffer)
    for w in (0, 2):
        jobs[f"exact_w{w}"] = lambda w=w: exact(url, w, args.batch)
    out: dict[str, dict[str, float]] = {}
    for phase in ("cold", "warm"):
        if phase == "warm":
            floor(url)  # the page cache holds the dataset
        seen: dict[str, list[float]] = {}
        for rep in range(args.repeats):
            for name, fn in jobs.items():
                log(f"{phase} {name} ({rep + 1}/{args.repeats})")
                got = measure(fn, args.epochs, data if phase == "cold" else None)
                if name == "floor":
                    base = got["fps"]
                for key, value in got.items():
                    seen.setdefault(f"{name}_{key}", []).append(value)
                    if name != "floor" and key.endswith("fps"):
                        ratio = f"{name}_{key.replace('fps', 'ratio')}"
                        seen.setdefault(ratio, []).append(value / base)
        row: dict[str, float] = {}
        for key, values in seen.items():
            digits = 3 if key.endswith("ratio") else 2 if key.endswith(("_s", "share")) else 1
            row[key] = round(float(np.median(values)), digits)
        out[phase] = row
    return out


def _floor_worker(path: str, blocks: list[tuple[str, int, int]]) -> int:
    """Preprocessing minus the transform, as preprocess does it: one read of rgb, mask and
    target per block (its episodes' committed frames) and one L3 write of its whole slots,
    through the same engines."""
    from graspsrl.datasets import open_dataset
    from graspsrl.datasets.disentangle import LEVEL_CHANNELS
    from graspsrl.datasets.fastread import SlabReader, committed_rows
    from graspsrl.datasets.preprocess import _open_level_writer, write_engine

    ds = open_dataset(path)
    r = SlabReader(ds)
    s, c = ds.slot_frames, LEVEL_CHANNELS["L3"]
    by_slot = {(e.shard, e.slot): e for e in ds.episodes}
    writers: dict[str, Any] = {}
    n = 0
    for shard, lo, hi in blocks:
        if shard not in writers:
            writers[shard] = _open_level_writer(path, shard, "L3", write_engine())
        rows = committed_rows(ds, [by_slot[(shard, k)] for k in range(lo, hi)])
        rgb, mask = r.rows(shard, "rgb", rows), r.rows(shard, "mask", rows)
        r.rows(shard, "target", rows)
        size = min(128, rgb.shape[1])
        out = np.zeros(((hi - lo) * s, c, 128, 128), np.uint8)  # raw pixels where L3's go
        at = rows - lo * s
        out[at, :3, :size, :size] = rgb[:, :size, :size].transpose(0, 3, 1, 2)
        out[at, 3, :size, :size] = mask[:, :size, :size].astype(np.uint8)
        writers[shard][lo * s : hi * s] = out
        n += len(rows)
    return n


def preprocess_rates(data: Path, workers: int, tmp: Path) -> dict[str, float]:
    """Preprocessing L3 on a copy without levels, and its read + write floor."""
    from graspsrl.datasets import open_dataset
    from graspsrl.datasets.preprocess import (
        BLOCK_EPISODES,
        PreprocessConfig,
        deal_blocks,
        preprocess,
    )

    copy = tmp / "pre"
    shutil.copytree(data, copy, ignore=shutil.ignore_patterns("levels"))
    evict(copy)  # read cold, as the dataset would be after collection on another day
    log(f"preprocess L3, {workers} workers")
    c0 = cpu_seconds()
    res = preprocess(PreprocessConfig(levels=("L3",), workers=workers), copy)
    pre_cpu = (cpu_seconds() - c0) / res.seconds
    ds = open_dataset(copy)
    blocks = []
    for shard in ds.shards:
        k = sum(1 for e in ds.episodes if e.shard == shard)
        blocks += [(shard, lo, min(lo + BLOCK_EPISODES, k)) for lo in range(0, k, BLOCK_EPISODES)]
    dealt = deal_blocks(blocks, min(workers, len(blocks)))
    evict(copy)
    log(f"preprocess floor, {len(dealt)} workers")
    c0, t0 = cpu_seconds(), time.perf_counter()
    with ProcessPoolExecutor(len(dealt), mp_context=get_context("spawn")) as pool:
        n = sum(pool.map(_floor_worker, [str(copy)] * len(dealt), dealt))
    io_s = time.perf_counter() - t0
    io, io_cpu = n / io_s, (cpu_seconds() - c0) / io_s
    pre = res.frames / res.seconds
    shutil.rmtree(copy, ignore_errors=True)
    return {
        "preprocess_fps": round(pre, 1),
        "preprocess_frames": res.frames,
        "preprocess_cpu_share": round(pre_cpu, 2),
        "preprocess_floor_fps": round(io, 1),
        "preprocess_floor_cpu_share": round(io_cpu, 2),
        "preprocess_ratio": round(pre / io, 3),
        "preprocess_workers": workers,
    }


SRL_MODES = {
    "stream": ["--stream", "--workers", "0"],
    "stream_w2": ["--stream", "--workers", "2"],
    "in_memory": ["--in-memory", "--workers", "0"],
}


def srl_rate(data: Path, steps: int, tmp: Path, before: str | None) -> dict[str, Any]:
    """``srl train`` samples/s (fm_ae, tiny networks, 1 thread) reading the store in the
    process, with 2 loader workers, and from RAM (the model's own rate: what no loader can
    beat); with ``before`` (a checkout of older code) the same runs of that code, so the
    loader's part is compared in one run. HEAD's rows add ``data_wait_share``, the share of
    wall time the loop waited on its loader."""
    out: dict[str, Any] = {"srl_model": "fm_ae", "srl_preset": "tiny", "srl_steps": steps}
    codes = {"after": str(Path(__file__).resolve().parents[1])}
    if before:
        codes = {"before": before, **codes}
    for code, src in codes.items():
        for mode, flags in SRL_MODES.items():
            run = tmp / f"srl_{code}_{mode}"
            log(f"srl train {code} {mode}, {steps} steps")
            cmd = [sys.executable, "-m", "graspsrl", "srl", "train", str(data), "--model", "fm_ae"]
            cmd += ["--level", "L3", "--preset", "tiny", "--steps", str(steps), "--out", str(run)]
            env = {**os.environ, "PYTHONPATH": src}
            cmd += [*flags, "--threads", "1"]
            subprocess.run(cmd, check=True, cwd=src, env=env, stdout=subprocess.DEVNULL)
            rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
            train = [r for r in rows if r.get("split") == "train"][1:]  # past the start-up
            key = f"srl_{code}_{mode}"
            out[f"{key}_samples_per_s"] = round(
                float(np.median([r["samples_per_s"] for r in train])), 1
            )
            if "data_wait_share" in train[0]:
                share = np.median([r["data_wait_share"] for r in train])
                out[f"{key}_data_wait_share"] = round(float(share), 3)
    for code in codes:
        ram = out[f"srl_{code}_in_memory_samples_per_s"]
        for mode in ("stream", "stream_w2"):
            out[f"srl_{code}_{mode}_ratio_to_ram"] = round(
                out[f"srl_{code}_{mode}_samples_per_s"] / ram, 3
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", help="a dataset with L3 (default: make one)")
    ap.add_argument("--episodes", type=int, default=160, help="episodes of a made dataset")
    ap.add_argument("--workdir", default=str(Path(tempfile.gettempdir()) / "graspsrl-datapath"))
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--buffer", type=int, default=256)
    ap.add_argument("--epochs", type=int, default=1, help="epochs per loader measurement")
    ap.add_argument("--workers", type=int, default=2, help="collect/preprocess workers")
    ap.add_argument("--repeats", type=int, default=1, help="interleaved repeats (medians)")
    ap.add_argument("--srl-steps", type=int, default=0, help="srl train steps per run (0: none)")
    ap.add_argument(
        "--srl-before",
        default=None,
        help="a checkout of older code (git worktree) whose srl train runs beside HEAD's",
    )
    ap.add_argument(
        "--preprocess-data",
        default=None,
        help="measure preprocessing on this dataset instead (e.g. a cpu-preset one: 360 px "
        "frames, the realistic transform cost; a small tiny-preset dataset mostly times the "
        "workers' start)",
    )
    args = ap.parse_args()
    from graspsrl.datasets import open_dataset

    t_start = time.perf_counter()
    load0 = os.getloadavg()[0]
    warm_up_imports()
    if args.data:
        data, built = Path(args.data), None
    else:
        data, built = make_dataset(Path(args.workdir), args.episodes, args.workers)
    ds = open_dataset(data)
    if "L3" not in ds.levels:
        sys.exit(f"{data} has no L3 (run graspsrl preprocess {data} --levels L3)")
    if ds.num_frames < 4 * args.buffer:
        sys.exit(f"{data} holds {ds.num_frames} frames, fewer than 4x the buffer ({args.buffer})")
    out: dict[str, Any] = {
        "data": str(data),
        "episodes": len(ds.episodes),
        "frames": ds.num_frames,
        "shards": len(ds.shards),
        "buffer": args.buffer,
        "batch": args.batch,
        "epochs": args.epochs,
        "repeats": args.repeats,
        "cpus": os.cpu_count(),
        "load_avg_start": round(load0, 2),
        "dataset_build_s": None if built is None else round(built, 1),
    }
    t_bench = time.perf_counter()
    out.update(passes(data, args))
    with tempfile.TemporaryDirectory(prefix="datapath_") as tmp:
        pre = Path(args.preprocess_data) if args.preprocess_data else data
        pds = open_dataset(pre)
        out["preprocess_data"] = str(pre)
        world = dict(pds.config.get("world") or {})
        out["preprocess_image"] = [world.get("height"), world.get("width")]  # [px]
        out.update(preprocess_rates(pre, args.workers, Path(tmp)))
        if args.srl_steps:
            out.update(srl_rate(data, args.srl_steps, Path(tmp), args.srl_before))
    warm = out["warm"]
    kinds = ("fps", "after_first_fps", "steady_fps")
    out["targets_met"] = {
        "warm stream_w2 >= 2000 frames/s (all epochs, after first batch, from epoch 2)": [
            warm[f"stream_w2_{k}"] >= 2000 for k in kinds if f"stream_w2_{k}" in warm
        ],
        "warm stream_w2 >= 0.6 of the floor (all epochs, after first batch, from epoch 2)": [
            warm[f"stream_w2_{k.replace('fps', 'ratio')}"] >= 0.6
            for k in kinds
            if f"stream_w2_{k}" in warm
        ],
        "preprocess L3 >= 400 frames/s": out["preprocess_fps"] >= 400,
    }
    out["load_avg_end"] = round(os.getloadavg()[0], 2)
    out["bench_s"] = round(time.perf_counter() - t_bench, 1)
    out["total_s"] = round(time.perf_counter() - t_start, 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
