"""How the SRL stage reads a dataset: only through the reader's torch contract.

``graspsrl.datasets.open_dataset(url).torch_dataset(level, kind, episodes)`` yields dicts
(see ``docs/dev/interfaces.md``): frames carry ``x`` uint8 (C,128,128), ``state`` (2,),
``gripper_pos`` (3,), ``target_pos`` (3,), ``episode``; transitions add ``action`` (6,),
``reward``, ``done``, ``x_next`` and ``state_next``. Anything with ``episodes`` (records
with an ``index``) and that ``torch_dataset`` method can be trained on.

Batches are drawn by :class:`StepBatches`: the order of step ``s`` is a pure function of
``(seed, s)``, so a resumed run sees exactly the batches an uninterrupted one would.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import DataLoader, Dataset, Sampler

from graspsrl.datasets.torchdata import ItemBatch
from graspsrl.errors import DatasetError

FRAME_KEYS = ("x", "state", "gripper_pos", "target_pos", "episode")
TRANSITION_KEYS = FRAME_KEYS + ("action", "reward", "done", "x_next", "state_next")


class EpisodeLike(Protocol):
    index: int


class DatasetLike(Protocol):
    """What the trainer needs from a dataset (``graspsrl.datasets`` reader satisfies it)."""

    @property
    def episodes(self) -> Sequence[Any]: ...

    def torch_dataset(
        self, level: str = ..., kind: str = ..., episodes: Sequence[int] | None = ...
    ) -> Dataset[Any]: ...


class SRLBatch(NamedTuple):
    """A batch on the model's scale; images float in [-1, 1]."""

    x: Tensor
    """(B,C,128,128) float32 images x_t."""
    state: Tensor
    """(B,2) gripper state (open flag, height above the bin floor in m)."""
    gripper_pos: Tensor
    """(B,3) ground-truth gripper position in m (evaluation only)."""
    target_pos: Tensor
    """(B,3) ground-truth target position in m (evaluation only)."""
    action: Tensor | None = None
    """(B,6) action a_t in [-1, 1] (transitions only)."""
    x_next: Tensor | None = None
    """(B,C,128,128) float32 images x_t+1 (transitions only)."""


def scale_images(u: Tensor) -> Tensor:
    """uint8 u -> float32 ``u / 127.5 - 1``; floating input is taken as already scaled."""
    if u.dtype == torch.uint8:
        return u.to(torch.float32) / 127.5 - 1.0
    if not u.is_floating_point():
        raise DatasetError(f"images must be uint8 or float, got {u.dtype}")
    return u.to(torch.float32)


def collate(items: Any) -> dict[str, Tensor]:
    """Items (dicts of tensors) or an already batched dict -> one batch dict, images uint8."""
    if isinstance(items, ItemBatch):
        return items.stacked
    if isinstance(items, dict):
        return items
    return {k: torch.stack([torch.as_tensor(it[k]) for it in items]) for k in items[0]}


def to_batch(items: dict[str, Tensor], device: torch.device | str | None = None) -> SRLBatch:
    """A collated reader batch (dict of tensors) -> :class:`SRLBatch`.

    With ``device``, the uint8 images are copied there first (non-blocking from pinned
    memory) and scaled to float on that device: a quarter of the bytes cross the bus.
    """
    if device is not None:
        items = {k: v.to(device, non_blocking=True) for k, v in items.items()}
    missing = [k for k in FRAME_KEYS[:-1] if k not in items]
    if missing:
        raise DatasetError(f"dataset items lack {', '.join(missing)}")
    has_next = "x_next" in items and "action" in items
    return SRLBatch(
        x=scale_images(items["x"]),
        state=items["state"].float(),
        gripper_pos=items["gripper_pos"].float(),
        target_pos=items["target_pos"].float(),
        action=items["action"].float() if has_next else None,
        x_next=scale_images(items["x_next"]) if has_next else None,
    )


def open_source(data: str | Path | DatasetLike) -> DatasetLike:
    """A path/URL opens through ``graspsrl.datasets.open_dataset``; a dataset passes through."""
    if isinstance(data, str | Path):
        from graspsrl.datasets import open_dataset

        return open_dataset(str(data))  # type: ignore[no-any-return]
    if not hasattr(data, "episodes") or not hasattr(data, "torch_dataset"):
        raise DatasetError(f"not a dataset: {type(data).__name__}")
    return data


def describe_source(data: str | Path | DatasetLike, ds: DatasetLike) -> dict[str, Any]:
    """JSON-able identity of a dataset: path/URL (local paths resolved), id and sizes."""
    text = str(data) if isinstance(data, str | Path) else str(getattr(ds, "url", ""))
    path = str(Path(text).resolve()) if text and "://" not in text else text
    return {
        "path": path,
        "id": dataset_id(ds),
        "num_episodes": len(ds.episodes),
        "num_frames": int(getattr(ds, "num_frames", -1)),
    }


