"""Crash-safe writing of a graspsrl dataset: one :class:`ShardWriter` per worker.

The layout and the commit protocol are drawn in :mod:`graspsrl.datasets.schema`. A writer
owns one shard group; it appends whole episodes (:class:`EpisodeData`) and makes each one
visible with a single atomic attrs write after its frames and table row are on disk.

**On an object store** (``s3://…`` through Zarr's fsspec store) the same order is safe,
without rename and without read-after-write or listing guarantees, because:

- every object is written whole by one PUT, which S3-compatible stores make atomic: a
  reader sees the old object or the new one, never a torn one;
- each object has exactly one writer: the driver writes the root ``zarr.json`` (config,
  shard manifest), worker k writes only ``shards/wKKK/…``;
- an episode's frame objects (one Zarr shard per episode slot) and its table rows are
  PUT *before* the shard's ``zarr.json``, whose ``committed`` count is the commit; a
  reader trusts only committed slots, so frames of an uncommitted episode are invisible;
- the writer never reads back what it wrote: the episode table is kept in memory and
  written as whole chunks (no read-modify-write that a stale read could undo), and the
  byte counts come from the bytes it encoded;
- nothing is found by listing: readers take the shard names from the root manifest and
  every key from the Zarr metadata, so an eventually consistent LIST cannot hide or
  invent an episode. A root is created shards-group first, root ``zarr.json`` last.

A kill between two PUTs leaves objects of an uncommitted slot, which the next writer of
that shard overwrites (``--resume``).
"""

from __future__ import annotations

import json
import os
import shutil
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import zarr
from zarr.codecs import BloscCodec, Crc32cCodec

from graspsrl.core.lock import check_fence
from graspsrl.datasets import schema, store
from graspsrl.errors import DatasetError

if TYPE_CHECKING:
    from zarr.core.array_spec import ArrayConfigParams

_GROW_SLOTS = 64  # capacity grows by this many episode slots (one metadata write each time)


@dataclass
class EpisodeData:
    """One finished episode of L steps, as the collector hands it to a writer.

    Frame arrays have L+1 rows (x_0..x_L); step arrays have L rows.
    """

    rgb: np.ndarray  # (L+1, H, W, 3) uint8
    mask: np.ndarray  # (L+1, H, W) int16
    state: np.ndarray  # (L+1, 2) float32
    action: np.ndarray  # (L, 6) float32
    reward: np.ndarray  # (L,) float32
    done: np.ndarray  # (L,) bool
    target: int
    gripper_pose: np.ndarray  # (L+1, 4) float32
    target_pose: np.ndarray  # (L+1, 7) float32
    grasped: np.ndarray  # (L+1,) bool
    success: bool
    objects: tuple[int, ...]
    seed: int
    held_id: np.ndarray | None = None  # (L+1,) int32 body the pads hold, -1 none (None: all -1)
    policy: int = 0  # index into the dataset's meta["policies"]: who played it (format 1.3)
    terminated: np.ndarray | None = None
    """(L,) bool: the step ended the episode in a terminal state (stop, success, collision);
    None: derived from the actions and the success (:func:`schema.derive_terminated`)."""

    @property
    def length(self) -> int:
        return int(self.action.shape[0])

    def terminated_steps(self, max_steps: int) -> np.ndarray:
        """(L,) bool: ``terminated`` as given, or (None) True on the last step exactly when
        :func:`schema.derive_terminated` finds a terminal end in an episode of a world of
        ``max_steps`` steps."""
        if self.terminated is not None:
            term = np.asarray(self.terminated, bool).reshape(-1)
            if term.shape != (self.length,) or bool(np.any(term & ~np.asarray(self.done))):
                raise DatasetError("terminated must be (L,) bool and True only where done is")
            return term
        term = np.zeros(self.length, bool)
        if self.length and bool(self.done[-1]):
            end, _ = schema.derive_terminated(self.action, self.success, self.length, max_steps)
            term[-1] = end
        return term

    def frames(self, slot_frames: int) -> dict[str, np.ndarray]:
        """Per-array buffers of exactly ``slot_frames`` rows (zero padded past frame L)."""
        n = self.length + 1
        if n > slot_frames:
            raise DatasetError(f"episode of {self.length} steps exceeds the slot of {slot_frames}")
        step_pad = np.zeros((1, 6), np.float32)
        term = self.terminated_steps(slot_frames - 1)  # a slot holds max_steps + 1 frames
        rows = {
            "rgb": self.rgb,
            "mask": self.mask,
            "state": self.state,
            "action": np.concatenate([self.action, step_pad]),
            "reward": np.concatenate([self.reward, np.zeros(1, np.float32)]),
            "done": np.concatenate([self.done, np.ones(1, bool)]),
            "terminated": np.concatenate([term, term[-1:] if self.length else np.ones(1, bool)]),
            "target": np.full(n, self.target, np.int32),
            "truth/gripper_pose": self.gripper_pose,
            "truth/target_pose": self.target_pose,
            "truth/grasped": self.grasped,
            "truth/held_id": (
                np.full(n, -1, np.int32)
                if self.held_id is None
                else np.asarray(self.held_id, np.int32)
            ),
        }
        out = {}
        for name, arr in rows.items():
            buf = np.zeros((slot_frames, *arr.shape[1:]), dtype=arr.dtype)
            buf[:n] = arr
            out[name] = buf
        return out


