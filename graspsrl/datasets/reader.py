"""Reading a graspsrl dataset from a local path or any fsspec URL.

>>> ds = open_dataset("data/train")          # or "file:///abs/data/train", "memory://d"
>>> ds.episodes[0]                           # EpisodeRecord(index=0, shard='w000', start=0, ...)
>>> ds.frame(0)["rgb"].shape                 # (360, 360, 3)
>>> next(ds.transitions(level="L3")).obs.shape   # (12, 128, 128)

Only committed episodes are visible (see :mod:`graspsrl.datasets.schema`). Global frame
indices are compact: episode k's frames are ``start .. start + length`` in commit order,
shard by shard.
"""

from __future__ import annotations

import bisect
import logging
from collections.abc import Iterator, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import zarr

from graspsrl.datasets import schema
from graspsrl.datasets.schema import EpisodeRecord
from graspsrl.errors import DatasetError

_log = logging.getLogger("graspsrl")


class Transition(NamedTuple):
    """(x_t, s_t, a_t, r_t, x_{t+1}, s_{t+1}, done_t) of one step of one episode."""

    obs: np.ndarray  # (H,W,3) rgb, or (C,128,128) level tensor
    state: np.ndarray  # (2,)
    action: np.ndarray  # (6,)
    reward: float
    next_obs: np.ndarray
    next_state: np.ndarray
    done: bool
    episode: int


def _open_root(url: str | Path) -> zarr.Group:
    """The root group, through a :class:`~graspsrl.datasets.safety.CheckedStore` whose
    metadata was checked against the format before any array is read."""
    from graspsrl.datasets.safety import checked_store

    text = str(url)
    local: Path | None = None
    if "://" not in text and text.endswith(".zip") and Path(text).is_file():
        try:  # a one-file pack (graspsrl pack): read in place through Zarr's zip store
            store: Any = zarr.storage.ZipStore(text, mode="r", read_only=True)
            store._sync_open()
        except Exception as exc:  # noqa: BLE001 - not a zip: one line
            raise DatasetError(f"{text} is not a graspsrl pack ({type(exc).__name__})") from None
        from graspsrl.datasets.safety import check_pack_members

        check_pack_members(text, store._zf.infolist())
    elif "://" not in text:
        p = Path(text)
        if not p.exists():
            raise DatasetError(f"dataset not found: {p}")
        if not (p / "zarr.json").is_file():
            raise DatasetError(f"{p} is not a graspsrl dataset (no zarr.json)")
        store = zarr.storage.LocalStore(str(p), read_only=True)
        local = p
    else:
        from graspsrl.datasets.store import open_store

        store = open_store(text, read_only=True)
    store = checked_store(store, text, local)
    try:
        root = zarr.open_group(store, mode="r", zarr_format=3)
    except Exception:  # noqa: BLE001
        raise DatasetError(f"{text} is not a graspsrl dataset (no Zarr v3 group)") from None
    return root


def _read_table(group: zarr.Group, n: int) -> dict[str, np.ndarray]:
    """The first ``n`` rows of a shard's episode table, all its arrays read at once (one
    round trip on an object store instead of six)."""
    import asyncio

    from zarr.core.sync import sync

    names = (*schema.EPISODE_FIELDS, "objects")
    arrays = [schema.array(group, f"episodes/{k}").async_array for k in names]

    async def read_all() -> list[Any]:
        return await asyncio.gather(*(a.getitem(slice(0, n)) for a in arrays))

    return {k: np.asarray(v) for k, v in zip(names, sync(read_all()), strict=True)}


