"""The on-disk layout of a graspsrl dataset (Zarr v3), format ``graspsrl.dataset/1.5``.

```
DATA/                                   root group; attrs["graspsrl"] = DatasetMeta (JSON)
│                                       meta["shards"] = ["w000", …]: the manifest (1.2)
├── README.md, sheet.png                the dataset card and its contact sheet (1.2)
└── shards/
    └── w000/                           one group per writer, written by that writer only
        │  attrs["graspsrl_shard"] = {"worker", "seed", "committed": E, "slot_frames": S,
        │                             "bytes": {array: bytes of its E committed slots}}
        ├── rgb        (N,H,W,3) uint8  chunks (1,H,W,3), shards (S,H,W,3)   N = slots·S
        ├── mask       (N,H,W)   int16  body id per pixel (-1 background)
        ├── state      (N,2)  float32   (gripper open flag, gripper height [m])
        ├── action     (N,6)  float32   (x, y, z, yaw, gripper, terminate) in [-1, 1]
        ├── reward     (N,)   float32   r_t of the step taken from frame t
        ├── done       (N,)   bool      the step taken from frame t ended the episode
        ├── terminated (N,)   bool      ... and ended it in a terminal state      since 1.4
        ├── target     (N,)   int32     target body id
        ├── truth/gripper_pose (N,4) float32  (x, y, z [m], yaw [rad])   evaluation only
        ├── truth/target_pose  (N,7) float32  (x, y, z, qx, qy, qz, qw)   evaluation only
        ├── truth/grasped      (N,)  bool     target held above the lift height
        ├── truth/held_id      (N,)  int32    body the pads hold (-1: none)      since 1.1
        ├── episodes/{length,success,target,seed,checksum} (E_cap,)  the episode table
        ├── episodes/policy    (E_cap,) int16  index into meta["policies"]          since 1.3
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

Format versions (root attrs ``format = "graspsrl.dataset/<major>.<minor>"``): a minor bump
only adds arrays or fields, so a reader reads every older minor of its major (arrays added
later are simply absent, see :data:`ADDED_IN`) and a newer minor with a warning; another
major is refused. Datasets written before the field existed carry ``schema_version = 1``
only and are format 1.0.

- 1.0: the first layout.
- 1.1: ``truth/held_id`` (which body the gripper holds on every frame), so that level-0
  runs can relabel stored episodes with the paper's any-object success.
- 1.2: what a reader needs without directory listings (static HTTP servers, hubs): the
  root's ``shards`` manifest names the shard groups (written by the driver before any
  writer starts, so it never races a writer), and each shard's own record carries the
  ``bytes`` on disk of its committed slots (updated in the same atomic commit write);
  level arrays are found by name (``levels/L0..L3``). A ``README.md`` dataset card and its
  ``sheet.png`` sit at the root, generated from the store (:mod:`graspsrl.datasets.card`).
  Older datasets are read by listing their shard groups (local paths only).
- 1.3: which policy played each episode (``episodes/policy``, an index into the root's
  ``policies`` list of ``{"name", "noise"}``: a dataset may mix the expert and the scripts,
  as robomimic ships proficient and multi-operator tiers), and the root's ``world_version``
  (the named world the episodes were played in, also in ``config.world``). An older dataset's
  episodes read as its collection policy (``scripted``) and its world as ``v1``.
- 1.4: ``terminated``, so that terminations and truncations are told apart (Gymnasium's
  ``terminated`` / ``truncated``, Minari's ``terminations`` / ``truncations``): the step
  ended the episode by the policy's stop (``e > 0.5``), a success, or a collision; a
  ``done`` step that is not ``terminated`` ran out of time (step ``max_steps``). The
  terminal frame ``x_T`` (``done`` True) repeats the last step's value. Older datasets
  derive it where their data allow (:func:`derive_terminated`).
- 1.5: every array (frames, episode table, levels) ends its codec chain with zarr v3's
  ``crc32c``, so each stored chunk carries a checksum and a flipped or torn chunk is an
  error, never other numbers; every chunk of a written slot is stored, empty ones too
  (``write_empty_chunks``), so a missing chunk object is damage. Older datasets are read
  as before; ``validate`` says what it cannot check in them (:data:`CHUNK_CHECKSUMS`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

SCHEMA_VERSION = 1
"""The format's major version (the root attrs' ``schema_version``, kept for 1.0 readers)."""
FORMAT_NAME = "graspsrl.dataset"
FORMAT_VERSION = (1, 5)
FORMAT = f"{FORMAT_NAME}/{FORMAT_VERSION[0]}.{FORMAT_VERSION[1]}"
META_KEY = "graspsrl"
SHARD_KEY = "graspsrl_shard"
LEVEL_KEY = "graspsrl_level"
SHARDS = "shards"
MANIFEST = "shards"
"""Root-meta key of the shard manifest (a sorted list of shard group names), since 1.2."""
CARD = "README.md"
SHEET = "sheet.png"

# Frame arrays: name -> (dtype, trailing shape builder, dimension names)
FRAME_ARRAYS = ("rgb", "mask", "state", "action", "reward", "done", "terminated", "target")
TRUTH_ARRAYS = ("truth/gripper_pose", "truth/target_pose", "truth/grasped", "truth/held_id")
EPISODE_FIELDS = ("length", "success", "target", "seed", "checksum")
ALL_FRAME_ARRAYS = FRAME_ARRAYS + TRUTH_ARRAYS
HELD_ID_SINCE = (1, 1)
TERMINATED_SINCE = (1, 4)
ADDED_IN: dict[str, tuple[int, int]] = {
    "truth/held_id": HELD_ID_SINCE,
    "terminated": TERMINATED_SINCE,
}
"""Frame arrays that a minor version added, with that version (absent from older ones)."""
EPISODE_ADDED_IN: dict[str, tuple[int, int]] = {"policy": (1, 3)}
"""Episode-table columns that a minor version added (``episodes/<name>``)."""
POLICIES_KEY = "policies"
"""Root-meta key of the list of policies (``{"name", "noise"}``) episodes index, since 1.3."""
DEFAULT_POLICIES = [{"name": "scripted", "noise": 0.05}]
"""What an older dataset's episodes were played by (collection was scripted only)."""


