"""Uniform replays: latent transitions (``Replay``) or level images (``ImageReplay``).

Both are numpy ring buffers of ``capacity`` transitions with uniform sampling from their
own generator, and share one implementation (:class:`RingReplay`); they differ only in
the observation fields.

- :class:`Replay` (``--variant frozen``): robots encode each image with the frozen SRL
  encoder and insert ``(latent, state, action, reward, discount, next_latent,
  next_state)``, all float32. 256-d latents: ~2.1 KB per transition.
- :class:`ImageReplay` (``interleaved``, ``pure``: the learner trains the encoder, so it
  needs the pixels): ``(obs, state, action, reward, discount, next_obs, next_state)`` with
  ``obs``/``next_obs`` the uint8 level tensors ``(C, 128, 128)``. Memory: **C·128·128·2
  bytes per transition** (the two images; the other fields add 48 bytes) — 393 KB at L3
  (C = 12), 98 KB at L0/L1, so 10k L3 transitions take 3.9 GB. ``next_obs`` is stored,
  not looked up from the next row, so a row stays a self-contained transition (the
  terminal step has no next row) and overwriting keeps the latent replay's semantics.

``discount`` is the environment's: 0.0 on a terminal step (the grasp attempt, or step
15), 1.0 otherwise; the learner multiplies it by γ.

Persistence, incremental (:meth:`RingReplay.save_segments`): the rows are cut into
fixed-size segments (:data:`SEGMENT_BYTES` of rows each, the last one partial while the
ring fills), one safetensors file per segment, plus ``index.json`` (format, capacity,
cursor, size, inserted, the sampling generator's state, the segment size and each
segment's file, and a random id of the save) written atomically last::

    DIR/
      index.json                 the commit record: without it, DIR holds no replay
      seg_000000.safetensors     rows [0, S), every field
      seg_000001.safetensors     rows [S, 2S) ...

A save writes only the segments whose rows changed since the replay's last save (or
load); a ring that wraps dirties the segments it overwrites. The unchanged ones are
hard-linked from the previous checkpoint directory (``previous=``) when its index is the
one this replay last wrote, so a checkpoint costs the rows added since the last one, and
each checkpoint directory stays complete on its own. The older single-file format
(:meth:`RingReplay.save`: every filled row in one safetensors file, the same record in its
metadata) is still written and read. Either way a resumed run samples exactly what the
uninterrupted one would. No pickle: neither format has a code path for it.

Beside the fields, every row carries a ``scripted`` mark (uint8, saved as the ``scripted``
tensor of each segment or file): bit 0 (:data:`MARK_SCRIPTED`) where a scripted episode (the
``--prefill`` dataset or an online scripted episode) wrote it, bit 1 (:data:`MARK_SUCCESS`)
where that episode succeeded. ``bc_source: scripted`` clones the rows with bit 0,
``scripted-success`` those with both, ``success`` those with bit 1 (any episode that
succeeded, the actor's own included). A replay saved before the marks existed still loads,
with every mark 0 and ``marks_known`` False; one saved before the success bit has it 0.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, Generic, NamedTuple, Self, TypeVar

import numpy as np
import torch
from safetensors.numpy import load_file, save_file

from graspsrl.core.files import write_json_atomic
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.agent.networks import ACTION_DIM, LATENT_DIM, STATE_DIM

_FORMAT = "graspsrl.replay/1"
_IMAGE_FORMAT = "graspsrl.image_replay/1"
IMAGE_SIZE = 128
"""Side of a level image (the disentangle contract: (C, 128, 128))."""
SEGMENT_BYTES = 16 * 2**20
"""Bytes of rows per segment file (≈ 8000 latent transitions, ≈ 42 L3 image transitions)."""
INDEX_FILE = "index.json"
SCRIPTED_KEY = "scripted"
"""The per-row mark beside the fields in a saved replay: (N,) uint8, bit 0 = a scripted
episode's row, bit 1 = an episode that succeeded. Replays saved before it load with every
mark 0 and ``marks_known`` False."""
MARK_SCRIPTED = 1
MARK_SUCCESS = 2
MARKS = {
    "scripted": MARK_SCRIPTED,
    "scripted-success": MARK_SCRIPTED | MARK_SUCCESS,
    "success": MARK_SUCCESS,
}
"""The bits a row needs to be cloned under each ``bc_source`` that reads the marks."""


class Batch(NamedTuple):
    """A batch of B latent transitions, float32 torch tensors."""

    latent: torch.Tensor
    """(B, L) SRL latent of s_t."""
    state: torch.Tensor
    """(B, S) gripper state of s_t."""
    action: torch.Tensor
    """(B, A) action a_t in [-1, 1]."""
    reward: torch.Tensor
    """(B,) reward r_t."""
    discount: torch.Tensor
    """(B,) environment discount: 0 if s_{t+1} is terminal, else 1."""
    next_latent: torch.Tensor
    """(B, L) SRL latent of s_{t+1}."""
    next_state: torch.Tensor
    """(B, S) gripper state of s_{t+1}."""


class ImageBatch(NamedTuple):
    """A batch of B image transitions: uint8 images, float32 rest (torch tensors)."""

    obs: torch.Tensor
    """(B, C, 128, 128) uint8 level tensor x_t (scale on the learner: u / 127.5 − 1)."""
    state: torch.Tensor
    """(B, S) gripper state of s_t."""
    action: torch.Tensor
    """(B, A) action a_t in [-1, 1]."""
    reward: torch.Tensor
    """(B,) reward r_t."""
    discount: torch.Tensor
    """(B,) environment discount: 0 if s_{t+1} is terminal, else 1."""
    next_obs: torch.Tensor
    """(B, C, 128, 128) uint8 level tensor x_{t+1}."""
    next_state: torch.Tensor
    """(B, S) gripper state of s_{t+1}."""


B = TypeVar("B", bound=tuple[torch.Tensor, ...])
"""The batch type a replay samples."""

Field = tuple[tuple[int, ...], type]
"""A field's per-transition shape and numpy dtype."""


