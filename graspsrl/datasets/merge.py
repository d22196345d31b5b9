"""``merge(sources, out)``: one dataset from several of the same world, schema and levels,
and (with one source) episode subsets: ``--episodes LO:HI`` and ``--success-only``.

Every source shard that keeps any episode becomes one output shard group. Its array
metadata (codecs, chunking) is copied from the source and each kept episode's slot objects
— one Zarr shard per frame or level array, see :func:`graspsrl.datasets.schema.slot_key` —
are copied byte for byte into consecutive slots: nothing is decoded or re-encoded, so the
episode checksums stay valid and a merge runs at disk (or network) speed. Sources may be
any URL ``open_dataset`` reads (local, HTTP, a zip pack).

Compatibility: the world config, the camera, the robot ids, the slot size and the frame
arrays (format) must be equal; levels present in every source are kept when their
parameters agree (a level some source lacks is dropped and reported; differing parameters
are refused). Anything else is a one-line :class:`DatasetError` naming the difference.

Provenance: the root attrs' ``merged_from`` lists, per source, its id, url, seed, format,
package versions, the episode range asked for, ``success_only`` and the kept episodes'
source indices; each output shard's record names its source (``source: {id, shard}``).
The output is built beside ``out`` and renamed into place, so a killed merge leaves none.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from graspsrl.core.lock import writer_locked
from graspsrl.datasets import schema
from graspsrl.datasets.reader import GraspDataset, open_dataset
from graspsrl.datasets.writer import ALL_CHUNKS
from graspsrl.errors import ConfigError, DatasetError


@dataclass
class MergeResult:
    out: Path
    episodes: int
    frames: int
    successes: int
    shards: int
    bytes_copied: int
    seconds: float
    levels: tuple[str, ...]
    dropped_levels: tuple[str, ...] = field(default_factory=tuple)


def parse_range(text: str | None) -> tuple[int, int | None] | None:
    """``"0:100"`` -> ``(0, 100)``, ``"50:"`` -> ``(50, None)``, ``"7"`` -> ``(7, 8)``."""
    if text is None or text == "":
        return None
    lo_s, sep, hi_s = text.partition(":")
    try:
        lo = int(lo_s) if lo_s.strip() else 0
        hi = (int(hi_s) if hi_s.strip() else None) if sep else lo + 1
    except ValueError:
        raise ConfigError(f"--episodes takes LO:HI (e.g. 0:100), got {text!r}") from None
    if lo < 0 or (hi is not None and hi <= lo):
        raise ConfigError(f"--episodes {text!r}: need 0 <= LO < HI")
    return lo, hi


def select(
    ds: GraspDataset, episodes: tuple[int, int | None] | None, success_only: bool
) -> list[int]:
    """Indices of ``ds.episodes`` in the range (clipped to what exists), then successes."""
    lo, hi = episodes if episodes is not None else (0, None)
    chosen = range(len(ds.episodes))[lo:hi]
    return [k for k in chosen if ds.episodes[k].success or not success_only]


def _diff(a: Any, b: Any, prefix: str = "") -> str | None:
    """The first key path where two JSON values differ, as ``key: a != b``."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _diff(a.get(k), b.get(k), f"{prefix}{k}.")
            if d is not None:
                return d
        return None
    return None if a == b else f"{prefix.rstrip('.')}: {a!r} != {b!r}"


