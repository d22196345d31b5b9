"""``validate(url)``: read every committed chunk and check schema, shapes, dtypes, table.

Returns a list of problems (empty = valid). Each problem is one line naming the shard,
array and episode. Decoding failures (truncated or zeroed chunks), missing arrays, bad
attrs, and silent corruption (a chunk that decodes to other bytes, caught by the episode
checksum) are all reported; nothing raises. Since format 1.5 every chunk (levels
included) carries a crc32c and must exist, so any flipped, torn or deleted chunk object is
named with its episode; for older datasets a warning says what cannot be checked.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import zarr

from graspsrl.datasets import schema
from graspsrl.datasets.writer import episode_checksum


def _shard_arrays(ds: Any, g: zarr.Group, name: str, rows: int, problems: list[str]) -> dict:
    """The shard's frame arrays whose dtype and shape match the schema."""
    cfg = ds.meta.get("config", {}).get("world", {})
    layout = schema.frame_layout(int(cfg.get("height", 0)), int(cfg.get("width", 0)))
    arrays: dict[str, Any] = {}
    for key, (dtype, shape, _dims) in layout.items():
        if key not in ds.frame_arrays:
            continue  # added by a later minor version than the dataset's
        try:
            arr = schema.array(g, key)
        except KeyError:
            problems.append(f"{name}/{key}: array missing")
            continue
        found = f"{arr.dtype}{tuple(arr.shape[1:])}"
        if str(arr.dtype) != dtype or tuple(arr.shape[1:]) != shape:
            problems.append(f"{name}/{key}: expected {dtype}{shape}, found {found}")
        elif arr.shape[0] < rows:
            problems.append(f"{name}/{key}: {arr.shape[0]} rows < {rows} committed rows")
        else:
            arrays[key] = arr
    return arrays


def _shard_table(g: zarr.Group, name: str, committed: int, problems: list[str]) -> dict:
    table: dict[str, np.ndarray] = {}
    for key in (*schema.EPISODE_FIELDS, "objects"):
        try:
            table[key] = np.asarray(schema.array(g, f"episodes/{key}")[:committed])
        except KeyError:
            problems.append(f"{name}/episodes/{key}: array missing")
        except Exception as exc:  # noqa: BLE001
            problems.append(f"{name}/episodes/{key}: unreadable ({type(exc).__name__})")
    return table


def _check_episode(
    name: str, e: int, slot: int, arrays: dict, table: dict, problems: list[str]
) -> None:
    length = int(table["length"][e])
    if not 1 <= length < slot:
        problems.append(f"{name} episode {e}: length {length} outside 1..{slot - 1}")
        return
    lo = e * slot
    frames: dict[str, np.ndarray] = {}
    for key, arr in arrays.items():
        if key == "_levels":
            continue
        try:
            frames[key] = np.asarray(arr[lo : lo + length + 1])
        except Exception as exc:  # noqa: BLE001 - corrupt chunk
            problems.append(f"{name}/{key} episode {e}: {_damage(exc)}")
    _check_levels(name, e, lo, length, arrays, problems)
    checked = all(k in frames for k in ("rgb", "mask", "action", "reward"))
    if (
        checked
        and "checksum" in table
        and episode_checksum(frames, length + 1) != int(table["checksum"][e])
    ):
        problems.append(f"{name} episode {e}: frames do not match their checksum")
    if "done" in frames and not bool(frames["done"][length - 1]):
        problems.append(f"{name} episode {e}: last step is not marked done")
    both = "done" in frames and "terminated" in frames
    if both and bool(np.any(frames["terminated"][:length] & ~frames["done"][:length])):
        problems.append(f"{name} episode {e}: a step is terminated but not done")


def _damage(exc: BaseException) -> str:
    """What a failed chunk read says: a missing object, a failed checksum, or undecodable."""
    text = str(exc)
    if "is missing" in text:
        return "chunk object missing"
    if "checksum" in text.lower():
        return "chunk fails its crc32c checksum"
    return f"corrupt chunk ({type(exc).__name__})"


def _level_arrays(g: zarr.Group) -> dict[str, tuple[Any, int]]:
    """``levels/Lk`` of a shard with the episodes recorded as done (looked up by name)."""
    from graspsrl.datasets.disentangle import LEVELS

    out = {}
    for k in LEVELS:
        try:
            arr = schema.array(g, f"levels/{k}")
        except KeyError:
            continue
        info = arr.attrs.get(schema.LEVEL_KEY, {})
        done = int(info.get("episodes", 0)) if isinstance(info, dict) else 0
        out[f"levels/{k}"] = (arr, done)
    return out


def _check_levels(
    name: str, e: int, lo: int, length: int, arrays: dict, problems: list[str]
) -> None:
    for key, (arr, done) in arrays.get("_levels", {}).items():
        if e >= done:
            continue
        try:
            np.asarray(arr[lo : lo + length + 1])
        except Exception as exc:  # noqa: BLE001 - corrupt chunk
            problems.append(f"{name}/{key} episode {e}: {_damage(exc)}")


def _check_shard(
    ds: Any, name: str, problems: list[str], tick: Callable[[], None] | None = None
) -> int:
    g: zarr.Group = ds._shards[name]
    try:
        info = schema.attrs(g, schema.SHARD_KEY)
        committed = int(info["committed"])
        slot = int(info["slot_frames"])
    except Exception:  # noqa: BLE001
        problems.append(f"{name}: missing or bad shard attrs")
        return 0
    arrays = _shard_arrays(ds, g, name, committed * slot, problems)
    arrays["_levels"] = _level_arrays(g)
    table = _shard_table(g, name, committed, problems)
    if "length" in table:
        for e in range(committed):
            _check_episode(name, e, slot, arrays, table, problems)
            if tick is not None:
                tick()
    return committed


def _unchecksummed(ds: Any) -> list[str]:
    """The shards with a frame array whose chunks carry no crc32c (written before 1.5)."""
    have: set[str] = getattr(ds.root.store, "checksummed", set())
    return [
        name
        for name in ds.shards
        if any(f"{schema.SHARDS}/{name}/{k}" not in have for k in ds.frame_arrays)
    ]


def validate(url: str, *, on_episode: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Check a dataset; returns ``{"ok", "episodes", "frames", "problems"}``.

    ``on_episode(done, total)`` after each episode read. Opening failures (not a dataset,
    wrong schema) raise :class:`DatasetError`.
    """
    from graspsrl.datasets.reader import GraspDataset

    problems: list[str] = []
    ds = GraspDataset(url, tolerate_damage=True)
    problems += ds.damaged_tables
    for key in ("config", "camera", "split", "versions", "slot_frames"):
        if key not in ds.meta:
            problems.append(f"root attrs: missing {key!r}")
    count = [0]

    def tick() -> None:
        count[0] += 1
        if on_episode is not None:
            on_episode(count[0], len(ds.episodes))

    for name in ds.shards:
        _check_shard(ds, name, problems, tick)
    from graspsrl.datasets.card import check_card

    card_problems, warnings = check_card(ds)
    problems += card_problems
    unchecked = _unchecksummed(ds)
    if unchecked:
        warnings.append(
            f"{', '.join(unchecked)}: written before per-chunk checksums (format 1.5): rgb, "
            "mask, action and reward are checked against each episode's checksum, but damage "
            "to state, done, target, truth/* and the levels that still decodes cannot be seen"
        )
    return {
        "ok": not problems,
        "episodes": len(ds.episodes),
        "frames": ds.num_frames,
        "problems": problems,
        "warnings": warnings,
    }