def transition_fields(
    obs: str, obs_field: Field, *, state_dim: int, action_dim: int
) -> dict[str, Field]:
    """The seven fields of a transition whose observation is called ``obs``, in order."""
    f32 = np.float32
    return {
        obs: obs_field,
        "state": ((state_dim,), f32),
        "action": ((action_dim,), f32),
        "reward": ((), f32),
        "discount": ((), f32),
        f"next_{obs}": obs_field,
        "next_state": ((state_dim,), f32),
    }


class RingReplay(Generic[B]):
    """Ring buffer of ``capacity`` transitions with uniform sampling from its own generator.

    Subclasses name their fields (``batch_type``) and give each a shape and dtype.
    ``add`` takes one transition or a stack of them (leading axis N); once full, the oldest
    rows are overwritten. ``ready`` is True once ``len(self) >= warmup``.
    """

    batch_type: ClassVar[type[Any]]
    format: ClassVar[str]

    def __init__(self, capacity: int, *, warmup: int, seed: int, fields: dict[str, Field]) -> None:
        if capacity < 1:
            raise ConfigError(f"replay capacity must be >= 1, got {capacity}")
        if not 0 <= warmup <= capacity:
            raise ConfigError(f"replay warmup must be in [0, {capacity}], got {warmup}")
        self.capacity = capacity
        self.warmup = warmup
        self.rng = np.random.default_rng(seed)
        self._fields = fields
        # np.zeros maps untouched pages lazily: a large image replay costs what it holds.
        self._data: dict[str, np.ndarray] = {
            k: np.zeros((capacity, *shape), dtype=dtype) for k, (shape, dtype) in fields.items()
        }
        self._scripted = np.zeros(capacity, dtype=np.uint8)
        """Per row: bit 0 if a scripted episode (the prefill, or an online scripted episode)
        wrote it, bit 1 if its episode succeeded; stored beside the fields as ``scripted``
        (see :meth:`sample_marked`)."""
        self.marks_known = True
        """False for a replay loaded from a file written before the marks existed."""
        self._cursor = 0  # next row to write
        self._size = 0
        self.inserted = 0
        """Transitions ever inserted (overwritten ones included)."""
        self.segment_rows = max(1, SEGMENT_BYTES // self.nbytes_per_transition)
        """Rows per segment file of :meth:`save_segments`."""
        self._dirty: set[int] = set()  # segments changed since the last save/load
        self._saved_index: dict[str, Any] | None = None  # the index of that save/load

    def __len__(self) -> int:
        return self._size

    @property
    def ready(self) -> bool:
        """True once the replay holds at least ``warmup`` transitions."""
        return self._size >= max(self.warmup, 1)

    @property
    def nbytes_per_transition(self) -> int:
        """Bytes one stored transition takes (every field)."""
        return sum(a[0].nbytes for a in self._data.values())

    def extend(
        self, transitions: Mapping[str, Any], *, scripted: bool = False, success: bool = False
    ) -> None:
        """Insert one transition (each field's shape) or N of them (N, ...), by field name.

        The keys must be exactly the fields of ``batch_type`` (what a robot's episode
        message carries); ``add`` is the same with one argument per field. ``scripted``
        marks the rows as the scripted policy's, ``success`` as an episode's that succeeded
        (:meth:`sample_marked` returns the marks).
        """
        if set(transitions) != set(self._fields):
            raise ValueError(
                f"replay.extend: fields {sorted(transitions)} differ from {sorted(self._fields)}"
            )
        first = next(iter(self._fields))
        values = transitions
        arrays: dict[str, np.ndarray] = {}
        for k, (_, dtype) in self._fields.items():
            a = np.asarray(values[k])
            if dtype == np.uint8 and a.dtype != np.uint8:
                raise ValueError(f"replay.add: {k} must be uint8, got {a.dtype}")
            arrays[k] = a.astype(dtype, copy=False)
        first_ndim = arrays[first].ndim
        single = first_ndim == len(self._fields[first][0])
        n = 1 if single else (arrays[first].shape[0] if first_ndim > 0 else 0)
        for k, a in arrays.items():
            shape = self._fields[k][0]
            expected = shape if single else (n, *shape)
            if a.shape != expected:
                raise ValueError(f"replay.add: {k} must have shape {expected}, got {a.shape}")
            if single:
                arrays[k] = a[None]
        rows: np.ndarray = (self._cursor + np.arange(n)) % self.capacity  # (N,)
        if n > self.capacity:  # only the newest `capacity` survive
            rows = rows[-self.capacity :]
            arrays = {k: a[-self.capacity :] for k, a in arrays.items()}
        for k, a in arrays.items():
            self._data[k][rows] = a
        self._scripted[rows] = (MARK_SCRIPTED if scripted else 0) | (MARK_SUCCESS if success else 0)
        self._dirty.update(np.unique(rows // self.segment_rows).tolist())
        self._cursor = (self._cursor + n) % self.capacity
        self._size = min(self._size + n, self.capacity)
        self.inserted += n

    def add(self, *values: Any, **named: Any) -> None:
        """:meth:`extend` with the fields as arguments: in ``batch_type``'s order, or by name.

        One transition (each field's shape) or N of them (N, ...).
        """
        if len(values) > len(self._fields):
            raise TypeError(f"replay.add takes {len(self._fields)} fields, got {len(values)}")
        self.extend({**dict(zip(self._fields, values, strict=False)), **named})

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled rows of every field, in storage order: read-only views ``(len, ...)``."""
        out = {}
        for key, array in self._data.items():
            view = array[: self._size]
            view.flags.writeable = False
            out[key] = view
        return out

    def sample(self, batch_size: int) -> B:
        """``batch_size`` transitions drawn uniformly with replacement, as torch tensors."""
        return self.sample_marked(batch_size)[0]

    def sample_marked(self, batch_size: int, which: str = "scripted") -> tuple[B, torch.Tensor]:
        """:meth:`sample` and the rows' marks: ``(batch, (B,) float32 in {0, 1})``, 1 where a
        row has the bits of ``which`` (:data:`MARKS`: ``scripted``, ``scripted-success``,
        ``success``).

        It draws the same rows as :meth:`sample` would from the same generator state.
        """
        need = MARKS[which]
        if self._size == 0:
            raise ValueError("replay.sample: the replay is empty")
        idx = self.rng.integers(0, self._size, size=batch_size)  # (B,)
        batch: B = self.batch_type(*(torch.from_numpy(self._data[k][idx]) for k in self._fields))
        marks = (self._scripted[idx] & need) == need  # (B,) bool
        return batch, torch.from_numpy(marks.astype(np.float32))

    @property
    def scripted_rows(self) -> int:
        """How many of the filled rows a scripted episode wrote."""
        return int((self._scripted[: self._size] & MARK_SCRIPTED).sum())

    def _record(self) -> dict[str, Any]:
        """The JSON record of both formats: shape of the ring, cursor and sampling state."""
        return {
            "format": self.format,
            "capacity": self.capacity,
            "warmup": self.warmup,
            "cursor": self._cursor,
            "size": self._size,
            "inserted": self.inserted,
            "rng": self.rng.bit_generator.state,
            # each field's row shape and dtype, so that an empty save (a checkpoint before the
            # first transition) rebuilds the same replay
            "fields": {
                k: {"shape": list(shape), "dtype": np.dtype(dtype).name}
                for k, (shape, dtype) in self._fields.items()
            },
        }

    def _segment_tensors(self, seg: int) -> dict[str, np.ndarray]:
        lo = seg * self.segment_rows
        hi = min(lo + self.segment_rows, self._size)
        out = {k: np.ascontiguousarray(a[lo:hi]) for k, a in self._data.items()}
        out[SCRIPTED_KEY] = np.ascontiguousarray(self._scripted[lo:hi])
        return out

    def save_segments(self, directory: str | Path, *, previous: str | Path | None = None) -> int:
        """Write the replay into ``directory`` as segments + ``index.json``; see module doc.

        Segments unchanged since this replay's last save are hard-linked from
        ``previous`` (the directory of that save) when its index is the one this replay
        wrote; otherwise, or where linking fails, they are written. Returns how many
        segment files were written (not linked).
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        segments = -(-self._size // self.segment_rows)  # ceil
        reusable: dict[int, Path] = {}
        if previous is not None and self._saved_index is not None:
            prev = Path(previous)
            try:
                prev_index = json.loads((prev / INDEX_FILE).read_text())
            except (OSError, json.JSONDecodeError):
                prev_index = None
            if prev_index == self._saved_index:
                for seg, name in enumerate(prev_index["segments"]):
                    if seg not in self._dirty:
                        reusable[seg] = prev / name
        names, written = [], 0
        for seg in range(segments):
            name = f"seg_{seg:06d}.safetensors"
            names.append(name)
            target = out / name
            target.unlink(missing_ok=True)
            if seg in reusable:
                try:
                    os.link(reusable[seg], target)
                    continue
                except OSError:
                    pass  # another filesystem, no hard links: write it
            save_file(self._segment_tensors(seg), str(target))
            written += 1
        index = {
            **self._record(),
            "segment_rows": self.segment_rows,
            "segments": names,
            "save_id": uuid.uuid4().hex,  # which save wrote it: equal records, other rows
        }
        write_json_atomic(out / INDEX_FILE, index)
        self._dirty.clear()
        self._saved_index = json.loads(json.dumps(index))  # as it reads back
        return written

    @classmethod
    def load_segments(cls, directory: str | Path) -> Self:
        """Rebuild a replay written by :meth:`save_segments`; else an ArtifactError."""
        d = Path(directory)
        try:
            index = json.loads((d / INDEX_FILE).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ArtifactError(f"cannot read replay index {d / INDEX_FILE}: {exc}") from None
        if not isinstance(index, dict) or index.get("format") != cls.format:
            raise ArtifactError(f"{d} is not {cls._kind()} directory ({cls.format})")
        parts: dict[str, list[np.ndarray]] = {}
        unmarked = False
        for name in index["segments"]:
            try:
                seg = load_file(str(d / name))
            except Exception as exc:  # noqa: BLE001 - any read error becomes one line
                raise ArtifactError(f"cannot read replay segment {d / name}: {exc}") from None
            if SCRIPTED_KEY not in seg and seg:  # a segment saved before the marks
                unmarked = True
                rows = next(iter(seg.values())).shape[0]
                seg[SCRIPTED_KEY] = np.zeros(rows, dtype=np.uint8)
            for k, a in seg.items():
                parts.setdefault(k, []).append(a)
        arrays = {k: np.concatenate(v) for k, v in parts.items()}
        replay = cls._restore(d, arrays, index)
        replay.marks_known = replay.marks_known and not unmarked
        replay.segment_rows = int(index["segment_rows"])
        replay._saved_index = index
        return replay

    @classmethod
    def _kind(cls) -> str:
        return "an image replay" if cls.format == _IMAGE_FORMAT else "a latent replay"

    @classmethod
    def _restore(cls, source: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Self:
        """A replay holding ``arrays`` (the filled rows) and the record ``meta``."""
        marks = arrays.pop(SCRIPTED_KEY, None)
        if not arrays and meta.get("size") == 0:  # saved before its first transition
            fields = meta.get("fields")
            if not isinstance(fields, dict):
                raise ArtifactError(
                    f"{source} is an empty replay saved without its field shapes (an older "
                    "version): nothing was learned yet, so remove the run's checkpoint/ to "
                    "start it over"
                )
            try:
                arrays = {
                    k: np.zeros((0, *f["shape"]), dtype=np.dtype(f["dtype"]))
                    for k, f in fields.items()
                }
            except (KeyError, TypeError, ValueError) as exc:
                raise ArtifactError(f"replay {source}: bad field record: {exc}") from None
        if set(arrays) != set(cls.batch_type._fields):
            raise ArtifactError(f"{source} is not {cls._kind()} ({cls.format})")
        replay = cls._like(arrays, meta["capacity"], meta["warmup"])
        size = meta["size"]
        for k, a in arrays.items():
            if a.shape[0] != size:
                raise ArtifactError(f"replay {source}: {k} has {a.shape[0]} rows, expected {size}")
            replay._data[k][:size] = a
        if marks is None:  # written before the marks: unknown, read as 0 (not scripted)
            replay.marks_known = size == 0
        elif marks.shape != (size,):
            raise ArtifactError(f"replay {source}: {SCRIPTED_KEY} has shape {marks.shape}")
        else:
            replay._scripted[:size] = marks
        replay._size, replay._cursor, replay.inserted = size, meta["cursor"], meta["inserted"]
        replay.rng.bit_generator.state = meta["rng"]
        replay._dirty.clear()
        return replay

    @classmethod
    def load_any(cls, path: str | Path) -> Self:
        """A segment directory (:meth:`save_segments`) or an older single file (:meth:`save`)."""
        return cls.load_segments(path) if Path(path).is_dir() else cls.load(path)

    def save(self, path: str | Path) -> None:
        """Write the filled rows and the sampling state to one safetensors file."""
        meta = self._record()
        tensors = {k: np.ascontiguousarray(a[: self._size]) for k, a in self._data.items()}
        tensors[SCRIPTED_KEY] = np.ascontiguousarray(self._scripted[: self._size])
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(f"{path}.tmp")
        save_file(tensors, str(tmp), metadata={"graspsrl": json.dumps(meta)})
        tmp.replace(path)

    @classmethod
    def _like(cls, arrays: dict[str, np.ndarray], capacity: int, warmup: int) -> Self:
        """An empty replay whose field shapes are those of the saved ``arrays``."""
        raise NotImplementedError

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """Rebuild a replay written by :meth:`save`; anything else is an ArtifactError."""
        p = Path(path)
        if not p.is_file():
            raise ArtifactError(f"replay file not found: {p}")
        try:
            from safetensors import safe_open

            with safe_open(str(p), framework="numpy") as f:
                meta = json.loads((f.metadata() or {})["graspsrl"])
            arrays = load_file(str(p))
        except Exception as exc:  # noqa: BLE001 - any read error becomes one line
            raise ArtifactError(f"cannot read replay file {p}: {exc}") from None
        if meta.get("format") != cls.format or set(arrays) - {SCRIPTED_KEY} != set(
            cls.batch_type._fields
        ):
            raise ArtifactError(f"{p} is not {cls._kind()} file ({cls.format})")
        return cls._restore(p, arrays, meta)


class Replay(RingReplay[Batch]):
    """The latent replay of ``--variant frozen``: float32 fields of :class:`Batch`."""

    batch_type = Batch
    format = _FORMAT

    def __init__(
        self,
        capacity: int,
        *,
        warmup: int = 0,
        seed: int = 0,
        latent_dim: int = LATENT_DIM,
        state_dim: int = STATE_DIM,
        action_dim: int = ACTION_DIM,
    ) -> None:
        latent = ((latent_dim,), np.float32)
        fields = transition_fields("latent", latent, state_dim=state_dim, action_dim=action_dim)
        super().__init__(capacity, warmup=warmup, seed=seed, fields=fields)

    @classmethod
    def _like(cls, arrays: dict[str, np.ndarray], capacity: int, warmup: int) -> Replay:
        return cls(
            capacity,
            warmup=warmup,
            latent_dim=arrays["latent"].shape[1],
            state_dim=arrays["state"].shape[1],
            action_dim=arrays["action"].shape[1],
        )


class ImageReplay(RingReplay[ImageBatch]):
    """The image replay of ``interleaved`` and ``pure``: uint8 level tensors, see module doc."""

    batch_type = ImageBatch
    format = _IMAGE_FORMAT

    def __init__(
        self,
        capacity: int,
        *,
        channels: int,
        warmup: int = 0,
        seed: int = 0,
        image_size: int = IMAGE_SIZE,
        state_dim: int = STATE_DIM,
        action_dim: int = ACTION_DIM,
    ) -> None:
        if channels < 1:
            raise ConfigError(f"image replay channels must be >= 1, got {channels}")
        image = ((channels, image_size, image_size), np.uint8)
        fields = transition_fields("obs", image, state_dim=state_dim, action_dim=action_dim)
        self.channels = channels
        super().__init__(capacity, warmup=warmup, seed=seed, fields=fields)

    @classmethod
    def _like(cls, arrays: dict[str, np.ndarray], capacity: int, warmup: int) -> ImageReplay:
        _, channels, size, _ = arrays["obs"].shape
        return cls(
            capacity,
            channels=channels,
            warmup=warmup,
            image_size=size,
            state_dim=arrays["state"].shape[1],
            action_dim=arrays["action"].shape[1],
        )
