"""``summary(url)``: what ``graspsrl inspect`` prints; ``contact_sheet``: frames as a PNG grid."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspsrl.datasets.reader import GraspDataset, open_dataset


def _disk_bytes(ds: GraspDataset, names: tuple[str, ...]) -> int:
    """From the shards' own records (format 1.2: no listing, the same over HTTP or in a
    pack); older shards are measured on disk."""
    recorded = [ds.shard_bytes(shard, names) for shard in ds.shards]
    if all(b is not None for b in recorded):
        return sum(int(b or 0) for b in recorded)
    from graspsrl.datasets.store import filesystem

    url = ds.url if "://" in ds.url else f"file://{__import__('os').path.abspath(ds.url)}"
    fs, root = filesystem(url)
    total = 0
    for shard in ds.shards:
        for name in names:
            path = f"{root.rstrip('/')}/shards/{shard}/{name}"
            if fs.exists(path):
                total += int(fs.du(path, total=True))
    return total


def summary(url: str) -> dict[str, Any]:
    """Episodes, frames, shards, success rate, mean length, bytes/frame on disk, objects."""
    ds = open_dataset(url)
    n = len(ds.episodes)
    frames = ds.num_frames
    cfg = ds.config
    world = cfg.get("world", {})
    objects = sorted({o for e in ds.episodes for o in e.objects})
    rgb_mask = _disk_bytes(ds, ("rgb", "mask"))
    return {
        "url": ds.url,
        "read_engine": ds.read_engine,
        "episodes": n,
        "frames": frames,
        "shards": len(ds.shards),
        "success_rate": (sum(e.success for e in ds.episodes) / n) if n else 0.0,
        "mean_length": (sum(e.length for e in ds.episodes) / n) if n else 0.0,
        "bytes_per_frame": (rgb_mask / frames) if frames else 0.0,
        "bytes_per_frame_raw": int(world.get("height", 0)) * int(world.get("width", 0)) * 5,
        "objects_used": len(objects),
        "levels": list(ds.levels),
        "seed": ds.meta.get("seed"),
        "config": {
            "split": world.get("split"),
            "image": [world.get("height"), world.get("width")],
            "num_objects": world.get("num_objects"),
            "max_steps": world.get("max_steps"),
            "renderer": ds.meta.get("renderer"),
            "workers": cfg.get("workers"),
        },
        "versions": ds.meta.get("versions", {}),
    }


def contact_sheet(
    url: str, *, count: int = 16, cols: int = 4, tile: int = 180, ds: GraspDataset | None = None
) -> np.ndarray:
    """(rows·tile, cols·tile, 3) uint8: evenly spaced frames, mask overlaid, target outlined.

    ``ds``: ``url`` already opened (:func:`open_dataset`), not opened again."""
    import cv2

    from graspsrl.datasets.sheet import overlay_mask

    ds = open_dataset(url) if ds is None else ds
    if ds.num_frames == 0:
        from graspsrl.errors import DatasetError

        raise DatasetError(f"{url} has no committed frames to draw")
    idx = np.unique(np.linspace(0, ds.num_frames - 1, min(count, ds.num_frames)).astype(int))
    rows = (len(idx) + cols - 1) // cols
    sheet = np.full((rows * tile, cols * tile, 3), 255, np.uint8)
    for j, i in enumerate(idx):
        f = ds.frame(int(i))
        img = overlay_mask(f["rgb"], f["mask"], target_id=int(f["target"]))
        img = cv2.resize(img, (tile, tile), interpolation=cv2.INTER_AREA)
        ep, t = ds.locate(int(i))
        cv2.putText(img, f"ep{ep.index} t{t}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        r, c = divmod(j, cols)
        sheet[r * tile : (r + 1) * tile, c * tile : (c + 1) * tile] = img
    return sheet


def level_sheet_of(url: str, *, frame: int | None = None) -> np.ndarray:
    """The paper's figure of the levels for one frame (raw, L1, L2 pair, four L3 images)."""
    from graspsrl.datasets.sheet import level_sheet

    ds = open_dataset(url)
    if ds.num_frames == 0:
        from graspsrl.errors import DatasetError

        raise DatasetError(f"{url} has no committed frames to draw")
    if frame is None:  # a frame in the middle of the first episode: arm near the target
        ep = ds.episodes[0]
        frame = ep.start + ep.length // 2
    f = ds.frame(frame)
    return level_sheet(f["rgb"], f["mask"], robot_ids=ds.robot_ids, target_id=int(f["target"]))
