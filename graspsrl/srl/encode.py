"""``graspsrl srl encode RUN DATASET``: cache a frozen encoder's latents of every frame.

Probes, kNN metrics and the RL replay prefill need ``z = encoder(levels/Lk)`` of stored
frames: 256 floats instead of a 192 KB level tensor. :func:`encode` computes them once,
slab by slab (one read per episode through the fast reader), and writes them as a
level-like array beside the levels::

    shards/<shard>/latents/<run id>     (N, 256) float32, one chunk per episode slot
        attrs["graspsrl_latents"] = {run_id, run, model, level, step, network, config,
                                     episodes (done, a prefix of the committed), dim}

Rows are the shard's frame rows (the same slots as ``rgb`` and ``levels/Lk``); only
committed frames are written and read. ``<run id>`` is :func:`run_id`: a digest of the
run's checkpoint, so a run trained further gets new latents, never stale ones.

A dataset that cannot be written (HTTP, a zip pack, a read-only directory) gets a local
*side store* instead: ``$GRASPSRL_CACHE`` (default ``~/.cache/graspsrl``) ``/latents/<dataset
id>/``, a Zarr group with the same ``shards/...`` layout, keyed by ``GraspDataset.id``.
:func:`find_latents` looks in the dataset first, then in the side store.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import zarr

from graspsrl.core.lock import writer_locked
from graspsrl.errors import ArtifactError, DatasetError

LATENTS = "latents"
LATENT_KEY = "graspsrl_latents"


def run_id(run: str | Path) -> str:
    """16 hex digits of the sha256 of the run's checkpoint (changes when it trains on)."""
    from graspsrl.srl.checkpoint import CHECKPOINT_FILE

    path = Path(run) / CHECKPOINT_FILE
    if not path.is_file():
        raise ArtifactError(f"{run} is not an SRL run (no {CHECKPOINT_FILE})")
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def side_store(ds: Any) -> Path:
    """The local side store of a dataset that cannot be written (keyed by its id)."""
    base = Path(os.environ.get("GRASPSRL_CACHE", Path.home() / ".cache" / "graspsrl"))
    return base / LATENTS / str(ds.id)


def _writable_root(ds: Any) -> Path:
    from graspsrl.datasets.fastread import local_root

    root = local_root(str(ds.url))
    if root is not None and os.access(root, os.W_OK):
        return root
    return side_store(ds)


def _open_group(path: Path, mode: str) -> zarr.Group:
    return zarr.open_group(zarr.storage.LocalStore(str(path)), mode=mode, zarr_format=3)  # type: ignore[arg-type]


@dataclass(frozen=True)
class EncodeResult:
    run_id: str
    store: str
    """Where the latents went: the dataset's directory or its side store."""
    frames: int
    """Frames encoded by this call (0 when every committed frame was cached already)."""


@writer_locked("data")
def encode(
    run: str | Path,
    data: str | Path | Any,
    *,
    batch_size: int = 256,
    device: str = "cpu",
    engine: str = "auto",
    on_episode: Callable[[int, int], None] | None = None,
) -> EncodeResult:
    """Write ``latents/<run id>`` for every committed frame of ``data`` (idempotent);
    ``on_episode(done, total)`` after each episode (those already encoded count as done)."""
    from graspsrl.datasets.fastread import SlabReader
    from graspsrl.datasets.reader import GraspDataset
    from graspsrl.srl.checkpoint import load_encoder, read_run_info
    from graspsrl.srl.data import open_source

    src = open_source(data)
    if not isinstance(src, GraspDataset):
        raise DatasetError(f"srl encode needs a stored dataset, not a {type(src).__name__}")
    ds = src
    info = read_run_info(run)
    level = info.config.level
    ds._require_level(level)
    rid = run_id(run)
    record = {
        "run_id": rid,
        "run": str(Path(run).resolve()),
        "model": info.config.model,
        "level": level,
        "network": info.config.network,
        "config": {k: _jsonable(v) for k, v in vars(info.config).items()},
        "dim": 256,
    }
    encoder = load_encoder(run, device=device)
    reader = SlabReader(ds, engine)
    target = _writable_root(ds)
    root = _open_group(target, "a")
    if target == side_store(ds) and "graspsrl_side_store" not in root.attrs:
        root.attrs["graspsrl_side_store"] = {"dataset_id": ds.id, "url": str(ds.url)}
    s = ds.slot_frames
    frames = seen = 0
    for shard in ds.shards:
        eps = [e for e in ds.episodes if e.shard == shard]
        arr = _require_array(root, shard, rid, record, rows=len(eps) * s, slot=s)
        done = int(dict(arr.attrs[LATENT_KEY]).get("episodes", 0))  # type: ignore[arg-type]
        seen += min(done, len(eps))
        for ep in eps[done:]:
            x = reader.episode(ep, f"levels/{level}")  # (L+1, C, 128, 128) uint8
            z = _encode(encoder, x, batch_size, device)
            block = np.zeros((s, z.shape[1]), np.float32)
            block[: len(z)] = z
            arr[ep.slot * s : (ep.slot + 1) * s] = block  # one whole chunk per slot
            meta = dict(arr.attrs[LATENT_KEY])  # type: ignore[arg-type]
            meta["episodes"] = ep.slot + 1
            arr.attrs[LATENT_KEY] = meta
            frames += len(z)
            seen += 1
            if on_episode is not None:
                on_episode(seen, len(ds.episodes))
    return EncodeResult(rid, str(target), frames)


