"""Synthetic episodes for writer/reader tests that do not need the simulator."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graspsrl.datasets import schema
from graspsrl.datasets.writer import EpisodeData, ShardWriter, create_dataset

H = W = 32
SLOT = 6  # T = 5


def make_episode(seed: int, length: int | None = None) -> EpisodeData:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, SLOT)) if length is None else length
    return EpisodeData(
        rgb=rng.integers(0, 256, (n + 1, H, W, 3), dtype=np.uint8),
        mask=rng.integers(-1, 8, (n + 1, H, W)).astype(np.int16),
        state=rng.random((n + 1, 2), dtype=np.float32),
        action=rng.uniform(-1, 1, (n, 6)).astype(np.float32),
        reward=np.full(n, -0.05, np.float32),
        done=np.eye(1, n, n - 1, dtype=bool)[0],
        target=int(rng.integers(2, 8)),
        gripper_pose=rng.random((n + 1, 4), dtype=np.float32),
        target_pose=rng.random((n + 1, 7), dtype=np.float32),
        grasped=np.zeros(n + 1, bool),
        success=bool(rng.integers(0, 2)),
        objects=(3, 4, 5),
        seed=seed,
    )


def meta() -> dict:
    return {
        "format": schema.FORMAT,
        "schema_version": schema.SCHEMA_VERSION,
        "kind": "dataset",
        "config": {"world": {"height": H, "width": W, "max_steps": SLOT - 1}, "workers": 1},
        "seed": 0,
        "slot_frames": SLOT,
        "camera": {},
        "split": {"train": [], "test": []},
        "renderer": "tiny",
        "robot_ids": [1],
        "versions": {},
    }


def write_dataset(path: Path, episodes_per_shard: tuple[int, ...] = (3, 2)) -> list[EpisodeData]:
    create_dataset(path, meta())
    out = []
    for k, n in enumerate(episodes_per_shard):
        w = ShardWriter(path, worker=k, height=H, width=W, slot_frames=SLOT, max_objects=4)
        for e in range(n):
            ep = make_episode(100 * k + e)
            w.append(ep)
            out.append(ep)
    return out