def dataset_id(ds: DatasetLike) -> str | None:
    """A fingerprint of the committed content: creation stamp, seed, episode checksums.

    Stable when a dataset is moved or copied; changes when episodes are added. ``None``
    for sources without the reader's metadata.
    """
    meta = getattr(ds, "meta", None)
    if not isinstance(meta, dict) or "created" not in meta:
        return None
    episodes = [
        [str(getattr(e, "shard", "")), int(getattr(e, "length", 0)), int(getattr(e, "checksum", 0))]
        for e in ds.episodes
    ]
    blob = json.dumps([meta["created"], meta.get("seed"), episodes], sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def same_source(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two :func:`describe_source` records name the same dataset (path or id)."""
    return a.get("path") == b.get("path") or (
        a.get("id") is not None and a.get("id") == b.get("id")
    )


def episode_indices(ds: DatasetLike) -> list[int]:
    return sorted(int(e.index) for e in ds.episodes)


def split_episodes(
    episodes: Sequence[int], val_fraction: float, seed: int
) -> tuple[list[int], list[int]]:
    """Seeded split of episode indices into (train, val); val holds ``ceil(f·n)`` >= 1."""
    if len(episodes) < 2:
        raise DatasetError(
            f"need at least 2 committed episodes to hold one out, found {len(episodes)}"
        )
    n_val = min(len(episodes) - 1, max(1, math.ceil(val_fraction * len(episodes))))
    order = np.random.default_rng(seed).permutation(len(episodes))
    val = sorted(int(episodes[i]) for i in order[:n_val])
    train = sorted(int(episodes[i]) for i in order[n_val:])
    return train, val


def mix_seed(*parts: int) -> int:
    """A 63-bit seed from integers (seed, step, …), stable across runs and platforms."""
    state = np.random.SeedSequence(list(parts)).generate_state(2, np.uint32)
    return int(state.view(np.uint64)[0]) >> 1


class StepBatches(Sampler[list[int]]):
    """Batches of indices for steps ``start .. steps-1``: epoch-wise seeded permutations.

    Step ``s`` belongs to epoch ``s // (n // batch)``; its batch is a slice of that epoch's
    permutation of ``range(n)`` (the remainder of each epoch is dropped).
    """

    def __init__(self, n: int, batch_size: int, seed: int, start: int, steps: int) -> None:
        if n < batch_size:
            raise DatasetError(
                f"training split holds {n} samples, fewer than batch size {batch_size}"
            )
        self.n, self.batch_size, self.seed = n, batch_size, seed
        self.start, self.steps = start, steps
        self.per_epoch = n // batch_size

    def __len__(self) -> int:
        return max(0, self.steps - self.start)

    def __iter__(self) -> Iterator[list[int]]:
        epoch, perm = -1, torch.empty(0, dtype=torch.int64)
        for step in range(self.start, self.steps):
            e, k = divmod(step, self.per_epoch)
            if e != epoch:
                epoch = e
                gen = torch.Generator().manual_seed(mix_seed(self.seed, e))
                perm = torch.randperm(self.n, generator=gen)
            yield perm[k * self.batch_size : (k + 1) * self.batch_size].tolist()


def evenly_spaced(n: int, count: int) -> list[int]:
    """``count`` indices spread over ``range(n)`` (all of them when ``count >= n``)."""
    if count >= n:
        return list(range(n))
    return np.linspace(0, n - 1, count).round().astype(int).tolist()  # type: ignore[no-any-return]


class InMemoryDataset(Dataset[dict[str, Tensor]]):
    """Every item of ``source`` stacked into tensors once; items are slices of them."""

    def __init__(self, source: Dataset[Any], *, batch_size: int = 64) -> None:
        n = len(source)  # type: ignore[arg-type]
        if n == 0:
            raise DatasetError("dataset selection is empty")
        parts: dict[str, list[Tensor]] = {}
        loader = DataLoader(
            source, batch_size=batch_size, shuffle=False, num_workers=0, collate_fn=collate
        )
        for items in loader:
            for key, value in items.items():
                parts.setdefault(key, []).append(torch.as_tensor(value))
        self.tensors = {k: torch.cat(v) for k, v in parts.items()}
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, Tensor]:
        return {k: v[i] for k, v in self.tensors.items()}

    def __getitems__(self, indices: Sequence[int]) -> ItemBatch:
        idx = torch.as_tensor(list(indices), dtype=torch.int64)
        return ItemBatch({k: v[idx] for k, v in self.tensors.items()})


def make_loader(
    dataset: Dataset[Any], sampler: Sampler[list[int]], workers: int
) -> DataLoader[Any]:
    """A DataLoader over ``sampler``'s batches; workers > 0 prefetch in separate processes.

    A dataset with ``__getitems__`` (the reader's ``LevelDataset``, :class:`InMemoryDataset`)
    serves each batch in one call (one slab read per shard and array); :func:`collate`
    keeps images uint8, and memory is pinned when CUDA exists so that the copy to the GPU
    is asynchronous and :func:`scale_images` runs there.
    """
    from graspsrl.datasets.torchdata import worker_options

    return DataLoader(
        dataset,
        batch_sampler=sampler,
        num_workers=workers,
        collate_fn=collate,
        pin_memory=torch.cuda.is_available(),
        **worker_options(workers),
    )


def load_all(dataset: Dataset[Any], indices: Sequence[int], batch_size: int) -> Iterator[SRLBatch]:
    """Batches of ``dataset[indices]`` in order, as :class:`SRLBatch`."""
    chunks = [list(indices[i : i + batch_size]) for i in range(0, len(indices), batch_size)]
    for items in DataLoader(dataset, batch_sampler=chunks, num_workers=0, collate_fn=collate):
        yield to_batch(items)