def check_compatible(datasets: list[GraspDataset]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Raise a one-line DatasetError naming the first difference; returns (levels kept,
    levels dropped because some source lacks them)."""
    first = datasets[0]
    checks = {
        "world config": lambda d: d.config.get("world", {}),
        "camera": lambda d: d.meta.get("camera"),
        "robot ids": lambda d: list(d.robot_ids),
        "slot size": lambda d: d.slot_frames,
        "schema (frame arrays)": lambda d: list(d.frame_arrays),
    }
    for other in datasets[1:]:
        for what, get in checks.items():
            d = _diff(get(first), get(other))
            if d is not None:
                raise DatasetError(
                    f"cannot merge {other.url} into {first.url}: {what} differs ({d})"
                )
    if "truth/held_id" not in first.frame_arrays:
        raise DatasetError(
            f"cannot merge {first.url}: its format predates 1.1 (no truth/held_id); "
            "merge format 1.1+ datasets"
        )
    common = set(first.levels)
    for other in datasets[1:]:
        common &= set(other.levels)
    for lv in sorted(common):
        p0 = first.level_info(lv)
        for other in datasets[1:]:
            d = _diff(p0, other.level_info(lv))
            if d is not None:
                raise DatasetError(
                    f"cannot merge {other.url} into {first.url}: level {lv} params differ ({d})"
                )
    dropped = sorted({lv for d in datasets for lv in d.levels} - common)
    return tuple(sorted(common)), tuple(dropped)


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2))


class _ShardCopy:
    """Copies the kept slots of one source shard into output shard group ``name``."""

    def __init__(self, ds: GraspDataset, shard: str, slots: list[int], out: Path, name: str):
        self.ds, self.shard, self.slots, self.out, self.name = ds, shard, slots, out, name
        self.src = f"{schema.SHARDS}/{shard}"
        self.dst = f"{schema.SHARDS}/{name}"

    def _meta(self, node: str) -> dict[str, Any]:
        raw = self.ds.read_file(f"{self.src}/{node}/zarr.json" if node else f"{self.src}/zarr.json")
        if raw is None:
            raise DatasetError(f"{self.ds.url}: {self.src}/{node} has no zarr.json")
        return dict(json.loads(raw))

    def _copy_node(self, node: str, rows: int | None) -> None:
        doc = self._meta(node)
        doc["attributes"] = {}
        if rows is not None:
            doc["shape"] = [rows, *doc["shape"][1:]]
        _write_json(self.out / self.dst / node / "zarr.json", doc)

    def run(self, levels: tuple[str, ...]) -> int:
        """Write the group, table, slot objects, level attrs, then the commit record."""
        n, slot = len(self.slots), self.ds.slot_frames
        for group in ("", "truth", "episodes", *(("levels",) if levels else ())):
            self._copy_node(group, None)
        arrays = [*self.ds.frame_arrays, *(f"levels/{lv}" for lv in levels)]
        for name in arrays:
            self._copy_node(name, n * slot)
        table = (*schema.EPISODE_FIELDS, "objects")
        for name in table:
            self._copy_node(f"episodes/{name}", max(n, 1))
        src = self.ds.root[self.src]
        dst = zarr.open_group(zarr.storage.LocalStore(str(self.out)), mode="r+")[self.dst]
        assert isinstance(src, zarr.Group) and isinstance(dst, zarr.Group)
        committed = int(self.ds.shard_info(self.shard)["committed"])
        for name in table:
            values = np.asarray(schema.array(src, f"episodes/{name}")[:committed])
            table_array = schema.array(dst, f"episodes/{name}").with_config(ALL_CHUNKS)
            table_array[:n] = values[self.slots]  # every chunk stored (format 1.5)
        sizes = {name: self._copy_slots(src, dst, name) for name in arrays}
        for lv in levels:
            info = schema.attrs(schema.array(src, f"levels/{lv}"), schema.LEVEL_KEY)
            info.update(episodes=n, source_committed=n)
            schema.array(dst, f"levels/{lv}").attrs[schema.LEVEL_KEY] = info
        record = self.ds.shard_info(self.shard)
        dst.attrs[schema.SHARD_KEY] = {  # the commit record, last
            "worker": int(self.name[1:]),
            "seed": record.get("seed"),
            "committed": n,
            "slot_frames": slot,
            "bytes": {k: sizes[k] for k in self.ds.frame_arrays},
            "source": {"id": self.ds.id, "shard": self.shard},
        }
        return sum(sizes.values())

    def _copy_slots(self, src: zarr.Group, dst: zarr.Group, name: str) -> int:
        """Copy the slot objects of array ``name``; returns the bytes written. A missing
        object (a slot Zarr never wrote because it equals the fill value) stays missing."""
        a, b = schema.array(src, name), schema.array(dst, name)
        total = 0
        for j, s in enumerate(self.slots):
            data = self.ds.read_file(schema.slot_key(a, s))
            if data is None:
                continue
            f = self.out / schema.slot_key(b, j)
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(data)
            total += len(data)
        return total


def _provenance(ds: GraspDataset, episodes: Any, success_only: bool, kept: list[int]) -> dict:
    return {
        "id": ds.id,
        "url": ds.url,
        "seed": ds.meta.get("seed"),
        "format": ds.meta.get("format", "graspsrl.dataset/1.0"),
        "versions": ds.meta.get("versions", {}),
        "episodes": f"{episodes[0]}:{'' if episodes[1] is None else episodes[1]}"
        if episodes is not None
        else "all",
        "success_only": success_only,
        "count": len(kept),
        "source_episodes": kept,
    }


@writer_locked("out")
def merge(
    sources: list[str],
    out: str | Path,
    *,
    episodes: tuple[int, int | None] | None = None,
    success_only: bool = False,
    on_shard: Callable[[int, int], None] | None = None,
) -> MergeResult:
    """Merge ``sources`` (each subset by ``episodes`` and ``success_only``) into new ``out``;
    ``on_shard(done, total)`` after each shard copied."""
    from graspsrl.datasets.card import write_card
    from graspsrl.datasets.writer import create_dataset

    if not sources:
        raise ConfigError("merge needs at least one source dataset")
    target = Path(out)
    if "://" in str(out) or str(out).endswith(".zip"):
        raise DatasetError(f"merge writes a local dataset directory, got {out}")
    if target.exists():
        raise DatasetError(f"{target} already exists (choose a new path)")
    if not target.parent.is_dir():
        raise DatasetError(f"directory does not exist: {target.parent}")
    t0 = time.perf_counter()
    datasets = [open_dataset(s) for s in sources]
    levels, dropped = check_compatible(datasets)
    plan: list[tuple[GraspDataset, str, list[int]]] = []
    provenance = []
    for ds in datasets:
        kept = select(ds, episodes, success_only)
        provenance.append(_provenance(ds, episodes, success_only, kept))
        for shard in ds.shards:
            slots = [ds.episodes[k].slot for k in kept if ds.episodes[k].shard == shard]
            if slots:
                plan.append((ds, shard, slots))
    if not plan:
        raise DatasetError("nothing to merge: no episode matches the selection")
    names = [schema.shard_name(j) for j in range(len(plan))]
    meta = {k: v for k, v in datasets[0].meta.items() if k not in ("id", "license")}
    # the sources' format (their frame arrays are one set, checked), 1.2 at least: the
    # output names its shards and carries a card
    version = max((1, 2), *(d.format_version for d in datasets))
    version = min(version, schema.FORMAT_VERSION)
    meta.update(
        format=f"{schema.FORMAT_NAME}/{version[0]}.{version[1]}",
        seed=datasets[0].meta.get("seed") if len(datasets) == 1 else None,
        created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        merged_from=provenance,
        **{schema.MANIFEST: names},
    )
    if len({d.meta.get("license") for d in datasets}) == 1 and datasets[0].meta.get("license"):
        meta["license"] = datasets[0].meta["license"]
    tmp = target.with_name(f".{target.name}.merging-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        create_dataset(tmp, meta)
        copied = 0
        for j, ((ds, shard, slots), name) in enumerate(zip(plan, names, strict=True)):
            copied += _ShardCopy(ds, shard, slots, tmp, name).run(levels)
            if on_shard is not None:
                on_shard(j + 1, len(plan))
        write_card.__wrapped__(tmp)  # type: ignore[attr-defined]  # inside merge's own lock
        os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    result = open_dataset(target)
    return MergeResult(
        out=target,
        episodes=len(result.episodes),
        frames=result.num_frames,
        successes=sum(e.success for e in result.episodes),
        shards=len(result.shards),
        bytes_copied=copied,
        seconds=time.perf_counter() - t0,
        levels=result.levels,
        dropped_levels=dropped,
    )