class GraspDataset:
    """A read-only view of the committed part of a dataset."""

    def __init__(self, url: str | Path, *, tolerate_damage: bool = False):
        """``tolerate_damage`` (for ``validate``): a shard whose episode table cannot be
        read is left out and named in :attr:`damaged_tables` instead of refused."""
        self.url = str(url)
        self.tolerate_damage = tolerate_damage
        self.damaged_tables: list[str] = []
        self.root = _open_root(url)
        meta = self.root.attrs.get(schema.META_KEY)
        if not isinstance(meta, dict):
            raise DatasetError(f"{self.url} is not a graspsrl dataset (no graspsrl attrs)")
        self.format_version = schema.parse_format(meta, self.url)
        if self.format_version > schema.FORMAT_VERSION:
            major, minor = self.format_version
            _log.warning(
                "%s is dataset format %d.%d, newer than this graspsrl's %s: "
                "fields it added are ignored",
                self.url,
                major,
                minor,
                schema.FORMAT,
            )
        self.frame_arrays = schema.frame_arrays(self.format_version)
        """The frame arrays this dataset's format holds (``truth/held_id`` since 1.1)."""
        self.meta: dict[str, Any] = meta
        try:
            shards_group = self.root[schema.SHARDS]
        except KeyError:
            raise DatasetError(f"{self.url} has no shards group") from None
        assert isinstance(shards_group, zarr.Group)
        self._shards: dict[str, zarr.Group] = {}
        for name in self._shard_names(shards_group):
            try:
                g = shards_group[name]
            except KeyError:
                continue  # named in the manifest, but its writer never created it
            assert isinstance(g, zarr.Group)
            if schema.SHARD_KEY not in g.attrs:
                continue  # a group whose writer died while creating it: nothing committed
            self._shards[name] = g
        self.episodes: list[EpisodeRecord] = self._load_episodes()
        self._starts = [e.start for e in self.episodes]
        self.num_frames = sum(e.length + 1 for e in self.episodes)

    def _shard_names(self, shards_group: zarr.Group) -> list[str]:
        """The manifest's shard names (1.2), else a directory listing (older formats)."""
        names = self.meta.get(schema.MANIFEST)
        if isinstance(names, list):
            return sorted(str(n) for n in names)
        try:
            return sorted(k for k, _ in shards_group.groups())
        except Exception as exc:  # noqa: BLE001 - e.g. HTTP servers refuse listings
            raise DatasetError(
                f"{self.url} has no shard manifest (format < 1.2) and its shards cannot be "
                f"listed ({type(exc).__name__}); open a local copy"
            ) from None

    def read_file(self, key: str) -> bytes | None:
        """The bytes of store object ``key`` (e.g. ``README.md``), None when absent."""
        from zarr.core.buffer import default_buffer_prototype
        from zarr.core.sync import sync

        try:
            buf = sync(self.root.store.get(key, prototype=default_buffer_prototype()))
        except Exception:  # noqa: BLE001 - unreachable counts as absent
            return None
        return None if buf is None else buf.to_bytes()

    def shard_bytes(self, shard: str, names: Sequence[str]) -> int | None:
        """Bytes on disk of ``names`` over the shard's committed slots, from its record
        (None for shards written before 1.2, which did not record them)."""
        record = self.shard_info(shard).get("bytes")
        if not isinstance(record, dict):
            return None
        return sum(int(record.get(n, 0)) for n in names)

    def level_info(self, name: str) -> dict[str, Any]:
        """``levels/<name>``'s recorded parameters (level, size, margin) of the first shard."""
        self._require_level(name)
        arr = next(iter(self._shards.values()))[f"levels/{name}"]
        info = dict(arr.attrs.get(schema.LEVEL_KEY, {}))  # type: ignore[arg-type]
        return {k: info.get(k) for k in ("level", "size", "margin")}

    # -- metadata ---------------------------------------------------------------------
    @property
    def shards(self) -> tuple[str, ...]:
        return tuple(self._shards)

    @property
    def robot_ids(self) -> tuple[int, ...]:
        return tuple(int(i) for i in self.meta.get("robot_ids", ()))

    @property
    def config(self) -> dict[str, Any]:
        return dict(self.meta.get("config", {}))

    @property
    def slot_frames(self) -> int:
        return int(self.meta["slot_frames"])

    def shard_info(self, shard: str) -> dict[str, Any]:
        return dict(self._shards[shard].attrs[schema.SHARD_KEY])  # type: ignore[arg-type]

    def _load_episodes(self) -> list[EpisodeRecord]:
        records: list[EpisodeRecord] = []
        start = 0
        for name, g in self._shards.items():
            try:
                n = int(schema.attrs(g, schema.SHARD_KEY)["committed"])
                cols = _read_table(g, n)  # the table's arrays read concurrently
                objects = cols.pop("objects")
                policy = (
                    np.asarray(schema.array(g, "episodes/policy")[:n])
                    if "episodes/policy" in g
                    else np.zeros(n, np.int16)
                )
            except Exception as exc:  # noqa: BLE001 - damaged table: one line
                n_text = schema.attrs(g, schema.SHARD_KEY).get("committed", "?")
                first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                msg = (
                    f"episode table of shard {name} is unreadable (all its {n_text} "
                    f"episodes): {first}"
                )
                if not self.tolerate_damage:
                    raise DatasetError(msg) from None
                self.damaged_tables.append(msg)
                continue
            for e in range(n):
                length = int(cols["length"][e])
                records.append(
                    EpisodeRecord(
                        index=len(records),
                        shard=name,
                        start=start,
                        length=length,
                        success=bool(cols["success"][e]),
                        target=int(cols["target"][e]),
                        objects=tuple(int(o) for o in objects[e] if o >= 0),
                        seed=int(cols["seed"][e]),
                        slot=e,
                        checksum=int(cols["checksum"][e]),
                        policy=self._policy_label(int(policy[e])),
                    )
                )
                start += length + 1
        return records

    @cached_property
    def policies(self) -> list[dict[str, Any]]:
        """The policies this dataset's episodes were played by (``{"name", "noise"}``)."""
        got = self.meta.get(schema.POLICIES_KEY)
        return list(got) if isinstance(got, list) and got else list(schema.DEFAULT_POLICIES)

    def _policy_label(self, index: int) -> str:
        table = self.policies
        if not 0 <= index < len(table):
            return f"unknown policy {index}"
        entry = table[index]
        name = str(entry.get("name", "scripted"))
        noise = entry.get("noise")
        default = {"scripted": 0.05, "scripted-clean": 0.0, "expert": 0.0}.get(name)
        if noise is None or default is None or abs(float(noise) - default) < 1e-12:
            return name
        return f"{name} (noise {float(noise):g})"

    @cached_property
    def world_version(self) -> str:
        """The named world the episodes were played in (``v1`` for a dataset without one)."""
        world = (self.meta.get("config") or {}).get("world") or {}
        return str(self.meta.get("world_version") or world.get("world_version") or "v1")

    @cached_property
    def id(self) -> str:
        """A stable id of the dataset: 16 hex digits of the sha256 of its creation record
        (config, seed, split, creation time), the same wherever the dataset is copied."""
        import hashlib
        import json

        if isinstance(self.meta.get("id"), str):
            return str(self.meta["id"])
        record = {k: self.meta.get(k) for k in ("config", "seed", "split", "created")}
        text = json.dumps(record, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @cached_property
    def levels(self) -> tuple[str, ...]:
        """Levels materialized for every committed episode of every shard."""
        from graspsrl.datasets.disentangle import LEVELS

        names: set[str] | None = None
        for name, g in self._shards.items():
            have: set[str] = set()
            n = self.shard_info(name)["committed"]
            for k in LEVELS:  # looked up by name: no directory listing
                try:
                    arr = g[f"levels/{k}"]
                except KeyError:
                    continue
                info = arr.attrs.get(schema.LEVEL_KEY, {})
                if isinstance(info, dict) and int(info.get("episodes", 0)) >= n:
                    have.add(k)
            names = have if names is None else names & have
        return tuple(sorted(names or ()))

    # -- addressing -------------------------------------------------------------------
    def locate(self, i: int) -> tuple[EpisodeRecord, int]:
        """Global frame index -> (episode, step within it)."""
        if not 0 <= i < self.num_frames:
            raise DatasetError(f"frame {i} out of range (dataset has {self.num_frames} frames)")
        k = bisect.bisect_right(self._starts, i) - 1
        ep = self.episodes[k]
        return ep, i - ep.start

    def _row(self, ep: EpisodeRecord, t: int) -> int:
        return ep.slot * self.slot_frames + t

    def _read(self, shard: str, name: str, sel: Any) -> np.ndarray:
        """``shard/name[sel]`` (``sel`` a row or a slice of rows); a damaged chunk (a failed
        checksum or decode, a missing object) is a one-line error naming the episode."""
        try:
            return np.asarray(self._shards[shard][name][sel])
        except KeyError:
            raise DatasetError(f"shard {shard} has no array {name!r}") from None
        except Exception as exc:  # noqa: BLE001 - decode failure of a damaged chunk
            bad = self._damaged(shard, name, sel)
            where = f"episode {bad}" if bad is not None else "a chunk"
            raise DatasetError(
                f"corrupt data in {self.url}: {where} ({shard}/{name}): "
                f"{type(exc).__name__}; run `graspsrl validate`"
            ) from None

    def _damaged(self, shard: str, name: str, sel: Any) -> int | None:
        """The global index of the first committed episode whose slot of ``shard/name``
        in ``sel`` fails to read (each slot read alone), None if none is found."""
        s = self.slot_frames
        lo, hi = (sel, sel + 1) if isinstance(sel, int | np.integer) else (sel.start, sel.stop)
        for ep in self.episodes:
            a, b = ep.slot * s, ep.slot * s + ep.length + 1
            if ep.shard != shard or b <= (lo or 0) or a >= hi:
                continue
            try:
                np.asarray(schema.array(self._shards[shard], name)[max(a, lo or 0) : min(b, hi)])
            except Exception:  # noqa: BLE001 - this one is damaged
                return ep.index
        return None

    _IMAGES = ("rgb", "mask")

    def _vectors(self, shard: str) -> dict[str, np.ndarray]:
        """A shard's small per-frame arrays (state, action, truth, …), read once and kept:
        a few dozen bytes per frame, so a frame read then costs two Zarr reads, not ten."""
        cache: dict[str, dict[str, np.ndarray]] = self.__dict__.setdefault("_vector_cache", {})
        if shard not in cache:
            rows = int(self.shard_info(shard)["committed"]) * self.slot_frames
            cache[shard] = {
                name: self._read(shard, name, slice(0, rows))
                for name in self.frame_arrays
                if name not in self._IMAGES
            }
        return cache[shard]

    def frame(self, i: int) -> dict[str, np.ndarray]:
        """All raw arrays of global frame ``i`` (truth arrays under ``truth/…``)."""
        ep, t = self.locate(i)
        row = self._row(ep, t)
        small = self._vectors(ep.shard)
        return {
            name: self._read(ep.shard, name, row) if name in self._IMAGES else small[name][row]
            for name in self.frame_arrays
        }

    def episode_arrays(self, k: int, names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Arrays of episode ``k`` with length+1 rows each (one read per array); ``names``
        defaults to every frame array of the dataset's format."""
        names = self.frame_arrays if names is None else names
        ep = self.episodes[k]
        lo = self._row(ep, 0)
        return {n: self._read(ep.shard, n, slice(lo, lo + ep.length + 1)) for n in names}

    def terminated(self, k: int) -> tuple[np.ndarray, str]:
        """``(terminated (L,) bool, source)`` of episode ``k``'s steps; a ``done`` step that is
        not terminated is a truncation (the episode ran out of time).

        ``source``: ``"recorded"`` (format 1.4+ stores it), ``"derived"`` (an older dataset:
        the stop action, the success or an early end tell it, see
        :func:`schema.derive_terminated`), or ``"unknown"`` (an older episode of
        ``max_steps`` steps that neither stopped nor succeeded: a timeout or a collision on
        its last step; read as a truncation).
        """
        ep = self.episodes[k]
        if "terminated" in self.frame_arrays:
            arr = self.episode_arrays(k, ("terminated",))["terminated"]
            return np.asarray(arr[: ep.length], bool), "recorded"
        action = self.episode_arrays(k, ("action",))["action"]
        end, known = schema.derive_terminated(action, ep.success, ep.length, self.slot_frames - 1)
        steps = np.zeros(ep.length, bool)
        if ep.length:
            steps[-1] = end
        return steps, "derived" if known else "unknown"

    def level(self, name: str, i: int) -> np.ndarray:
        """Level tensor (C,128,128) uint8 of global frame ``i``."""
        self._require_level(name)
        ep, t = self.locate(i)
        return self._read(ep.shard, f"levels/{name}", self._row(ep, t))

    def _require_level(self, name: str) -> None:
        if name not in self.levels:
            have = ", ".join(self.levels) or "none"
            raise DatasetError(
                f"level {name} is not materialized in {self.url} (have: {have}); "
                f"run `graspsrl preprocess {self.url} --levels {name}`"
            )

    def transitions(self, level: str | None = None) -> Iterator[Transition]:
        """Every step of every committed episode, the last step of each included."""
        if level is not None:
            self._require_level(level)
        key = "rgb" if level is None else f"levels/{level}"
        for ep in self.episodes:
            arrs = self.episode_arrays(ep.index, (key, "state", "action", "reward", "done"))
            x = arrs[key]
            for t in range(ep.length):
                yield Transition(
                    obs=x[t],
                    state=arrs["state"][t],
                    action=arrs["action"][t],
                    reward=float(arrs["reward"][t]),
                    next_obs=x[t + 1],
                    next_state=arrs["state"][t + 1],
                    done=bool(arrs["done"][t]),
                    episode=ep.index,
                )

    def torch_dataset(
        self,
        level: str = "L3",
        kind: str = "frames",
        episodes: Sequence[int] | None = None,
        engine: str = "auto",
    ) -> Any:
        """A map-style ``torch.utils.data.Dataset`` of frames or transitions with exact
        random access and batched ``__getitems__`` (see torchdata)."""
        from graspsrl.datasets.torchdata import LevelDataset

        return LevelDataset(self, level=level, kind=kind, episodes=episodes, engine=engine)

    def torch_stream(self, level: str = "L3", kind: str = "frames", **options: Any) -> Any:
        """A buffered-shuffle ``IterableDataset`` of uint8 batches (see torchdata.LevelStream;
        options: episodes, batch_size, buffer, unit_frames, seed, drop_last, engine)."""
        from graspsrl.datasets.torchdata import LevelStream

        return LevelStream(self, level=level, kind=kind, **options)

    @property
    def read_engine(self) -> str:
        """Which engine the fast path reads this dataset with, and why (``inspect`` shows it)."""
        from graspsrl.datasets.fastread import pick_engine

        return pick_engine(self.url)[1]


def open_dataset(url: str | Path) -> GraspDataset:
    """Open a dataset (local path or fsspec URL); only committed episodes are visible."""
    return GraspDataset(url)
