"""The dataset card: ``README.md`` (Hugging Face dataset-card style) and ``sheet.png`` at the
store's root, generated from the store alone and never hand-edited.

``render_card(ds)`` is a pure function of what the store holds (root attrs, episode tables,
shard records, level attrs): the same store renders the same bytes wherever it is opened
(local path, HTTP, a zip pack), so ``validate`` can regenerate it and compare. Written by
``collect``, refreshed by ``preprocess``, ``merge`` and ``graspsrl card DATA``.

What the card cannot hold: the pack's own sha256 (a file cannot contain its own hash); it
goes beside the pack (``OUT.zip.sha256``) instead.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from graspsrl.core.lock import writer_locked
from graspsrl.datasets import schema
from graspsrl.datasets.reader import GraspDataset, open_dataset
from graspsrl.errors import DatasetError

DEFAULT_LICENSE = "cc-by-4.0"
"""The card's license when the root attrs name none (``graspsrl card DATA --license ID``)."""

UNITS: dict[str, str] = {
    "rgb": "camera image, sRGB 0–255",
    "mask": "body id per pixel (pybullet unique id), -1 background",
    "state": "(gripper open flag 0/1, gripper height [m])",
    "action": "(x, y, z, yaw, gripper, terminate) in [-1, 1]; zero on an episode's last frame",
    "reward": "r_t of the step taken from frame t (0 on the last frame)",
    "done": "the step taken from frame t ended the episode (True on the last frame)",
    "terminated": "... in a terminal state: stop, success or collision (else a timeout)",
    "target": "target body id",
    "truth/gripper_pose": "(x, y, z [m], yaw [rad]); evaluation only, never a model input",
    "truth/target_pose": "(x, y, z [m], qx, qy, qz, qw); evaluation only",
    "truth/grasped": "target held above the lift height; evaluation only",
    "truth/held_id": "body the gripper pads hold, -1 none; evaluation only",
}

_SIZE_CATEGORIES = ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"),
                    (1_000_000, "100K<n<1M"), (10_000_000, "1M<n<10M"))  # fmt: skip


def size_category(frames: int) -> str:
    """The Hugging Face ``size_categories`` bucket of ``frames`` examples."""
    for limit, name in _SIZE_CATEGORIES:
        if frames < limit:
            return name
    return "n>10M"


def shard_digest(ds: GraspDataset, shard: str) -> str:
    """16 hex digits of sha256 over the shard's committed (slot, length, CRC32) rows."""
    rows = [(e.slot, e.length, e.checksum) for e in ds.episodes if e.shard == shard]
    return hashlib.sha256(json.dumps(rows).encode()).hexdigest()[:16]


def content_digest(ds: GraspDataset) -> str:
    """16 hex digits over every shard's digest, in episode order: the dataset's content
    (frames via their CRC32s), independent of where or how it is stored."""
    text = ",".join(f"{s}:{shard_digest(ds, s)}" for s in ds.shards)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _ranges(indices: list[int]) -> str:
    """``[1, 2, 3, 7]`` -> ``"1–3, 7"``."""
    spans: list[list[int]] = []
    for i in sorted(indices):
        if spans and spans[-1][1] == i - 1:
            spans[-1][1] = i
        else:
            spans.append([i, i])
    return ", ".join(f"{a}" if a == b else f"{a}–{b}" for a, b in spans)


def _object_index(path: str) -> int | None:
    stem = Path(path).stem
    return int(stem) if stem.isdigit() else None


def _split_lines(split: Any) -> list[str]:
    if not isinstance(split, dict):
        return ["(not recorded)"]
    lines = []
    for name in sorted(split):
        items = list(split[name])
        idx = [i for i in (_object_index(str(p)) for p in items) if i is not None]
        shown = _ranges(idx) if len(idx) == len(items) else ", ".join(map(str, items))
        lines.append(f"- **{name}** ({len(items)} objects, `pybullet_data/random_urdfs`): {shown}")
    return lines


def _front_matter(ds: GraspDataset) -> list[str]:
    world = ds.config.get("world", {})
    name = f"graspsrl grasping in clutter ({world.get('split', '?')} objects, {ds.id})"
    return [
        "---",
        f"license: {ds.meta.get('license') or DEFAULT_LICENSE}",
        f"pretty_name: {json.dumps(name, ensure_ascii=False)}",
        "task_categories:",
        "- robotics",
        "tags:",
        *(f"- {t}" for t in ("graspsrl", "grasping", "clutter", "pybullet", "zarr",
                             "state-representation-learning", "reinforcement-learning")),
        "size_categories:",
        f"- {size_category(ds.num_frames)}",
        "---",
    ]  # fmt: skip


