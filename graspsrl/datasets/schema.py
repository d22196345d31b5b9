"""The on-disk layout of a graspsrl dataset (Zarr v3), version 1.

```
DATA/                                   root group; attrs["graspsrl"] = DatasetMeta (JSON)
└── shards/
    └── w000/                           one group per writer, written by that writer only
        │  attrs["graspsrl_shard"] = {"worker", "seed", "committed": E, "slot_frames": S}
        ├── rgb        (N,H,W,3) uint8  chunks (1,H,W,3), shards (S,H,W,3)   N = slots·S
        ├── mask       (N,H,W)   int16  body id per pixel (-1 background)
        ├── state      (N,2)  float32   (gripper open flag, gripper height [m])
        ├── action     (N,6)  float32   (x, y, z, yaw, gripper, terminate) in [-1, 1]
        ├── reward     (N,)   float32   r_t of the step taken from frame t
        ├── done       (N,)   bool      the step taken from frame t ended the episode
        ├── target     (N,)   int32     target body id
        ├── truth/gripper_pose (N,4) float32  (x, y, z [m], yaw [rad])   evaluation only
        ├── truth/target_pose  (N,7) float32  (x, y, z, qx, qy, qz, qw)   evaluation only
        ├── truth/grasped      (N,)  bool     target held above the lift height
        ├── episodes/{length,success,target,seed,checksum} (E_cap,)  the episode table
        ├── episodes/objects   (E_cap, O) int16  random_urdfs indices in the bin (-1 pad)
        └── levels/Lk  (N,C,128,128) uint8     written by `preprocess`, same slots
```

Episode e of a shard owns the *slot* of frames ``[e·S, e·S + length]`` (S = ``slot_frames`` =
T+1): frames 0..length-1 hold x_t with a_t, r_t, done_t; frame ``length`` holds x_T with a
zero action, reward 0 and done True, so every (x_t, a_t, x_{t+1}) is recoverable, the last
step included. Slot s is exactly Zarr shard s of every frame array, so an episode is written
as whole shards, never read-modify-written.

Commit protocol (one writer per shard group): write the episode's frame shards, then its
episode-table row, then bump ``committed`` in the shard group's attrs. Zarr's local store
replaces each file atomically, so a kill at any moment leaves either the old or the new
``committed``; rows and slots past ``committed`` are invisible and get overwritten on resume.
"""

from __future__ import annotations

from typing import Any

SCHEMA_VERSION = 1
META_KEY = "graspsrl"
SHARD_KEY = "graspsrl_shard"
LEVEL_KEY = "graspsrl_level"
SHARDS = "shards"

# Frame arrays: name -> (dtype, trailing shape builder, dimension names)
FRAME_ARRAYS = ("rgb", "mask", "state", "action", "reward", "done", "target")
TRUTH_ARRAYS = ("truth/gripper_pose", "truth/target_pose", "truth/grasped")
EPISODE_FIELDS = ("length", "success", "target", "seed", "checksum")
ALL_FRAME_ARRAYS = FRAME_ARRAYS + TRUTH_ARRAYS


def frame_layout(
    height: int, width: int
) -> dict[str, tuple[str, tuple[int, ...], tuple[str, ...]]]:
    """Array name -> (dtype, per-frame shape, dimension names) for one shard group."""
    return {
        "rgb": ("uint8", (height, width, 3), ("frame", "y", "x", "channel")),
        "mask": ("int16", (height, width), ("frame", "y", "x")),
        "state": ("float32", (2,), ("frame", "state")),
        "action": ("float32", (6,), ("frame", "action")),
        "reward": ("float32", (), ("frame",)),
        "done": ("bool", (), ("frame",)),
        "target": ("int32", (), ("frame",)),
        "truth/gripper_pose": ("float32", (4,), ("frame", "pose")),
        "truth/target_pose": ("float32", (7,), ("frame", "pose")),
        "truth/grasped": ("bool", (), ("frame",)),
    }


def shard_name(worker: int) -> str:
    return f"w{worker:03d}"


def array(group: Any, key: str) -> Any:
    """``group[key]`` as a ``zarr.Array`` (KeyError when missing, DatasetError when a group)."""
    import zarr

    from graspsrl.errors import DatasetError

    node = group[key]
    if not isinstance(node, zarr.Array):
        raise DatasetError(f"{key} is a group, expected an array")
    return node


def attrs(node: Any, key: str) -> dict[str, Any]:
    """The JSON object stored under ``node.attrs[key]`` as a plain dict."""
    value = node.attrs[key]
    if not isinstance(value, dict):
        from graspsrl.errors import DatasetError

        raise DatasetError(f"attrs {key!r} is not a JSON object")
    return dict(value)
