"""``export_hdf5(config, src, out)``: a graspsrl dataset in robomimic's HDF5 layout (h5py).

```
FILE.hdf5
├── data                         attrs: total = Σ num_samples, env_args (JSON string),
│   │                                   graspsrl (JSON: source, its metadata, this config)
│   ├── demo_0                   source episode 0; attrs: num_samples = L (its steps),
│   │   │                               episode, success, target, seed, objects (JSON)
│   │   ├── obs/agentview_image  (L,H,W,3)       uint8    x_t, t = 0 .. L-1 (raw RGB)
│   │   ├── obs/mask             (L,H,W)         int16    body id per pixel, -1 background
│   │   ├── obs/state            (L,2)           float32  gripper open [0/1], height [m]
│   │   ├── obs/<Lk>             (L,128,128,C)   uint8    level tensor, channel-last
│   │   ├── next_obs/<key>       the same keys for x_{t+1} (its last row is x_T)
│   │   ├── actions              (L,6)           float32  (x, y, z, yaw, gripper, terminate)
│   │   ├── rewards              (L,)            float32
│   │   └── dones                (L,)            uint8    1 on the episode's last step
│   └── demo_1 …
└── mask
    ├── train                    (E_train,) bytes  demo names, ascending
    └── valid                    (E_valid,) bytes
```

One row per *step*, as robomimic expects (``num_samples`` = L, the source episode's
length); the source's ``L + 1`` frames are all there, since ``next_obs`` row ``L-1`` is the
terminal observation. Levels are every materialized level unless ``levels`` names some;
they are stored channel-last like every robomimic image (``obs/L3[t] ==
ds.level("L3", ·).transpose(1, 2, 0)``), so robomimic's ``rgb`` modality reads them as
is. There is no ``states`` array (robomimic's simulator states are MuJoCo's; pybullet
scenes are re-created from the episode's ``seed`` instead). ``env_args`` is
``{"env_name": "graspsrl/ClutterGrasp-v0", "type": 2 (robomimic's gym type), "env_kwargs":
the world config}``.

The train/valid split is by episode and deterministic: a permutation of the episodes from
``np.random.default_rng(split_seed)``; its first ``round(valid_fraction · E)`` (at least
one when ``E >= 2`` and the fraction is positive, never all) are ``valid``.

Arrays are chunked one frame per chunk and compressed (gzip by default: every HDF5 reader
has it; lzf is faster but h5py-only). The file appears atomically (written under a hidden
name beside ``out``, then renamed).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspsrl.config import require, to_dict
from graspsrl.core.lock import writer_locked
from graspsrl.datasets.disentangle import LEVELS
from graspsrl.datasets.export_lerobot import (
    check_new_path,
    open_source,
    require_episodes,
    require_levels,
)
from graspsrl.datasets.reader import GraspDataset
from graspsrl.versions import package_versions

ENV_NAME = "graspsrl/ClutterGrasp-v0"
ROBOMIMIC_GYM_TYPE = 2
"""robomimic's ``EnvType.GYM_TYPE``."""
RGB_KEY = "agentview_image"
COMPRESSIONS = ("gzip", "lzf", "none")

OnEpisode = Callable[[int, int], None]


@dataclass(frozen=True)
class HDF5ExportConfig:
    """What ``graspsrl export hdf5`` writes."""

    levels: tuple[str, ...] | None = None
    """Levels to add under ``obs/``/``next_obs/``; ``None``: every materialized level."""
    compression: str = "gzip"
    """HDF5 filter of every array: gzip, lzf or none."""
    gzip_level: int = 4
    """gzip level (1 fastest .. 9 smallest)."""
    valid_fraction: float = 0.1
    """Share of episodes in ``mask/valid``."""
    split_seed: int = 0
    """Seed of the episode permutation that makes the train/valid split."""

    def __post_init__(self) -> None:
        for lv in self.levels or ():
            require(lv in LEVELS, f"unknown level {lv!r}; known: {', '.join(LEVELS)}")
        if self.levels is not None:
            require(len(set(self.levels)) == len(self.levels), "levels must not repeat")
        require(
            self.compression in COMPRESSIONS,
            f"unknown compression {self.compression!r}; known: {', '.join(COMPRESSIONS)}",
        )
        require(1 <= self.gzip_level <= 9, f"gzip_level must be in 1..9, got {self.gzip_level}")
        require(
            0.0 <= self.valid_fraction < 1.0,
            f"valid_fraction must be in [0, 1), got {self.valid_fraction}",
        )


@dataclass(frozen=True)
class HDF5Result:
    """What an export wrote."""

    out: Path
    demos: int
    samples: int
    train: tuple[str, ...]
    valid: tuple[str, ...]
    keys: tuple[str, ...]
    seconds: float
    bytes: int


def demo_name(k: int) -> str:
    """robomimic demo group name of source episode ``k``."""
    return f"demo_{k}"