def _arrays_table(ds: GraspDataset) -> list[str]:
    world = ds.config.get("world", {})
    h, w = int(world.get("height", 0)), int(world.get("width", 0))
    layout = schema.frame_layout(h, w)
    n = ds.num_frames
    lines = ["| array | dtype | shape | units / meaning |", "|---|---|---|---|"]
    for name in ds.frame_arrays:
        dtype, shape, _ = layout[name]
        lines.append(f"| `{name}` | {dtype} | {(n, *shape)} | {UNITS[name]} |")
    for lv in ds.levels:
        p = ds.level_info(lv)
        from graspsrl.datasets.disentangle import LEVEL_CHANNELS

        shape = (n, LEVEL_CHANNELS[lv], p["size"], p["size"])
        lines.append(
            f"| `levels/{lv}` | uint8 | {shape} | level {lv} of the paper, "
            f"size {p['size']} px, margin {p['margin']} px |"
        )
    lines += [
        "",
        "Per episode: `length` (steps T), `success`, `target`, `seed`, `checksum` (CRC32 of "
        "its rgb, mask, action, reward) and `objects` (random_urdfs indices in the bin). "
        "Episode k holds T+1 frames: x_0..x_T, the last with a zero action, so every "
        "(x_t, a_t, x_{t+1}) is recoverable.",
    ]
    return lines


def _stats_lines(ds: GraspDataset) -> list[str]:
    from graspsrl.core.stats import wilson_interval

    n = len(ds.episodes)
    ok = sum(e.success for e in ds.episodes)
    lo, hi = wilson_interval(ok, n)
    rate = ok / n if n else 0.0
    mean = sum(e.length for e in ds.episodes) / n if n else 0.0
    return [
        f"- episodes: **{n}**, frames: **{ds.num_frames}** (mean length {mean:.2f} steps)",
        f"- success: **{ok}/{n} = {100 * rate:.1f}%**, 95% Wilson interval "
        f"[{100 * lo:.1f}%, {100 * hi:.1f}%]",
        f"- shards: {len(ds.shards)}; slot size {ds.slot_frames} frames",
    ]


def _checksum_lines(ds: GraspDataset) -> list[str]:
    lines = [
        f"Content digest: `{content_digest(ds)}` (sha256 over the shard digests below; each "
        "shard digest is sha256 over its episodes' (slot, length, CRC32) rows, and "
        "`graspsrl validate` re-reads every frame against those CRC32s).",
        "",
        "| shard | episodes | bytes on disk (frame arrays) | digest |",
        "|---|---|---|---|",
    ]
    for s in ds.shards:
        count = sum(1 for e in ds.episodes if e.shard == s)
        size = ds.shard_bytes(s, schema.ALL_FRAME_ARRAYS)
        lines.append(
            f"| {s} | {count} | {'?' if size is None else size} | `{shard_digest(ds, s)}` |"
        )
    lines += ["", "A pack's sha256 is written beside it (`OUT.zip.sha256`), not in this card."]
    return lines


def _provenance_lines(ds: GraspDataset) -> list[str]:
    merged = ds.meta.get("merged_from")
    if not isinstance(merged, list):
        return [f"Collected by graspsrl's scripted policy, seed {ds.meta.get('seed')}, "
                f"created {ds.meta.get('created', '?')}."]  # fmt: skip
    lines = [f"Merged {ds.meta.get('created', '?')} from {len(merged)} datasets:", ""]
    for m in merged:
        lines.append(
            f"- `{m.get('id')}` (seed {m.get('seed')}): episodes {m.get('episodes')}"
            f"{', successes only' if m.get('success_only') else ''} → {m.get('count')} episodes"
        )
    return lines


USAGE = [
    "```python",
    "from graspsrl.datasets import open_dataset",
    'ds = open_dataset("DATASET")  # a path, http(s)://host/ds.zarr, a .zip pack, hf://datasets/user/name',
    "print(len(ds.episodes), ds.num_frames, ds.levels)",
    "frame = ds.frame(0)           # dict of arrays: rgb (H,W,3) uint8, mask, state, action, …",
    'batch = ds.torch_dataset(level="L3")[0]  # tensors, when L3 is listed above',
    "```",
]


