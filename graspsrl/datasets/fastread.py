"""Slab reads of a dataset's committed frames: one engine call per (shard, array, row set).

The reader's per-frame path (``GraspDataset.level``) costs one Zarr call per frame, and the
call, not the codec, is the price (an L3 frame is ~17 KB on disk). :class:`SlabReader` reads
*sets of rows* instead — an episode slab, every committed row of a shard, the rows of a
random batch that fall in one shard — with a single engine call, which decodes the chunks
concurrently.

Engines (picked by measurement, ``bench/datapath.py``; identical bytes, tested):

- ``tensorstore``: Google's TensorStore on the Zarr v3 arrays. Fastest measured here on
  both slabs and random rows; it reads local directories (its ``file`` kvstore) and
  ``http(s)://`` datasets (its read-only ``http`` kvstore: Range requests, no listings), so
  it is the default for both. It does not see fsspec's other URL kinds (``s3://`` with
  ``storage_options``, zip packs, ``hf://``).
- ``zarrs``: zarr-python with the ``zarrs`` Rust codec pipeline, on any store zarr-python
  opens (the pipeline itself falls back to Zarr's for stores it cannot drive).
- ``zarr``: zarr-python as is (fsspec URLs, zip packs): the fallback.

``engine="auto"`` takes ``tensorstore`` for a local directory or an HTTP(S) URL and ``zarr``
for anything else; :attr:`SlabReader.note` names the engine (and why, on a fallback), and
``graspsrl inspect`` prints it.

Only committed rows are ever requested: episode ``k``'s frames are rows
``slot·S .. slot·S + length`` of its shard (the L3 arrays are pre-allocated far beyond),
see :func:`committed_rows`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from graspsrl.datasets.schema import EpisodeRecord
from graspsrl.errors import ConfigError, DatasetError


class Readable(Protocol):
    """What a :class:`SlabReader` reads: a :class:`graspsrl.datasets.reader.GraspDataset`,
    named by its shape so that this module never imports the reader (which imports it)."""

    url: str
    episodes: list[EpisodeRecord]
    root: Any
    _shards: dict[str, Any]

    @property
    def slot_frames(self) -> int: ...


ENGINES = ("auto", "tensorstore", "zarrs", "zarr")
FORK_NOTE = "zarr-python (fallback: TensorStore cannot run in a process forked after it ran)"

_tensorstore_pid: int | None = None
"""The process that started TensorStore's threads (set by the first reader that uses it).
TensorStore aborts a process forked after that ("fork() use detected"), so a reader made in
such a child (a DataLoader worker under the ``fork`` start method) reads with zarr-python,
which resets its own event loop after a fork."""


def forked_after_tensorstore() -> bool:
    """Whether this process is a fork of one that ran TensorStore (which cannot run here)."""
    import os

    return _tensorstore_pid is not None and _tensorstore_pid != os.getpid()


SMALL = ("state", "action", "reward", "done", "truth/gripper_pose", "truth/target_pose")
"""The per-frame vectors a torch item carries, read once per shard."""


def local_root(url: str) -> Path | None:
    """The directory of a local dataset (a path or ``file://`` URL), None for anything else."""
    text = url[len("file://") :] if url.startswith("file://") else url
    if "://" in text:
        return None
    p = Path(text)
    return p if p.is_dir() else None


def tensorstore_kvstore(url: str, path: str) -> dict[str, str] | None:
    """TensorStore's kvstore spec for ``path`` (a folder) inside the dataset at ``url``:
    ``file`` for a local directory, ``http`` for an ``http(s)://`` URL; None for a URL kind
    TensorStore does not read here."""
    from graspsrl.datasets.store import storage_options

    root = local_root(url)
    if root is not None:
        return {"driver": "file", "path": str(root.resolve() / path) + "/"}
    if url.startswith(("http://", "https://")) and not storage_options(url):
        # fsspec options (headers, auth) would not reach TensorStore: zarr-python serves those
        return {"driver": "http", "base_url": f"{url.rstrip('/')}/{path}/"}
    return None


def pick_engine(url: str, engine: str = "auto") -> tuple[str, str]:
    """(engine, note) for a dataset at ``url``; refuses unknown or unusable engines."""
    if engine not in ENGINES:
        raise ConfigError(f"unknown read engine {engine!r}; known: {', '.join(ENGINES)}")
    readable = tensorstore_kvstore(url, "") is not None
    if engine in ("auto", "tensorstore") and forked_after_tensorstore():
        return "zarr", FORK_NOTE
    if engine == "auto":
        if readable and _has("tensorstore"):
            return "tensorstore", "tensorstore"
        why = "reads local directories and plain HTTP(S) URLs" if not readable else "not installed"
        return "zarr", f"zarr-python (fallback: tensorstore {why})"
    if engine == "tensorstore" and not readable:
        raise ConfigError(
            f"engine tensorstore reads local directories and http(s):// URLs, not {url}"
        )
    if engine in ("tensorstore", "zarrs") and not _has(engine):
        raise ConfigError(f"engine {engine} needs the {engine!r} package (pip install {engine})")
    return engine, engine


def _gather_slices(arr: Any, spans: list[tuple[int, int]]) -> list[np.ndarray]:
    """``[arr[lo:hi] for lo, hi in spans]`` for a zarr-python array, the reads concurrent
    (``asyncio.gather`` on zarr's own loop: latency-bound stores, S3 and HTTP, gain most)."""
    import asyncio

    from zarr.core.sync import sync

    aa = arr.async_array

    async def read_all() -> list[Any]:
        return await asyncio.gather(*(aa.getitem(slice(lo, hi)) for lo, hi in spans))

    return [np.asarray(x) for x in sync(read_all())]


def _has(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def committed_rows(ds: Readable, episodes: Iterable[EpisodeRecord]) -> np.ndarray:
    """Shard rows (int64) of the episodes' committed frames, in the given order."""
    s = ds.slot_frames
    parts = [ep.slot * s + np.arange(ep.length + 1, dtype=np.int64) for ep in episodes]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


class SlabReader:
    """Reads row sets of one dataset's arrays; one instance per process (not picklable)."""

    def __init__(self, ds: Readable, engine: str = "auto", threads: int | None = None) -> None:
        """``threads``: TensorStore's decode threads (its ``data_copy_concurrency``; default
        one per core). Several reader processes on one machine should split the cores."""
        self.ds = ds
        self.engine, self.note = pick_engine(ds.url, engine)
        self.threads = threads
        self._ctx: Any = None
        self._arrays: dict[tuple[str, str], Any] = {}
        self._small: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}

    # -- opening ----------------------------------------------------------------------
    def _array(self, shard: str, name: str) -> Any:
        key = (shard, name)
        if key not in self._arrays:
            self._arrays[key] = self._open(shard, name)
        return self._arrays[key]

    def _context(self) -> Any:
        """One TensorStore context per reader: its thread pools and cache are shared by
        every array it opens."""
        import os

        import tensorstore as ts

        global _tensorstore_pid
        if _tensorstore_pid is None:
            _tensorstore_pid = os.getpid()
        if self._ctx is None:
            spec = (
                {} if self.threads is None else {"data_copy_concurrency": {"limit": self.threads}}
            )
            self._ctx = ts.Context(spec)
        return self._ctx

    def _open(self, shard: str, name: str) -> Any:
        from graspsrl.datasets import schema

        path = f"{schema.SHARDS}/{shard}/{name}"
        try:
            if self.engine == "tensorstore":
                import tensorstore as ts

                spec: dict[str, Any] = {
                    "driver": "zarr3",
                    "kvstore": tensorstore_kvstore(self.ds.url, path),
                }
                if path in getattr(self.ds.root.store, "checksummed", ()):
                    spec["fill_missing_data_reads"] = False  # 1.5: a missing chunk is damage
                return ts.open(spec, read=True, open=True, context=self._context()).result()
            if self.engine == "zarrs":
                import zarr

                with zarr.config.set({"codec_pipeline.path": "zarrs.ZarrsCodecPipeline"}):
                    return zarr.open_array(self.ds.root.store, path=path, mode="r")
            return self.ds._shards[shard][name]
        except KeyError:
            raise DatasetError(f"shard {shard} has no array {name!r}") from None
        except Exception as exc:  # noqa: BLE001 - missing array or metadata: one line
            raise DatasetError(f"cannot open {shard}/{name} ({type(exc).__name__})") from None

    # -- reading ----------------------------------------------------------------------
    def rows(self, shard: str, name: str, rows: np.ndarray | Sequence[int]) -> np.ndarray:
        """``array[rows]`` (rows of the shard, any order, repeats allowed) in one call."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            arr = self._array(shard, name)
            shape = tuple(arr.shape[1:])
            return np.zeros((0, *shape), dtype=_dtype(arr))
        lo, hi = int(rows.min()), int(rows.max()) + 1
        contiguous = hi - lo == rows.size and bool(np.all(np.diff(rows) == 1))
        arr = self._array(shard, name)
        try:
            if self.engine == "tensorstore":
                sel = arr[lo:hi] if contiguous else arr[rows]
                return np.asarray(sel.read().result())
            if contiguous:
                return np.asarray(arr[lo:hi])
            # zarr-python: one slice per run of consecutive rows, all awaited together on
            # zarr's event loop (its orthogonal selection on these sharded arrays measured
            # 93 frames/s on random rows, sequential slices ~500, gathered ones ~650-1,000)
            uniq, inverse = np.unique(rows, return_inverse=True)
            runs = np.split(uniq, np.flatnonzero(np.diff(uniq) != 1) + 1)
            parts = _gather_slices(arr, [(int(r[0]), int(r[-1]) + 1) for r in runs])
            return np.concatenate(parts)[inverse]
        except Exception as exc:  # noqa: BLE001 - a damaged chunk: one line
            raise DatasetError(
                f"corrupt data in {shard}/{name}: {type(exc).__name__}; run `graspsrl validate`"
            ) from None

    def episode(self, ep: EpisodeRecord, name: str) -> np.ndarray:
        """The episode's ``length + 1`` committed rows of ``name`` (one contiguous slab)."""
        lo = ep.slot * self.ds.slot_frames
        return self.rows(ep.shard, name, np.arange(lo, lo + ep.length + 1))

    def small(self, shard: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(committed rows, {name: values at those rows}) of the shard's per-frame vectors,
        read once per shard and kept (a few dozen bytes per frame)."""
        if shard not in self._small:
            eps = [e for e in self.ds.episodes if e.shard == shard]
            rows = committed_rows(self.ds, eps)
            self._small[shard] = (rows, {n: self.rows(shard, n, rows) for n in SMALL})
        return self._small[shard]

    def small_at(self, shard: str, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The per-frame vectors at (committed) shard ``rows``."""
        have, values = self.small(shard)
        pos = np.searchsorted(have, rows)
        if np.any(pos >= have.size) or np.any(have[np.minimum(pos, have.size - 1)] != rows):
            raise DatasetError(f"rows outside the committed frames of shard {shard}")
        return {n: v[pos] for n, v in values.items()}


def _dtype(arr: Any) -> np.dtype[Any]:
    dt = arr.dtype
    return np.dtype(dt.numpy_dtype if hasattr(dt, "numpy_dtype") else dt)