def split_episodes(n: int, valid_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Deterministic ``(train, valid)`` episode indices (each ascending) of ``n`` episodes."""
    n_valid = round(valid_fraction * n)
    if valid_fraction > 0 and n >= 2:
        n_valid = min(max(n_valid, 1), n - 1)
    order = np.random.default_rng(seed).permutation(n)
    valid = sorted(int(i) for i in order[:n_valid])
    train = sorted(int(i) for i in order[n_valid:])
    return train, valid


def _filters(cfg: HDF5ExportConfig) -> dict[str, Any]:
    if cfg.compression == "gzip":
        return {"compression": "gzip", "compression_opts": cfg.gzip_level}
    if cfg.compression == "lzf":
        return {"compression": "lzf"}
    return {}


def _obs_arrays(arrs: dict[str, np.ndarray], levels: tuple[str, ...]) -> dict[str, np.ndarray]:
    """robomimic obs keys -> the episode's L+1 frames (channel-last images)."""
    obs = {RGB_KEY: arrs["rgb"], "mask": arrs["mask"], "state": arrs["state"]}
    for lv in levels:
        obs[lv] = np.ascontiguousarray(arrs[f"levels/{lv}"].transpose(0, 2, 3, 1))
    return obs


def _write_demo(
    group: Any, ds: GraspDataset, k: int, levels: tuple[str, ...], filters: dict
) -> int:
    """Write source episode ``k`` into ``group``; return its number of samples (steps)."""
    ep = ds.episodes[k]
    names = ("rgb", "mask", "state", "action", "reward", "done") + tuple(
        f"levels/{lv}" for lv in levels
    )
    arrs = ds.episode_arrays(k, names)
    n = ep.length
    for key, frames in _obs_arrays(arrs, levels).items():
        chunks = (1,) + frames.shape[1:]
        group.create_dataset(f"obs/{key}", data=frames[:n], chunks=chunks, **filters)
        group.create_dataset(f"next_obs/{key}", data=frames[1 : n + 1], chunks=chunks, **filters)
    group.create_dataset("actions", data=np.asarray(arrs["action"][:n], np.float32), **filters)
    group.create_dataset("rewards", data=np.asarray(arrs["reward"][:n], np.float32), **filters)
    group.create_dataset("dones", data=np.asarray(arrs["done"][:n], np.uint8), **filters)
    group.attrs["num_samples"] = n
    group.attrs["episode"] = ep.index
    group.attrs["success"] = bool(ep.success)
    group.attrs["target"] = ep.target
    group.attrs["seed"] = ep.seed
    group.attrs["objects"] = json.dumps(list(ep.objects))
    return n


@writer_locked("out")
def export_hdf5(
    cfg: HDF5ExportConfig,
    src: str | Path,
    out: str | Path,
    *,
    on_episode: OnEpisode | None = None,
) -> HDF5Result:
    """Write the committed episodes of ``src`` (dataset or RL run) as robomimic HDF5 at ``out``.

    ``out`` must not exist. ``on_episode(done, total)`` is called after each demo. Raises
    :class:`~graspsrl.errors.DatasetError` for a bad source or an unmaterialized level.
    """
    import h5py

    out = Path(out)
    check_new_path(out, "output file")
    ds = open_source(src)
    require_episodes(ds)
    levels = tuple(ds.levels) if cfg.levels is None else cfg.levels
    require_levels(ds, levels)
    train, valid = split_episodes(len(ds.episodes), cfg.valid_fraction, cfg.split_seed)
    filters = _filters(cfg)
    env_args = {
        "env_name": ENV_NAME,
        "type": ROBOMIMIC_GYM_TYPE,
        "env_kwargs": ds.config.get("world", {}),
    }
    provenance = {
        "source": ds.url,
        "source_meta": ds.meta,
        "export": {**to_dict(cfg), "levels": list(levels)},
        "versions": package_versions(("h5py",)),
    }

    t0 = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    total = 0
    try:
        with h5py.File(tmp, "w") as f:
            data = f.create_group("data")
            for k in range(len(ds.episodes)):
                total += _write_demo(data.create_group(demo_name(k)), ds, k, levels, filters)
                if on_episode is not None:
                    on_episode(k + 1, len(ds.episodes))
            data.attrs["total"] = total
            data.attrs["env_args"] = json.dumps(env_args)
            data.attrs["graspsrl"] = json.dumps(provenance, default=str)
            for name, idx in (("train", train), ("valid", valid)):
                names = np.array([demo_name(i).encode() for i in idx], dtype="S")
                f.create_dataset(f"mask/{name}", data=names)
        check_new_path(out, "output file")
        tmp.rename(out)
    finally:
        tmp.unlink(missing_ok=True)
    keys = (RGB_KEY, "mask", "state") + levels
    return HDF5Result(
        out=out,
        demos=len(ds.episodes),
        samples=total,
        train=tuple(demo_name(i) for i in train),
        valid=tuple(demo_name(i) for i in valid),
        keys=keys,
        seconds=time.perf_counter() - t0,
        bytes=out.stat().st_size,
    )
