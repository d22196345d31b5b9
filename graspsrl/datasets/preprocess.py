"""``preprocess(config, data)``: materialize L0–L3 level tensors beside the raw arrays.

For every shard group and level, ``levels/Lk`` is an array ``(N, C, size, size) uint8`` on
the same episode slots as the raw frames (chunk = one frame, Zarr shard = one slot), made
with :func:`graspsrl.datasets.disentangle_many` — the exact function the RL robots run
online. Its attrs ``graspsrl_level`` record the level, ``size``, ``margin``, how many
episodes of the shard are done (``episodes``) and the source commit they were made from
(``source_committed`` and the checksums of the last episode).

Each worker reads an episode's raw arrays as one slab per array (through
:class:`~graspsrl.datasets.fastread.SlabReader`, TensorStore on a local dataset) and writes
each level of an episode as one whole Zarr shard (one slot), through the ``zarrs`` codec
pipeline when installed. Work is split into blocks of episodes, whole shards per worker
when there are at least as many shards as workers; only the driver
writes attrs, advancing ``episodes`` over the contiguous prefix of finished blocks. So a
killed run loses at most unfinished blocks, a rerun continues after ``episodes``
(idempotent), and when the dataset has grown only the new episodes are processed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.codecs import BloscCodec

from graspsrl.config import require
from graspsrl.core.lock import check_fence, writer_lock
from graspsrl.core.pool import BACKENDS, Pool
from graspsrl.datasets import schema
from graspsrl.datasets.disentangle import LEVEL_CHANNELS, LEVELS, disentangle_many
from graspsrl.datasets.writer import ALL_CHUNKS, checked
from graspsrl.errors import DatasetError

BLOCK_EPISODES = 8


@dataclass(frozen=True)
class PreprocessConfig:
    """What ``graspsrl preprocess`` materializes."""

    levels: tuple[str, ...] = LEVELS
    """Levels to write (any of L0, L1, L2, L3)."""
    size: int = 128
    """Output side [px] (the paper: 128)."""
    margin: int = 15
    """Focused-region margin around the target's bounding box [source px] (the paper: 15)."""
    workers: int = 2
    """Worker processes; 1 runs in this process."""
    clevel: int = 3
    """zstd level of the level arrays' blosc compression."""
    overwrite: bool = False
    """Rebuild levels made with other parameters instead of refusing."""
    backend: str | None = None
    """How workers run (:mod:`graspsrl.core.pool`); None: inline for 1 worker, else process."""

    def __post_init__(self) -> None:
        require(len(self.levels) > 0, "levels must name at least one level")
        for lv in self.levels:
            require(lv in LEVELS, f"unknown level {lv!r}; known: {', '.join(LEVELS)}")
        require(len(set(self.levels)) == len(self.levels), "levels must not repeat")
        require(16 <= self.size <= 512, f"size must be in 16..512, got {self.size}")
        require(0 <= self.margin <= 200, f"margin must be in 0..200 px, got {self.margin}")
        require(1 <= self.workers <= 64, f"workers must be in 1..64, got {self.workers}")
        require(1 <= self.clevel <= 9, f"clevel must be in 1..9, got {self.clevel}")
        require(
            self.backend is None or self.backend in BACKENDS,
            f"backend must be one of {', '.join(BACKENDS)}",
        )


def parse_levels(text: str) -> tuple[str, ...]:
    """``"L0,L3"`` -> ``("L0", "L3")`` (validated by PreprocessConfig)."""
    return tuple(t.strip().upper() for t in text.split(",") if t.strip())


def _level_params(cfg: PreprocessConfig, level: str) -> dict[str, Any]:
    return {"level": level, "size": cfg.size, "margin": cfg.margin}


