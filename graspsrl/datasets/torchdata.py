"""PyTorch views of a dataset: frames or (x_t, a_t, x_{t+1}) transitions of a level.

Items are dicts of tensors (keys in ``docs/dev/interfaces.md``):
frames: ``x`` uint8 (C,128,128) (or (H,W,3) rgb for ``level=None``), ``state`` (2,),
``gripper_pos`` (3,) [m], ``target_pos`` (3,) [m], ``episode``; transitions add
``action`` (6,), ``reward`` (), ``done`` (), ``x_next``, ``state_next`` (2,).

Two ways to feed a model (both read slabs through :class:`~graspsrl.datasets.fastread.SlabReader`,
never a frame past an episode's committed end):

- :class:`LevelDataset` (``ds.torch_dataset``): exact random access. ``__getitems__``
  serves a whole batch with one read per (shard, array), so a ``DataLoader`` with a batch
  sampler gets batches of any order (``StepBatches`` keeps SRL runs resumable) at the
  engine's random-row rate.
- :class:`LevelStream` (``ds.torch_stream``): buffered shuffle for datasets larger than
  RAM, as WebDataset and LeRobot's streaming dataset do: read units (runs of whole episodes
  of one shard, one read each) in a seeded random order, shuffle their frames in a bounded
  buffer, emit ready batches. Every frame comes exactly once per epoch.

Images stay uint8 to the model's device; :func:`collate` stacks items, and
:func:`loader` pins memory when CUDA exists, so the float conversion
(:func:`graspsrl.srl.data.scale_images`) runs on the GPU after a non-blocking copy.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import os
from collections.abc import Callable, Iterator, Sequence, Sized
from typing import Any, Protocol, cast

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, IterableDataset, get_worker_info

from graspsrl.datasets.fastread import Readable, SlabReader, committed_rows
from graspsrl.errors import ConfigError


class GraspDataset(Readable, Protocol):
    """The :class:`graspsrl.datasets.reader.GraspDataset` these views read, named by its
    shape (this module never imports the reader, which imports it); a worker reopens one
    with its class, ``type(ds)(url)``."""

    @property
    def shards(self) -> tuple[str, ...]: ...

    def _require_level(self, name: str) -> None: ...


KINDS = ("frames", "transitions")

UNIT_FRAMES = 64
"""A stream's default read unit [frames], capped at a quarter of its buffer (so the buffer
mixes at least four units). 64 L3 frames are one ~12.5 MB read: large enough that per-call
overhead vanishes (the floor reads one ~7-frame episode per call), small enough that the
allocator reuses its memory; 256-frame units (~50 MB, fresh pages per read) measured
3,500-4,000 frames/s in one process against 4,100-5,300 for 64 (bench/datapath.py data)."""


def _shared_int(value: int) -> Any:
    """An int in shared memory that spawned DataLoader workers inherit (no lock: one writer)."""
    return multiprocessing.get_context("spawn").Value("q", value, lock=False)


def _spawning() -> bool:
    """Whether this pickling hands state to a process being started (where shared memory
    may be inherited), rather than copying it."""
    return multiprocessing.context.get_spawning_popen() is not None


class ItemBatch(Sequence[dict[str, torch.Tensor]]):
    """What ``__getitems__`` returns: a batch read in one go, seen two ways.

    As a sequence it is the batch's items (dicts of per-item tensor views), which is what
    torch's ``default_collate`` stacks: a plain ``DataLoader(ds.torch_dataset(...),
    batch_size=B)`` works. Indexed by a key (``batch["x"]``) or through ``keys`` /
    ``items`` / ``values`` it is the stacked batch itself, which :func:`collate` passes on
    without a copy.
    """

    def __init__(self, stacked: dict[str, torch.Tensor]) -> None:
        self.stacked = stacked
        self._n = len(next(iter(stacked.values()))) if stacked else 0

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, key: Any) -> Any:  # type: ignore[override]
        if isinstance(key, str):
            return self.stacked[key]
        if isinstance(key, slice):
            return [self[i] for i in range(*key.indices(self._n))]
        i = int(key)
        if not -self._n <= i < self._n:
            raise IndexError(f"item {i} out of a batch of {self._n}")
        return {k: v[i] for k, v in self.stacked.items()}

    def __contains__(self, key: object) -> bool:
        return key in self.stacked

    def keys(self) -> Any:
        return self.stacked.keys()

    def values(self) -> Any:
        return self.stacked.values()

    def items(self) -> Any:
        return self.stacked.items()


def collate(
    items: list[dict[str, torch.Tensor]] | dict[str, torch.Tensor] | ItemBatch,
) -> dict[str, Any]:
    """Items -> a batch dict (images stay uint8); an already batched one passes through."""
    if isinstance(items, ItemBatch):
        return items.stacked
    if isinstance(items, dict):
        return items
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def loader(
    dataset: Dataset[Any],
    *,
    batch_size: int = 64,
    workers: int = 0,
    shuffle: bool = True,
    seed: int = 0,
) -> DataLoader[Any]:
    """A DataLoader of uint8 batches over a :class:`LevelDataset` (random batches, one
    ``__getitems__`` per batch) or a :class:`LevelStream` (batches made in the workers);
    memory pinned when CUDA exists."""
    pin = torch.cuda.is_available()
    extra = worker_options(workers)
    if isinstance(dataset, IterableDataset):
        return DataLoader(dataset, batch_size=None, num_workers=workers, pin_memory=pin, **extra)
    gen = torch.Generator().manual_seed(seed)
    sized = cast(Sized, dataset)  # a LevelDataset has __len__
    sampler = torch.utils.data.BatchSampler(
        torch.utils.data.RandomSampler(sized, generator=gen)
        if shuffle
        else torch.utils.data.SequentialSampler(sized),
        batch_size,
        drop_last=False,
    )
    return DataLoader(
        dataset,
        batch_sampler=sampler,
        collate_fn=collate,
        num_workers=workers,
        pin_memory=pin,
        **extra,
    )


def worker_options(workers: int) -> dict[str, Any]:
    """DataLoader keywords for ``workers`` processes: *spawned*, because TensorStore aborts
    a process forked after it has run threads (its readers reopen in each worker), and
    *persistent*, so the ~2-3 s a spawned worker spends importing torch, zarr and TensorStore
    is paid once per loader rather than once per epoch (a :class:`LevelStream`'s
    :meth:`~LevelStream.set_epoch` reaches them through shared memory)."""
    if workers <= 0:
        return {}
    return {"prefetch_factor": 4, "persistent_workers": True, "multiprocessing_context": "spawn"}


def _worker_threads() -> int | None:
    """Decode threads for a DataLoader worker's reader: the cores split between the
    workers (each would otherwise start one per core and they would fight over them);
    ``None`` (the engine's default) outside a worker."""
    info = get_worker_info()
    if info is None:
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // info.num_workers)


class _Source:
    """What map-style and streaming views share: the reader, reopened lazily per process."""

    def _setup(self, ds: GraspDataset, level: str | None, kind: str, engine: str) -> None:
        if kind not in KINDS:
            raise ConfigError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
        if level is not None:
            ds._require_level(level)
        self.url = ds.url
        self.level = level
        self.kind = kind
        self.engine = engine
        self._ds: GraspDataset | None = ds
        self._open: Callable[[str], GraspDataset] = type(ds)  # pickled by reference: a
        # worker reopens the url with it
        self._reader: SlabReader | None = None
        self._reader_pid = os.getpid()
        self.episodes = list(ds.episodes)
        """The episodes as opened here: a worker that reopens a dataset grown meanwhile (a
        collection still running) sees more of them, and their positions shift."""

    def __getstate__(self) -> dict[str, Any]:  # DataLoader workers reopen the store
        state = self.__dict__.copy()
        state["_ds"] = None
        state["_reader"] = None
        return state

    @property
    def ds(self) -> GraspDataset:
        if self._ds is None:
            self._ds = self._open(self.url)
        return self._ds

    @property
    def reader(self) -> SlabReader:
        """This process's reader. A forked DataLoader worker inherits its parent's, which
        it must not use (TensorStore's threads did not survive the fork): it makes its own,
        with zarr-python where the parent ran TensorStore (:mod:`fastread`)."""
        pid = os.getpid()
        if self._reader is not None and self._reader_pid != pid:
            self._reader = None  # the parent's; never touched here
        if self._reader is None:
            self._reader = SlabReader(self.ds, self.engine, threads=_worker_threads())
            self._reader_pid = pid
        return self._reader

    @property
    def key(self) -> str:
        return "rgb" if self.level is None else f"levels/{self.level}"

    def _batch(
        self, shard: str, rows: np.ndarray, episodes: np.ndarray, x: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Arrays of the items whose frames are shard ``rows`` (x read unless given)."""
        r = self.reader
        small = r.small_at(shard, rows)
        out = {
            "x": r.rows(shard, self.key, rows) if x is None else x,
            "state": small["state"],
            "gripper_pos": small["truth/gripper_pose"][:, :3],
            "target_pos": small["truth/target_pose"][:, :3],
            "episode": episodes,
        }
        if self.kind == "transitions":
            nxt = rows + 1
            out["action"] = small["action"]
            out["reward"] = small["reward"].astype(np.float32)
            out["done"] = small["done"].astype(bool)
            out["x_next"] = r.rows(shard, self.key, nxt) if x is None else out["x"]
            out["state_next"] = r.small_at(shard, nxt)["state"]
        return out


def _tensors(
    parts: list[dict[str, np.ndarray]], order: np.ndarray | None = None
) -> dict[str, torch.Tensor]:
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    if order is not None:
        cat = {k: v[order] for k, v in cat.items()}
    out = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in cat.items()}
    out["episode"] = out["episode"].to(torch.int64)
    return out


class LevelDataset(_Source, Dataset):
    """Frames or transitions of the chosen episodes, with exact random access."""

    def __init__(
        self,
        ds: GraspDataset,
        *,
        level: str | None,
        kind: str = "frames",
        episodes: Sequence[int] | None = None,
        engine: str = "auto",
    ) -> None:
        self._setup(ds, level, kind, engine)
        chosen = range(len(self.episodes)) if episodes is None else episodes
        index: list[tuple[int, int]] = []  # (episode, t)
        for k in chosen:
            ep = self.episodes[k]
            n = ep.length if kind == "transitions" else ep.length + 1
            index.extend((k, t) for t in range(n))
        self.index = np.asarray(index, dtype=np.int64).reshape(-1, 2)

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return self.__getitems__([i])[0]

    def __getitems__(self, indices: Sequence[int]) -> ItemBatch:
        """A batch of items, one read per (shard, array): stacked tensors, that are also
        the items a default collate stacks (:class:`ItemBatch`)."""
        idx = self.index[np.asarray(indices, dtype=np.int64)]
        ds = self.ds
        eps = self.episodes
        shards = np.array([eps[k].shard for k in idx[:, 0]])
        rows = np.array([eps[k].slot * ds.slot_frames for k in idx[:, 0]], np.int64) + idx[:, 1]
        parts, where = [], []
        for shard in dict.fromkeys(shards.tolist()):
            sel = np.flatnonzero(shards == shard)
            parts.append(self._batch(shard, rows[sel], idx[sel, 0]))
            where.append(sel)
        order = np.argsort(np.concatenate(where), kind="stable")
        return ItemBatch(_tensors(parts, order))


class LevelStream(_Source, IterableDataset):
    """Buffered-shuffle batches of a level (see the module docstring).

    Each epoch: the units (runs of whole episodes of one shard, ``unit_frames`` frames or
    one episode at least; default :data:`UNIT_FRAMES`, at most ``buffer // 4``) are put in
    an order seeded by ``(seed, epoch)``, dealt to the DataLoader workers round-robin, read
    one call per unit, and their items shuffled in a buffer of ``buffer`` items per worker;
    a batch is drawn when the buffer is full, the rest drained at the end (the last batch
    of a worker may be short unless ``drop_last``). In a worker, the reader's decode
    threads are the cores split between the workers, and each batch is gathered straight
    into one shared-memory block (:class:`_Buffer`, :func:`_empty_batch`).
    Call :meth:`set_epoch` between epochs (as with ``DistributedSampler``).
    """

    def __init__(
        self,
        ds: GraspDataset,
        *,
        level: str | None = "L3",
        kind: str = "frames",
        episodes: Sequence[int] | None = None,
        batch_size: int = 64,
        buffer: int = 1024,
        unit_frames: int | None = None,
        seed: int = 0,
        drop_last: bool = False,
        engine: str = "auto",
    ) -> None:
        self._setup(ds, level, kind, engine)
        if batch_size < 1 or buffer < batch_size:
            raise ConfigError(f"need 1 <= batch_size <= buffer, got {batch_size}, {buffer}")
        if unit_frames is None:
            unit_frames = max(1, min(UNIT_FRAMES, buffer // 4))
        eps = self.episodes
        chosen = sorted(range(len(eps)) if episodes is None else episodes)
        units: list[list[int]] = []
        for shard in ds.shards:
            run: list[int] = []
            frames = 0
            for k in chosen:
                if eps[k].shard != shard:
                    continue
                run.append(k)
                frames += eps[k].length + 1
                if frames >= unit_frames:
                    units.append(run)
                    run, frames = [], 0
            if run:
                units.append(run)
        self.units = units
        self.unit_max = max((sum(eps[k].length + 1 for k in u) for u in units), default=0)
        """Frames of the largest unit: the buffer's spare room, so it is never regrown."""
        self.items = sum(eps[k].length + (0 if kind == "transitions" else 1) for k in chosen)
        self.batch_size, self.buffer, self.seed = batch_size, buffer, seed
        self.drop_last = drop_last
        self._epoch: Any = _shared_int(0)

    @property
    def epoch(self) -> int:
        """The epoch whose order the next iteration deals (seeded by ``(seed, epoch)``)."""
        return int(self._epoch.value) if hasattr(self._epoch, "value") else int(self._epoch)

    def set_epoch(self, epoch: int) -> None:
        """Deal epoch ``epoch``'s order next, also in a loader's persistent workers (they
        share this value with the process that made the stream)."""
        if hasattr(self._epoch, "value"):
            self._epoch.value = int(epoch)
        else:
            self._epoch = int(epoch)

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        if not _spawning():
            state["_epoch"] = self.epoch  # plain pickling (a copy): the value, not the share
        return state

    def __len__(self) -> int:  # batches per epoch, an upper bound with several workers
        return -(-self.items // self.batch_size)

    def _unit(self, ks: list[int]) -> dict[str, np.ndarray]:
        ds = self.ds
        eps = [self.episodes[k] for k in ks]
        shard = eps[0].shard
        rows = committed_rows(ds, eps)  # the unit's committed frames, one read
        x = self.reader.rows(shard, self.key, rows)
        epi = np.concatenate([np.full(e.length + 1, e.index, np.int64) for e in eps])
        if self.kind == "frames":
            return self._batch(shard, rows, epi, x)
        last = np.cumsum([e.length + 1 for e in eps]) - 1
        keep = np.ones(rows.size, bool)
        keep[last] = False  # x_T has no successor: it is only an x_next
        out = self._batch(shard, rows[keep], epi[keep], x[keep])
        out["x_next"] = x[np.flatnonzero(keep) + 1]
        return out

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        info = get_worker_info()
        wid, nw = (0, 1) if info is None else (info.id, info.num_workers)
        rng = np.random.default_rng([self.seed, self.epoch, 7919])
        order = rng.permutation(len(self.units))  # same in every worker
        mine = [self.units[i] for i in order[wid::nw]]
        rng = np.random.default_rng([self.seed, self.epoch, wid])
        buf: _Buffer | None = None
        for ks in mine:
            part = self._unit(ks)
            if buf is None:  # below `buffer` items after each draw, so a unit always fits
                buf = _Buffer(part, self.buffer + self.unit_max, shared=info is not None)
            buf.put(part)
            while buf.n >= self.buffer:
                yield buf.take(rng.choice(buf.n, size=self.batch_size, replace=False))
        if buf is None:
            return
        while buf.n:
            if self.drop_last and buf.n < self.batch_size:
                break
            take = min(self.batch_size, buf.n)
            yield buf.take(rng.choice(buf.n, size=take, replace=False))


class _Buffer:
    """A shuffle buffer of ``cap`` items that never moves an item once stored.

    Items live in fixed slots; ``slots[:n]`` are the occupied ones, ``slots[n:]`` the free.
    A unit is scattered into free slots (one copy), a batch gathered from chosen slots
    straight into its output tensors (one copy) -- in a DataLoader worker, tensors in shared
    memory, so handing the batch to the trainer copies nothing more (as ``default_collate``
    does in workers). Only the small index array is compacted after a draw.
    """

    def __init__(self, like: dict[str, np.ndarray], cap: int, *, shared: bool) -> None:
        self.arrays = {k: np.empty((cap, *v.shape[1:]), v.dtype) for k, v in like.items()}
        self.slots = np.arange(cap, dtype=np.int64)
        self.n = 0
        self.shared = shared

    def put(self, part: dict[str, np.ndarray]) -> None:
        m = len(next(iter(part.values())))
        where = self.slots[self.n : self.n + m]
        for k, v in part.items():
            self.arrays[k][where] = v
        self.n += m

    def take(self, pos: np.ndarray) -> dict[str, torch.Tensor]:
        """The items at occupied positions ``pos`` (distinct, < n), which become free."""
        ids = self.slots[pos]
        shapes = {k: (len(ids), *v.shape[1:]) for k, v in self.arrays.items()}
        out = _empty_batch(shapes, {k: v.dtype for k, v in self.arrays.items()}, self.shared)
        for k, v in self.arrays.items():
            np.take(v, ids, axis=0, out=out[k].numpy(), mode="clip")  # "raise" buffers `out`
        # free the taken slots: move them past the occupied ones, keep the rest in [0, n-b)
        keep = self.n - len(pos)
        taken = np.zeros(self.n, bool)
        taken[pos] = True
        holes = np.flatnonzero(taken[:keep])  # taken, inside the kept range
        movers = keep + np.flatnonzero(~taken[keep:])  # kept, past it
        self.slots[holes], self.slots[movers] = self.slots[movers], self.slots[holes]
        self.n = keep
        return out


def _torch_dtype(dtype: np.dtype[Any]) -> torch.dtype:
    return torch.from_numpy(np.empty(0, dtype)).dtype


def _empty_batch(
    shapes: dict[str, tuple[int, ...]], dtypes: dict[str, np.dtype[Any]], shared: bool
) -> dict[str, torch.Tensor]:
    """Uninitialised contiguous tensors of the given shapes and dtypes. ``shared``: all of
    them views of *one* shared-memory block (each in its own 64-byte aligned region), so a
    DataLoader worker's batch crosses to the trainer without a copy and with one file
    descriptor, not one per field: measured 7.3-8.0k -> 10.2-10.9k frames/s through
    2 workers for 64 x 196 KB batches of five fields (the descriptor hand-over is a socket
    round trip each). ``torch.save`` of one field would save the whole block: clone first."""
    if not shared:
        return {k: torch.empty(shp, dtype=_torch_dtype(dtypes[k])) for k, shp in shapes.items()}
    layout, end = {}, 0
    for k, shp in shapes.items():
        nbytes = int(np.prod(shp, dtype=np.int64)) * np.dtype(dtypes[k]).itemsize
        layout[k] = end
        end += -(-nbytes // 64) * 64
    storage = torch.UntypedStorage._new_shared(max(end, 1))
    out = {}
    for k, shp in shapes.items():
        dt = np.dtype(dtypes[k])
        strides = [1] * len(shp)
        for i in range(len(shp) - 2, -1, -1):
            strides[i] = strides[i + 1] * shp[i + 1]
        t = torch.empty(0, dtype=_torch_dtype(dt))
        out[k] = t.set_(storage, layout[k] // dt.itemsize, shp, tuple(strides))
    return out
