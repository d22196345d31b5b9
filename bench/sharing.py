"""Sharing a dataset: HTTP (real aiohttp static server on loopback) and zip pack against the
local directory. Prints one JSON object.

    python bench/sharing.py [--data DATASET] [--frames 300]

Without ``--data`` it collects and preprocesses a tiny dataset first. Measures: whether
``inspect`` over HTTP agrees with the local one on every field but ``url``; bytes and
requests to open the dataset and per random frame (raw rgb+mask via ``frame``, and an L3
tensor via ``level``), after each shard's small per-frame arrays are cached; random-frame
reads per second from the directory, over HTTP and from the pack (one frame per call, and
random L3 batches of 64 through the fast reader, with the engine each used); pack size vs
directory.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.datasets.http_server


def _tiny(tmp: Path) -> Path:
    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

    path = tmp / "ds.zarr"
    collect(collect_config("tiny"), path)
    preprocess(PreprocessConfig(workers=1), path)
    return path


def _warm(ds) -> None:
    for shard in ds.shards:  # cache the small per-frame arrays of every shard
        ds.frame(next(e.start for e in ds.episodes if e.shard == shard))


def _rate(url: str, idx: np.ndarray, level: str | None) -> float:
    from graspsrl.datasets import open_dataset

    ds = open_dataset(url)
    _warm(ds)
    t0 = time.perf_counter()
    for i in idx:
        ds.level(level, int(i)) if level else ds.frame(int(i))
    return len(idx) / (time.perf_counter() - t0)


def _batch_rate(url: str, idx: np.ndarray, batch: int = 64) -> dict[str, Any]:
    """Random L3 batches through the fast reader (``torch_dataset(...).__getitems__``):
    frames/s and the engine that served them."""
    from graspsrl.datasets import open_dataset

    td = open_dataset(url).torch_dataset("L3")
    td.__getitems__(idx[:batch].tolist())  # open the arrays, cache the small vectors
    t0 = time.perf_counter()
    for lo in range(0, len(idx), batch):
        td.__getitems__(idx[lo : lo + batch].tolist())
    return {"fps": len(idx) / (time.perf_counter() - t0), "engine": td.reader.engine}


def _dir_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def main() -> None:
    from graspsrl.datasets import open_dataset
    from graspsrl.datasets.inspection import summary
    from graspsrl.datasets.pack import pack
    from tests.datasets.http_server import StaticServer

    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path)
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        www = tmp / "www"
        www.mkdir()
        if args.data is None:
            src = _tiny(www)
        else:
            src = www / "ds.zarr"
            shutil.copytree(args.data, src)
        zpath = tmp / "ds.zip"
        t0 = time.perf_counter()
        packed = pack(src, zpath)
        pack_s = time.perf_counter() - t0
        with StaticServer(www) as srv:
            url = f"{srv.url}/ds.zarr"
            local, remote = summary(str(src)), summary(url)
            differ = sorted(k for k in local if local[k] != remote.get(k))
            srv.reset()
            ds = open_dataset(url)
            level = "L3" if "L3" in ds.levels else None
            open_req, open_bytes = srv.requests, srv.bytes_sent
            _warm(ds)
            rng = np.random.default_rng(0)
            idx = rng.integers(0, ds.num_frames, args.frames)
            per: dict[str, dict[str, float]] = {}
            for kind in ("frame", *(("L3",) if level else ())):
                srv.reset()
                for i in idx:
                    ds.level("L3", int(i)) if kind == "L3" else ds.frame(int(i))
                per[kind] = {
                    "bytes_per_frame": srv.bytes_sent / len(idx),
                    "requests_per_frame": srv.requests / len(idx),
                }
            rates: dict[str, dict[str, float]] = {}
            for kind, lv in (("frame", None), *((("L3", "L3"),) if level else ())):
                r = {
                    "dir": _rate(str(src), idx, lv),
                    "http": _rate(url, idx, lv),
                    "zip": _rate(str(zpath), idx, lv),
                }
                r["http_over_dir"] = r["http"] / r["dir"]
                r["zip_over_dir"] = r["zip"] / r["dir"]
                rates[kind] = r
            if level:
                items = len(open_dataset(url).torch_dataset("L3"))
                bidx = rng.permutation(items)[: max(args.frames, 640)]
                b = {k: _batch_rate(u, bidx) for k, u in (("dir", str(src)), ("http", url),
                                                           ("zip", str(zpath)))}  # fmt: skip
                rates["L3_batches_of_64"] = {
                    **{f"{k}_fps": v["fps"] for k, v in b.items()},
                    **{f"{k}_engine": v["engine"] for k, v in b.items()},
                    "http_over_dir": b["http"]["fps"] / b["dir"]["fps"],
                    "zip_over_dir": b["zip"]["fps"] / b["dir"]["fps"],
                }
        dir_bytes = _dir_bytes(src)
        out = {
            "dataset": {"episodes": local["episodes"], "frames": local["frames"],
                        "levels": local["levels"], "image": local["config"]["image"]},
            "inspect_http_agrees_but_url": differ == ["url"],
            "inspect_fields_differing": differ,
            "http_open": {"requests": open_req, "bytes": open_bytes},
            "http_per_random_frame": per,
            "frames_per_s_random": rates,
            "pack": {"bytes": packed.bytes, "dir_bytes": dir_bytes,
                     "pack_over_dir": packed.bytes / dir_bytes, "files": packed.files,
                     "seconds": pack_s},
            "frames_sampled": args.frames,
        }  # fmt: skip
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