def _prepare_arrays(
    root: zarr.Group, cfg: PreprocessConfig
) -> list[tuple[str, int, int]]:  # (shard, done, committed) per shard, done over all levels
    """Create/resize ``levels/Lk`` per shard; return the episode range still to do."""
    shards = root[schema.SHARDS]
    assert isinstance(shards, zarr.Group)
    todo = []
    for name in sorted(k for k, _ in shards.groups()):
        g = shards[name]
        assert isinstance(g, zarr.Group)
        if schema.SHARD_KEY not in g.attrs:
            continue  # a shard whose writer died while creating it holds nothing committed
        info = schema.attrs(g, schema.SHARD_KEY)
        committed, slot = int(info["committed"]), int(info["slot_frames"])
        rows = schema.array(g, "rgb").shape[0]
        levels = g.require_group("levels")
        done = committed
        for lv in cfg.levels:
            c = LEVEL_CHANNELS[lv]
            params = _level_params(cfg, lv)
            if lv in levels:
                arr = levels[lv]
                assert isinstance(arr, zarr.Array)
                old = dict(arr.attrs.get(schema.LEVEL_KEY, {}))  # type: ignore[arg-type]
                same = all(old.get(k) == v for k, v in params.items())
                if not same and not cfg.overwrite:
                    raise DatasetError(
                        f"{name}/levels/{lv} was made with size={old.get('size')} "
                        f"margin={old.get('margin')}; pass --overwrite to rebuild it"
                    )
                if not same:
                    del levels[lv]
            if lv not in levels:
                arr = levels.create_array(
                    lv,
                    shape=(rows, c, cfg.size, cfg.size),
                    dtype="uint8",
                    chunks=(1, c, cfg.size, cfg.size),
                    shards=(slot, c, cfg.size, cfg.size),
                    compressors=checked(
                        BloscCodec(cname="zstd", clevel=cfg.clevel, shuffle="noshuffle")
                    ),
                    fill_value=0,
                    dimension_names=("frame", "channel", "y", "x"),
                )
                arr.attrs[schema.LEVEL_KEY] = {**params, "episodes": 0, "source_committed": 0}
            arr = levels[lv]
            assert isinstance(arr, zarr.Array)
            if arr.shape[0] < rows:
                arr.resize((rows, *arr.shape[1:]))
            n = int(dict(arr.attrs[schema.LEVEL_KEY])["episodes"])  # type: ignore[arg-type]
            done = min(done, n)
        todo.append((name, done, committed))
    return todo


def _open_level_writer(path: str, shard: str, level: str, engine: str) -> zarr.Array:
    """``levels/<level>`` of a shard for writing: through the zarrs codec pipeline when the
    engine is ``zarrs`` (local directories only), else zarr-python's own."""
    from graspsrl.datasets.store import is_url, open_store

    key = f"{schema.SHARDS}/{shard}/levels/{level}"
    zstore = open_store(path)
    if engine == "zarrs" and not is_url(path):
        with zarr.config.set({"codec_pipeline.path": "zarrs.ZarrsCodecPipeline"}):
            return zarr.open_array(zstore, path=key, mode="r+").with_config(ALL_CHUNKS)
    return zarr.open_array(zstore, path=key, mode="r+").with_config(ALL_CHUNKS)


def write_engine() -> str:
    """``zarrs`` when the package is installed (measured faster), else ``zarr``."""
    import importlib.util

    return "zarrs" if importlib.util.find_spec("zarrs") is not None else "zarr"


def _worker(index: int, payload: dict[str, Any], outbox: Any, inbox: Any) -> None:
    """Compute the levels of the payload's blocks: one read per raw array and block (its
    episodes' committed frames), one write per level and block (its whole slots, each one
    Zarr shard, encoded concurrently)."""
    from graspsrl.datasets.fastread import SlabReader, committed_rows
    from graspsrl.datasets.reader import open_dataset

    ds = open_dataset(payload["path"])
    reader = SlabReader(ds, payload.get("engine", "auto"))
    levels = tuple(payload["levels"])
    size, margin = int(payload["size"]), int(payload["margin"])
    robot_ids = ds.robot_ids
    slot = ds.slot_frames
    by_shard = {(e.shard, e.slot): e for e in ds.episodes}
    writers: dict[tuple[str, str], zarr.Array] = {}
    for shard, lo, hi in payload["blocks"]:
        for lv in levels:
            if (shard, lv) not in writers:
                writers[(shard, lv)] = _open_level_writer(
                    payload["path"], shard, lv, payload.get("write_engine", "zarr")
                )
        eps = [by_shard[(shard, e)] for e in range(lo, hi)]
        rows = committed_rows(ds, eps)  # the block's committed frames: one read per array
        rgb, mask = reader.rows(shard, "rgb", rows), reader.rows(shard, "mask", rows)
        target = reader.rows(shard, "target", rows)
        n = (hi - lo) * slot
        bufs = {lv: np.zeros((n, LEVEL_CHANNELS[lv], size, size), np.uint8) for lv in levels}
        for i, row in enumerate(rows - lo * slot):  # position inside the block's slots
            out = disentangle_many(
                rgb[i],
                mask[i],
                robot_ids=robot_ids,
                target_id=int(target[i]),
                levels=levels,
                size=size,
                margin=margin,
            )
            for lv in levels:
                bufs[lv][row] = out[lv]
        for lv in levels:  # the block's whole slots (= Zarr shards) in one call
            writers[(shard, lv)][lo * slot : hi * slot] = bufs[lv]
        outbox.put({"event": "block", "shard": shard, "lo": lo, "hi": hi, "frames": 0})