def episode_checksum(frames: dict[str, np.ndarray], n: int) -> int:
    """CRC32 over the first ``n`` rows of rgb, mask, action and reward (detects silent loss)."""
    crc = 0
    for name in ("rgb", "mask", "action", "reward"):
        crc = zlib.crc32(np.ascontiguousarray(frames[name][:n]).tobytes(), crc)
    return crc


ALL_CHUNKS: ArrayConfigParams = {"write_empty_chunks": True}
"""Runtime array config (``Array.with_config``, not stored) of every writer since format
1.5: every chunk of a written slot is stored, empty ones too, so a missing chunk object is
damage, never "all fill value" (see :mod:`~graspsrl.datasets.safety`)."""


def checked(codec: Any) -> tuple[Any, Any]:
    """``codec`` then zarr v3's ``crc32c``: each stored chunk carries its checksum (1.5)."""
    return (codec, Crc32cCodec())


def compressor(name: str, clevel: int) -> BloscCodec:
    """Lossless blosc for frame arrays; byte shuffle helps the int16 mask, not uint8 rgb."""
    if name == "rgb":
        return BloscCodec(cname="zstd", clevel=clevel, shuffle="noshuffle")
    return BloscCodec(cname="zstd", clevel=clevel, shuffle="shuffle")


def is_dataset(path: str | Path) -> bool:
    """Whether ``path`` (a directory or URL) holds a graspsrl dataset root."""
    if store.is_url(path):
        fs, root = store.filesystem(str(path))
        try:
            text = fs.cat_file(f"{root.rstrip('/')}/zarr.json")
        except FileNotFoundError:
            return False
        except Exception as exc:  # noqa: BLE001 - unreachable store: one line
            raise DatasetError(f"cannot reach {path}: {type(exc).__name__}: {exc}") from None
    else:
        meta = store.local_path(path) / "zarr.json"
        if not meta.is_file():
            return False
        try:
            text = meta.read_bytes()
        except OSError:
            return False
    try:
        return schema.META_KEY in json.loads(text).get("attributes", {})
    except ValueError:
        return False