class EpisodeRecord(NamedTuple):
    """One committed episode: a row of a shard's episode table, as a reader lists it.
    ``start`` is the global index of its first frame."""

    index: int  # type: ignore[assignment]  # a field named like tuple.index, as in the schema
    shard: str
    start: int
    length: int
    success: bool
    target: int
    objects: tuple[int, ...]
    seed: int
    slot: int  # episode index within its shard (its frames live in slot·S ..)
    checksum: int
    policy: str = "scripted"  # the policy that played it (meta["policies"]; format 1.3)
CHUNK_CHECKSUMS = (1, 5)
"""The format version since which every chunk carries a crc32c and every chunk is stored."""


def parse_format(meta: dict[str, Any], url: str) -> tuple[int, int]:
    """``(major, minor)`` of a dataset's root attrs; 1.0 when only ``schema_version`` is set.

    Raises :class:`~graspsrl.errors.DatasetError` for a malformed string or another major
    version than this graspsrl's; a newer minor is returned (the caller warns).
    """
    from graspsrl.errors import DatasetError

    ours = f"{FORMAT_VERSION[0]}.{FORMAT_VERSION[1]}"
    text = meta.get("format")
    if text is None:
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise DatasetError(
                f"{url} has schema version {meta.get('schema_version')!r}; "
                f"this graspsrl reads format {ours}"
            )
        return (1, 0)
    name, _, version = str(text).partition("/")
    major, _, minor = version.partition(".")
    if name != FORMAT_NAME or not major.isdigit() or not minor.isdigit():
        raise DatasetError(f"{url} has an unknown format {text!r}; this graspsrl reads {FORMAT}")
    if int(major) != FORMAT_VERSION[0]:
        raise DatasetError(
            f"{url} is dataset format {major}.{minor}; this graspsrl reads format {ours} "
            f"(major {FORMAT_VERSION[0]} only)"
        )
    return int(major), int(minor)


def frame_arrays(version: tuple[int, int]) -> tuple[str, ...]:
    """The frame arrays a dataset of format ``version`` holds (later additions left out)."""
    return tuple(n for n in ALL_FRAME_ARRAYS if ADDED_IN.get(n, (0, 0)) <= version)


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
        "terminated": ("bool", (), ("frame",)),
        "target": ("int32", (), ("frame",)),
        "truth/gripper_pose": ("float32", (4,), ("frame", "pose")),
        "truth/target_pose": ("float32", (7,), ("frame", "pose")),
        "truth/grasped": ("bool", (), ("frame",)),
        "truth/held_id": ("int32", (), ("frame",)),
    }


def derive_terminated(action: Any, success: bool, length: int, max_steps: int) -> tuple[bool, bool]:
    """``(terminated, known)`` of an episode stored before 1.4, from what it recorded.

    ``action`` (L, 6) are its actions, ``length`` = L. The last step terminated when the
    policy stopped (``action[L-1, 5] > 0.5``), when it succeeded, or when it ended before
    ``max_steps`` (only a termination ends an episode early: a collision). An episode of
    ``max_steps`` steps that neither stopped nor succeeded ran out of time *or* collided on
    its last step, which no stored array tells apart: ``(False, False)``, read as a
    truncation and reported as unknown.
    """
    if length < 1:
        return True, True
    stop = float(action[length - 1][5]) > 0.5
    if stop or success or length < max_steps:
        return True, True
    return False, False


def shard_name(worker: int) -> str:
    return f"w{worker:03d}"


def slot_key(arr: Any, slot: int) -> str:
    """Store key of the object holding episode slot ``slot`` of frame/level array ``arr``
    (one Zarr shard, or one chunk for the small arrays), e.g. ``shards/w000/rgb/c/3/0/0/0``."""
    coords = (slot,) + (0,) * (len(arr.shape) - 1)
    return f"{arr.path}/{arr.metadata.encode_chunk_key(coords)}"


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