def deal_blocks(
    blocks: list[tuple[str, int, int]], workers: int
) -> list[list[tuple[str, int, int]]]:
    """Blocks per worker: whole shards per worker when there are enough shards (each
    worker then owns its shards' files), else blocks round-robin (distinct slots are
    distinct Zarr shards, so two workers never write one file)."""
    shards = list(dict.fromkeys(b[0] for b in blocks))
    if len(shards) >= workers:
        owner = {s: i % workers for i, s in enumerate(shards)}
        return [[b for b in blocks if owner[b[0]] == k] for k in range(workers)]
    return [blocks[k::workers] for k in range(workers)]


@dataclass
class PreprocessResult:
    episodes: int
    frames: int
    seconds: float
    levels: tuple[str, ...]


def preprocess(
    cfg: PreprocessConfig,
    data: str | Path,
    *,
    on_block: Callable[[int, int], None] | None = None,
    address: str | None = None,
) -> PreprocessResult:
    """Materialize ``cfg.levels`` for every committed episode of local dataset ``data``.

    ``on_block(episodes_done, episodes_total)`` is called as blocks finish. ``address`` is
    the Ray cluster of ``cfg.backend="ray"`` (None: a local Ray).
    """
    text = str(data)
    if text.startswith(("http://", "https://")) or text.endswith(".zip"):
        raise DatasetError(
            f"preprocess writes into the dataset: {text} is read-only (unpack it, or give a "
            "directory or object-store URL)"
        )
    with writer_lock(text) as lock:  # one writer of the dataset at a time
        return _preprocess(cfg, text, lock.fence, on_block, address)


def _preprocess(
    cfg: PreprocessConfig,
    text: str,
    fence: dict[str, Any],
    on_block: Callable[[int, int], None] | None,
    address: str | None,
) -> PreprocessResult:
    from graspsrl.datasets import store
    from graspsrl.datasets.reader import open_dataset

    data = text
    ds = open_dataset(data)  # validates it is a dataset
    root = zarr.open_group(store.open_store(text), mode="r+")
    todo = _prepare_arrays(root, cfg)
    lengths = {(e.shard, e.slot): e.length for e in ds.episodes}
    blocks = [
        (shard, lo, min(lo + BLOCK_EPISODES, hi))
        for shard, done, hi in todo
        for lo in range(done, hi, BLOCK_EPISODES)
    ]
    total = sum(hi - lo for _, lo, hi in blocks)
    t0 = time.perf_counter()
    if on_block is not None:
        on_block(0, total)
    workers = min(cfg.workers, max(1, len(blocks)))
    payloads = [
        {
            "path": text,
            "levels": list(cfg.levels),
            "size": cfg.size,
            "margin": cfg.margin,
            "blocks": dealt,
            "engine": "auto",
            "write_engine": "zarr" if store.is_url(text) else write_engine(),
        }
        for dealt in deal_blocks(blocks, workers)
    ]
    finished: dict[str, set[tuple[int, int]]] = {s: set() for s, _, _ in todo}
    prefix = {s: done for s, done, _ in todo}
    committed = {s: hi for s, _, hi in todo}
    done_eps = frames = 0
    if blocks:
        from graspsrl.datasets.card import remove_card

        remove_card(data)  # rewritten at the end: a killed run leaves no stale card
        backend = cfg.backend or ("inline" if workers == 1 else "process")
        with Pool(_worker, payloads, backend=backend, address=address) as pool:
            for msg in pool.messages():
                shard, lo, hi = msg["shard"], int(msg["lo"]), int(msg["hi"])
                finished[shard].add((lo, hi))
                check_fence(fence)  # a lease lost meanwhile: commit nothing more
                _advance(root, shard, cfg, finished[shard], prefix, committed[shard])
                done_eps += hi - lo
                frames += sum(lengths[(shard, e)] + 1 for e in range(lo, hi))
                if on_block is not None:
                    on_block(done_eps, total)
    from graspsrl.datasets.card import write_card

    write_card(data)  # the levels present changed
    return PreprocessResult(done_eps, frames, time.perf_counter() - t0, cfg.levels)


def _advance(
    root: zarr.Group,
    shard: str,
    cfg: PreprocessConfig,
    finished: set[tuple[int, int]],
    prefix: dict[str, int],
    committed: int,
) -> None:
    """Move the shard's recorded ``episodes`` over the contiguous run of finished blocks."""
    moved = False
    while True:
        nxt = next((b for b in finished if b[0] == prefix[shard]), None)
        if nxt is None:
            break
        finished.discard(nxt)
        prefix[shard] = nxt[1]
        moved = True
    if not moved:
        return
    for lv in cfg.levels:
        arr = schema.array(root, f"{schema.SHARDS}/{shard}/levels/{lv}")
        info = schema.attrs(arr, schema.LEVEL_KEY)
        info.update(_level_params(cfg, lv))
        info["episodes"] = max(int(info["episodes"]), prefix[shard])
        info["source_committed"] = committed
        arr.attrs[schema.LEVEL_KEY] = info
