"""The reader's cost of per-chunk crc32c (dataset format 1.5), side by side; prints JSON.

Two copies of the same frames, in the dataset's own layout (one frame per chunk, one
episode slot per Zarr shard, blosc zstd), one with zarr v3's ``crc32c`` codec after blosc
(as format 1.5 writes) and one without (as 1.2 did). Each is read by zarr-python as whole
slots and as random single frames, and the frames/s are compared.

    python bench/crc32c_read.py [--frames 512] [--side 128] [--channels 12] [--repeats 3]

Frames are a real tiny dataset's L3 when ``--dataset DATA`` names one with L3 made, else
smooth synthetic images (compressing like rendered ones).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import zarr
from zarr.codecs import BloscCodec, Crc32cCodec


def frames(args: argparse.Namespace) -> np.ndarray:
    """(N, C, side, side) uint8 frames to store."""
    if args.dataset:
        from graspsrl.datasets.reader import open_dataset

        ds = open_dataset(args.dataset)
        out = [ds.level("L3", i) for i in range(min(args.frames, ds.num_frames))]
        return np.stack(out)
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0 : args.side, 0 : args.side]
    base = np.stack([(np.sin(x / (5 + c) + y / 7) * 100 + 128) for c in range(args.channels)])
    noise = rng.integers(0, 8, (args.frames, args.channels, args.side, args.side))
    return (base[None] + noise).clip(0, 255).astype(np.uint8)


def write(root: Path, data: np.ndarray, slot: int, crc: bool) -> zarr.Array:
    blosc = BloscCodec(cname="zstd", clevel=3, shuffle="noshuffle")
    arr = zarr.create_array(
        zarr.storage.LocalStore(str(root)),
        shape=data.shape,
        dtype="uint8",
        chunks=(1, *data.shape[1:]),
        shards=(slot, *data.shape[1:]),
        compressors=(blosc, Crc32cCodec()) if crc else blosc,
        fill_value=0,
    )
    arr[:] = data
    return zarr.open_array(zarr.storage.LocalStore(str(root), read_only=True), mode="r")


def rate(fn, n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n / best


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=512)
    p.add_argument("--side", type=int, default=128)
    p.add_argument("--channels", type=int, default=12)
    p.add_argument("--slot", type=int, default=16)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--dataset", default=None)
    args = p.parse_args()
    data = frames(args)
    n = data.shape[0] - data.shape[0] % args.slot
    data = data[:n]
    rng = np.random.default_rng(1)
    picks = rng.integers(0, n, 200)
    out: dict[str, object] = {"frames": n, "frame_shape": list(data.shape[1:]), "slot": args.slot}
    with tempfile.TemporaryDirectory() as tmp:
        for crc in (False, True):
            arr = write(Path(tmp) / f"crc{int(crc)}", data, args.slot, crc)
            assert np.array_equal(arr[:], data)

            def slabs(a: zarr.Array = arr) -> None:
                for lo in range(0, n, args.slot):
                    a[lo : lo + args.slot]

            def singles(a: zarr.Array = arr) -> None:
                for i in picks:
                    a[int(i)]

            key = "crc32c" if crc else "plain"
            size = sum(f.stat().st_size for f in (Path(tmp) / f"crc{int(crc)}").rglob("*"))
            out[key] = {
                "slot_frames_per_s": round(rate(slabs, n, args.repeats), 1),
                "random_frames_per_s": round(rate(singles, len(picks), args.repeats), 1),
                "bytes": size,
            }
    plain, crc = out["plain"], out["crc32c"]
    assert isinstance(plain, dict) and isinstance(crc, dict)
    out["ratio_slots"] = round(crc["slot_frames_per_s"] / plain["slot_frames_per_s"], 3)
    out["ratio_random"] = round(crc["random_frames_per_s"] / plain["random_frames_per_s"], 3)
    out["bytes_added"] = crc["bytes"] - plain["bytes"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