def create_dataset(path: str | Path, meta: dict[str, Any], *, overwrite: bool = False) -> None:
    """Create the root group with ``attrs["graspsrl"] = meta``.

    An existing path is refused unless ``overwrite`` (and even then only an existing
    graspsrl dataset or an empty directory is removed).
    """
    if store.is_url(path):
        _create_remote(str(path), meta, overwrite=overwrite)
        return
    p = store.local_path(path)
    if p.exists():
        if not overwrite:
            raise DatasetError(f"{p} already exists; pass --resume to continue it or --overwrite")
        if p.is_dir() and (is_dataset(p) or not any(p.iterdir())):
            shutil.rmtree(p)
        else:
            raise DatasetError(f"refusing to overwrite {p}: it is not a graspsrl dataset")
    # Build the root beside its final place and rename it in: a kill leaves no half root.
    tmp = p.with_name(f".{p.name}.creating-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    root = zarr.open_group(zarr.storage.LocalStore(str(tmp)), mode="w-", zarr_format=3)
    root.create_group(schema.SHARDS)
    root.attrs[schema.META_KEY] = meta
    os.replace(tmp, p)


def _create_remote(url: str, meta: dict[str, Any], *, overwrite: bool) -> None:
    """``create_dataset`` on an object store: no rename, so the root ``zarr.json`` (with the
    graspsrl attrs) is the last object written and a half-created root is no dataset."""
    if store.exists(url):
        if not overwrite:
            raise DatasetError(f"{url} already exists; pass --resume to continue it or --overwrite")
        if not is_dataset(url) and store.exists(url, "zarr.json"):
            raise DatasetError(f"refusing to overwrite {url}: it is not a graspsrl dataset")
        store.remove_tree(url)
    zarr.create_group(store.open_store(url), path=schema.SHARDS, zarr_format=3)
    # The root's Zarr v3 group document, PUT whole: zarr's own create_group would first
    # write an attribute-less root, which a kill could leave behind.
    doc = {"zarr_format": 3, "node_type": "group", "attributes": {schema.META_KEY: meta}}
    store.write_bytes(url, "zarr.json", json.dumps(doc).encode())


def name_shards(path: str | Path, names: list[str]) -> None:
    """Add ``names`` to the root's shard manifest (and any group already on disk).

    Only a driver calls this, before it starts the writers of those shards: the root attrs
    have one writer, each shard's record has its own. A named shard that was never created
    (its writer died first) is skipped by readers.
    """
    root = zarr.open_group(store.open_store(path), mode="r+")
    meta = schema.attrs(root, schema.META_KEY)
    shards = root[schema.SHARDS]
    assert isinstance(shards, zarr.Group)
    have = set(meta.get(schema.MANIFEST) or ()) | {k for k, _ in shards.groups()}
    want = sorted(have | set(names))
    if meta.get(schema.MANIFEST) != want:
        meta[schema.MANIFEST] = want
        root.attrs[schema.META_KEY] = meta


class ShardWriter:
    """Appends committed episodes to ``shards/wKKK`` of a dataset (directory or URL).

    ``ShardWriter(path, worker=k, ...)`` creates the group (first use) or reopens it and
    continues after its last committed episode; rows past it (a killed run) are overwritten.
    ``fence`` (:attr:`graspsrl.core.lock.Lock.fence`) is checked before each commit write.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        worker: int,
        height: int,
        width: int,
        slot_frames: int,
        max_objects: int,
        clevel: int = 5,
        seed: int = 0,
        fence: dict[str, Any] | None = None,
    ) -> None:
        self.slot_frames = slot_frames
        self.fence = fence  # the writer lock's token, checked before each commit
        self.max_objects = max_objects
        self.path = str(path)
        root = zarr.open_group(store.open_store(path), mode="r+")
        shards = root[schema.SHARDS]
        assert isinstance(shards, zarr.Group)
        name = schema.shard_name(worker)
        if name in shards and schema.SHARD_KEY not in shards[name].attrs:
            # A writer killed while creating its group (attrs are written last): start over.
            del shards[name]
        if name in shards:
            group = shards[name]
            assert isinstance(group, zarr.Group)
            self.group = group
            info = schema.attrs(group, schema.SHARD_KEY)
            if info["slot_frames"] != slot_frames:
                raise DatasetError(f"shard {name} was written with another slot size")
            self.committed = int(info["committed"])
        else:
            self.group = shards.create_group(name)
            self._create_arrays(height, width, clevel)
            self.committed = 0
            self.group.attrs[schema.SHARD_KEY] = {
                "worker": worker,
                "seed": seed,
                "committed": 0,
                "slot_frames": slot_frames,
                "bytes": {k: 0 for k in schema.ALL_FRAME_ARRAYS},
            }
        self.name = name
        self._arrays: dict[str, Any] = {}
        missing: list[str] = []
        for k in schema.ALL_FRAME_ARRAYS:  # one metadata read an array (a store round trip)
            try:
                self._arrays[k] = schema.array(self.group, k).with_config(ALL_CHUNKS)
            except KeyError:
                missing.append(k)
        if missing:
            raise DatasetError(
                f"shard {name} predates format {schema.FORMAT} (no {', '.join(missing)}); "
                "collect into a new dataset to add episodes"
            )
        columns = [*schema.EPISODE_FIELDS, "objects"]
        columns += [k for k in schema.EPISODE_ADDED_IN if f"episodes/{k}" in self.group]
        self._table = {
            k: schema.array(self.group, f"episodes/{k}").with_config(ALL_CHUNKS) for k in columns
        }
        info = schema.attrs(self.group, schema.SHARD_KEY)
        self._bytes = info.get("bytes") or self._slot_bytes(range(self.committed))
        # The episode table, held here and written as whole chunks: never read back.
        self._rows = {k: np.asarray(t[:]) for k, t in self._table.items()}

    def _slot_bytes(self, slots: range) -> dict[str, int]:
        """Bytes in the store of the frame arrays' objects of ``slots`` (absent: 0)."""
        out = {}
        for name, arr in self._arrays.items():
            out[name] = sum(store.object_size(self.path, schema.slot_key(arr, e)) for e in slots)
        return out

    def _create_arrays(self, height: int, width: int, clevel: int) -> None:
        s = self.slot_frames
        cap = _GROW_SLOTS
        for name, (dtype, shape, dims) in schema.frame_layout(height, width).items():
            big = len(shape) >= 2
            self.group.create_array(
                name,
                shape=(cap * s, *shape),
                dtype=dtype,
                chunks=(1, *shape) if big else (s, *shape),
                shards=(s, *shape) if big else None,
                compressors=checked(
                    compressor(name, clevel) if big else BloscCodec(cname="zstd", clevel=3)
                ),
                fill_value=0,
                dimension_names=dims,
            )
        table = {
            "length": "int32",
            "success": "bool",
            "target": "int32",
            "seed": "uint32",
            "checksum": "uint32",
            "policy": "int16",
        }
        for name, dtype in table.items():
            self.group.create_array(
                f"episodes/{name}",
                shape=(cap,),
                dtype=dtype,
                chunks=(256,),
                compressors=checked(BloscCodec(cname="zstd", clevel=3)),
                fill_value=0,
                dimension_names=("episode",),
            )
        self.group.create_array(
            "episodes/objects",
            shape=(cap, self.max_objects),
            dtype="int16",
            chunks=(256, self.max_objects),
            compressors=checked(BloscCodec(cname="zstd", clevel=3)),
            fill_value=-1,
            dimension_names=("episode", "object"),
        )

    def _ensure_capacity(self, slots: int) -> None:
        """Grow every array to hold ``slots`` episodes (each array checked: a writer killed
        between two resizes leaves them unequal)."""
        rows = slots * self.slot_frames
        if all(a.shape[0] >= rows for a in self._arrays.values()) and all(
            t.shape[0] >= slots for t in self._table.values()
        ):
            return
        new_slots = (slots // _GROW_SLOTS + 1) * _GROW_SLOTS
        for a in self._arrays.values():
            if a.shape[0] < new_slots * self.slot_frames:
                a.resize((new_slots * self.slot_frames, *a.shape[1:]))
        for name, t in self._table.items():
            if t.shape[0] < new_slots:
                t.resize((new_slots, *t.shape[1:]))
                old = self._rows[name]
                grown = np.full((new_slots, *old.shape[1:]), t.fill_value, dtype=old.dtype)
                grown[: old.shape[0]] = old
                self._rows[name] = grown

    def append(self, episode: EpisodeData) -> int:
        """Write ``episode`` and commit it; returns its index within this shard."""
        e = self.committed
        self._ensure_capacity(e + 1)
        frames = episode.frames(self.slot_frames)
        lo, hi = e * self.slot_frames, (e + 1) * self.slot_frames
        for name, buf in frames.items():  # whole shards / whole chunks: no read-modify-write
            self._arrays[name][lo:hi] = buf
        objects = np.full(self.max_objects, -1, np.int16)
        objs = np.asarray(episode.objects[: self.max_objects], np.int16)
        objects[: objs.size] = objs
        row = {
            "length": episode.length,
            "success": bool(episode.success),
            "target": int(episode.target),
            "seed": int(episode.seed) & 0xFFFFFFFF,
            "checksum": episode_checksum(frames, episode.length + 1),
            "policy": int(episode.policy),
        }
        self._rows["objects"][e] = objects
        for name, value in row.items():
            if name in self._rows:  # (a shard from before 1.3 has no policy column)
                self._rows[name][e] = value
        for name, t in self._table.items():  # the row's whole chunk, from memory
            chunk = int(t.chunks[0])
            lo_c = (e // chunk) * chunk
            hi_c = min(lo_c + chunk, t.shape[0])
            t[lo_c:hi_c] = self._rows[name][lo_c:hi_c]
        self.committed = e + 1
        added = self._slot_bytes(range(e, e + 1))
        self._bytes = {k: int(self._bytes.get(k, 0)) + v for k, v in added.items()}
        info = schema.attrs(self.group, schema.SHARD_KEY)
        info["committed"] = self.committed
        info["bytes"] = self._bytes
        check_fence(self.fence)  # a writer that lost its lock commits nothing
        self.group.attrs[schema.SHARD_KEY] = info  # the commit record: one atomic file write
        return e