def _jsonable(v: Any) -> Any:
    return v if isinstance(v, str | int | float | bool | type(None)) else str(v)


def _encode(encoder: Any, x: np.ndarray, batch_size: int, device: str) -> np.ndarray:
    out = []
    with torch.no_grad():
        for lo in range(0, len(x), batch_size):
            batch = torch.from_numpy(np.ascontiguousarray(x[lo : lo + batch_size]))
            out.append(encoder(batch.to(device)).cpu().numpy().astype(np.float32, copy=False))
    return np.concatenate(out)


def _require_array(
    root: zarr.Group, shard: str, rid: str, record: dict[str, Any], *, rows: int, slot: int
) -> zarr.Array:
    from graspsrl.datasets import schema

    g = root.require_group(f"{schema.SHARDS}/{shard}/{LATENTS}")
    if rid in g:
        arr = g[rid]
        assert isinstance(arr, zarr.Array)
        if arr.shape[0] < rows:
            arr.resize((rows, arr.shape[1]))
        return arr
    arr = g.create_array(
        rid,
        shape=(max(rows, slot), int(record["dim"])),
        dtype="float32",
        chunks=(slot, int(record["dim"])),
        fill_value=0.0,
        dimension_names=("frame", "latent"),
    )
    arr.attrs[LATENT_KEY] = {**record, "episodes": 0}
    return arr


class Latents:
    """Cached latents of one run over a dataset: ``episode(ep)`` -> (L+1, 256) float32."""

    def __init__(self, ds: Any, root: zarr.Group, rid: str, where: str) -> None:
        self.ds, self.root, self.run_id, self.where = ds, root, rid, where

    def info(self, shard: str) -> dict[str, Any]:
        from graspsrl.datasets import schema

        arr = self.root[f"{schema.SHARDS}/{shard}/{LATENTS}/{self.run_id}"]
        return dict(arr.attrs[LATENT_KEY])  # type: ignore[arg-type]

    def episode(self, ep: Any) -> np.ndarray:
        from graspsrl.datasets import schema

        arr = self.root[f"{schema.SHARDS}/{ep.shard}/{LATENTS}/{self.run_id}"]
        lo = ep.slot * self.ds.slot_frames
        return np.asarray(arr[lo : lo + ep.length + 1])  # type: ignore[index]


def find_latents(ds: Any, run: str | Path, level: str | None = None) -> Latents | None:
    """The cached latents of ``run`` covering every committed episode of ``ds``, or None.

    Looks in the dataset, then in its side store; the arrays must carry the run's current
    :func:`run_id` (a retrained run never reads stale latents) and, when given, its level.
    """
    from graspsrl.datasets import schema
    from graspsrl.datasets.fastread import local_root

    rid = run_id(run)
    places = []
    local = local_root(str(ds.url))
    if local is not None:
        places.append((local, "dataset"))
    places.append((side_store(ds), "side store"))
    for path, where in places:
        if not (path / "zarr.json").is_file():
            continue
        try:
            root = _open_group(path, "r")
        except Exception:  # noqa: BLE001 - not a Zarr group: not a cache
            continue
        counts: dict[str, int] = {}
        for e in ds.episodes:
            counts[e.shard] = counts.get(e.shard, 0) + 1
        ok = True
        for shard, n in counts.items():
            try:
                arr = root[f"{schema.SHARDS}/{shard}/{LATENTS}/{rid}"]
                meta = dict(arr.attrs[LATENT_KEY])  # type: ignore[arg-type]
            except KeyError:
                ok = False
                break
            if meta.get("run_id") != rid or int(meta.get("episodes", 0) or 0) < n:  # type: ignore[arg-type]
                ok = False
                break
            if level is not None and meta.get("level") != level:
                raise DatasetError(
                    f"latents/{rid} of {ds.url} were made on {meta.get('level')}, not {level}"
                )
        if ok:
            return Latents(ds, root, rid, where)
    return None