def render_card(ds: GraspDataset) -> str:
    """The card's Markdown text, a pure function of the store's contents."""
    world = ds.config.get("world", {})
    lines = [
        *_front_matter(ds),
        "",
        f"# graspsrl dataset `{ds.id}`",
        "",
        "Scripted grasping episodes of a UR5 with a parallel gripper picking a chosen target "
        "from a cluttered bin (pybullet), recorded by graspsrl for state "
        "representation learning and off-policy RL from images. Generated from the "
        "store by `graspsrl card`; do not edit by hand (`graspsrl validate` compares).",
        "",
        "![contact sheet: evenly spaced frames, bodies tinted, target outlined](sheet.png)",
        "",
        "## Contents",
        "",
        *_stats_lines(ds),
        f"- levels present: {', '.join(ds.levels) or 'none'}"
        + (" (`graspsrl preprocess DATA` makes them)" if not ds.levels else ""),
        f"- format: `{ds.meta.get('format', 'graspsrl.dataset/1.0')}` (Zarr v3)",
        "",
        "## Arrays",
        "",
        *_arrays_table(ds),
        "",
        "## World and object split",
        "",
        "```json",
        json.dumps(world, indent=2, sort_keys=True),
        "```",
        "",
        *_split_lines(ds.meta.get("split")),
        "",
        "## Provenance",
        "",
        *_provenance_lines(ds),
        "",
        "## Checksums",
        "",
        *_checksum_lines(ds),
        "",
        "## Package versions (at collection)",
        "",
        ", ".join(f"{k} {v}" for k, v in sorted(dict(ds.meta.get("versions", {})).items())),
        "",
        "## Open it",
        "",
        *USAGE,
        "",
    ]
    return "\n".join(lines)


@writer_locked("data")
def write_card(data: str | Path, *, license: str | None = None) -> Path:
    """Write ``README.md`` and ``sheet.png`` into local dataset ``data``; returns the card.

    ``license`` (an SPDX-like id) is stored in the root attrs first, so the card stays a
    function of the store.
    """
    import cv2
    import numpy as np

    from graspsrl.datasets import store

    text = str(data)
    if text.startswith(("http://", "https://")) or text.endswith(".zip"):
        raise DatasetError(f"{text} is read-only here: write the card into a writable dataset")
    if license is not None:
        _set_license(text, license)
    ds = open_dataset(text)
    if ds.num_frames:
        from graspsrl.datasets.inspection import contact_sheet

        sheet = contact_sheet(text, count=8, cols=4, tile=128, ds=ds)
        ok, png = cv2.imencode(".png", np.ascontiguousarray(sheet[..., ::-1]))
        if ok:
            store.write_bytes(text, schema.SHEET, png.tobytes())
    store.write_bytes(text, schema.CARD, render_card(ds).encode())
    return Path(text) / schema.CARD


def _set_license(path: str, license: str) -> None:
    import zarr

    from graspsrl.datasets import store

    if not license.strip() or any(c.isspace() for c in license):
        raise DatasetError(f"license must be one identifier like cc-by-4.0, got {license!r}")
    root = zarr.open_group(store.open_store(path), mode="r+")
    meta = schema.attrs(root, schema.META_KEY)
    meta["license"] = license
    root.attrs[schema.META_KEY] = meta


def remove_card(data: str | Path) -> None:
    """Remove the card of local dataset ``data`` before a run that changes the store: a run
    killed midway then leaves no card (``validate`` warns) rather than a stale one."""
    from graspsrl.datasets import store

    for name in (schema.CARD, schema.SHEET):
        store.remove(data, name)


def check_card(ds: GraspDataset) -> tuple[list[str], list[str]]:
    """``(problems, warnings)`` of the card of ``ds``: a card that disagrees with the store
    is a problem; a missing card (a killed collect, an RL run's recorded episodes) only a
    warning. Datasets older than format 1.2 had no card and are not checked."""
    if ds.format_version < (1, 2):
        return [], []
    found = ds.read_file(schema.CARD)
    fix = f"run `graspsrl card {ds.url}`"
    if found is None:
        return [], [f"{schema.CARD}: no dataset card; {fix}"]
    if found.decode(errors="replace") != render_card(ds):
        return [f"{schema.CARD}: the dataset card disagrees with the store; {fix}"], []
    if ds.num_frames and ds.read_file(schema.SHEET) is None:
        return [f"{schema.SHEET}: the card's contact sheet is missing; {fix}"], []
    return [], []
