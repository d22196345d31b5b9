"""PyTorch views of a dataset: frames or (x_t, a_t, x_{t+1}) transitions of a level.

Items are dicts of tensors (keys in ``docs/dev/interfaces.md``):
frames: ``x`` uint8 (C,128,128) (or (H,W,3) rgb for ``level=None``), ``state`` (2,),
``gripper_pos`` (3,) [m], ``target_pos`` (3,) [m], ``episode``; transitions add
``action`` (6,), ``reward`` (), ``done`` (), ``x_next``, ``state_next`` (2,).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch.utils.data import Dataset

from graspsrl.errors import ConfigError

if TYPE_CHECKING:
    from graspsrl.datasets.reader import GraspDataset

KINDS = ("frames", "transitions")


class LevelDataset(Dataset):
    """Frames or transitions of the chosen episodes; reopens the store lazily per process."""

    def __init__(
        self,
        ds: GraspDataset,
        *,
        level: str | None,
        kind: str = "frames",
        episodes: Sequence[int] | None = None,
    ) -> None:
        if kind not in KINDS:
            raise ConfigError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
        if level is not None:
            ds._require_level(level)
        self.url = ds.url
        self.level = level
        self.kind = kind
        self._ds: GraspDataset | None = ds
        chosen = range(len(ds.episodes)) if episodes is None else episodes
        index: list[tuple[int, int]] = []  # (episode, t)
        for k in chosen:
            ep = ds.episodes[k]
            n = ep.length if kind == "transitions" else ep.length + 1
            index.extend((k, t) for t in range(n))
        self.index = np.asarray(index, dtype=np.int64).reshape(-1, 2)
        self._small: dict[str, dict[str, np.ndarray]] = {}

    def _small_arrays(self, shard: str) -> dict[str, np.ndarray]:
        """A shard's per-frame vectors (state, action, truth, …), read once per process.

        They are a few dozen bytes per frame, so each item then costs one read: its image.
        """
        if shard not in self._small:
            ds = self.ds
            rows = ds.shard_info(shard)["committed"] * ds.slot_frames
            names = ("state", "action", "reward", "done", "truth/gripper_pose", "truth/target_pose")
            self._small[shard] = {n: ds._read(shard, n, slice(0, rows)) for n in names}
        return self._small[shard]

    def __getstate__(self) -> dict[str, Any]:  # DataLoader workers reopen the store
        state = self.__dict__.copy()
        state["_ds"] = None
        state["_small"] = {}
        return state

    @property
    def ds(self) -> GraspDataset:
        if self._ds is None:
            from graspsrl.datasets.reader import open_dataset

            self._ds = open_dataset(self.url)
        return self._ds

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        k, t = (int(v) for v in self.index[i])
        ds = self.ds
        ep = ds.episodes[k]
        row = ep.slot * ds.slot_frames + t
        key = "rgb" if self.level is None else f"levels/{self.level}"
        rows = slice(row, row + 2) if self.kind == "transitions" else slice(row, row + 1)
        x = ds._read(ep.shard, key, rows)
        small = self._small_arrays(ep.shard)
        state = small["state"][rows]
        item = {
            "x": torch.from_numpy(x[0]),
            "state": torch.from_numpy(state[0].copy()),
            "gripper_pos": torch.from_numpy(small["truth/gripper_pose"][row, :3].copy()),
            "target_pos": torch.from_numpy(small["truth/target_pose"][row, :3].copy()),
            "episode": torch.tensor(k, dtype=torch.int64),
        }
        if self.kind == "transitions":
            item["action"] = torch.from_numpy(small["action"][row].copy())
            item["reward"] = torch.tensor(float(small["reward"][row]))
            item["done"] = torch.tensor(bool(small["done"][row]))
            item["x_next"] = torch.from_numpy(x[1])
            item["state_next"] = torch.from_numpy(state[1].copy())
        return item
