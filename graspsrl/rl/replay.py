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

Persistence: one safetensors file holding the filled rows of every array plus, in its
metadata, a JSON record of the format, capacity, write cursor, size and the sampling
generator's state — so a resumed run samples exactly what the uninterrupted one would.
No pickle: the file format has no code path for it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, NamedTuple, Self

import numpy as np
import torch
from safetensors.numpy import load_file, save_file

from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.networks import ACTION_DIM, LATENT_DIM, STATE_DIM

_FORMAT = "graspsrl.replay/1"
_IMAGE_FORMAT = "graspsrl.image_replay/1"
IMAGE_SIZE = 128
"""Side of a level image (the disentangle contract: (C, 128, 128))."""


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


Field = tuple[tuple[int, ...], type]
"""A field's per-transition shape and numpy dtype."""


class RingReplay:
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
        self._cursor = 0  # next row to write
        self._size = 0
        self.inserted = 0
        """Transitions ever inserted (overwritten ones included)."""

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

    def extend(self, transitions: Mapping[str, Any]) -> None:
        """Insert one transition (each field's shape) or N of them (N, ...), by field name.

        The keys must be exactly the fields of ``batch_type`` (what a robot's episode
        message carries); ``add`` is the same with one argument per field.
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
        self._cursor = (self._cursor + n) % self.capacity
        self._size = min(self._size + n, self.capacity)
        self.inserted += n

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled rows of every field, in storage order: read-only views ``(len, ...)``."""
        out = {}
        for key, array in self._data.items():
            view = array[: self._size]
            view.flags.writeable = False
            out[key] = view
        return out

    def sample(self, batch_size: int) -> Any:
        """``batch_size`` transitions drawn uniformly with replacement, as torch tensors."""
        if self._size == 0:
            raise ValueError("replay.sample: the replay is empty")
        idx = self.rng.integers(0, self._size, size=batch_size)  # (B,)
        return self.batch_type(*(torch.from_numpy(self._data[k][idx]) for k in self._fields))

    def save(self, path: str | Path) -> None:
        """Write the filled rows and the sampling state to one safetensors file."""
        meta: dict[str, Any] = {
            "format": self.format,
            "capacity": self.capacity,
            "warmup": self.warmup,
            "cursor": self._cursor,
            "size": self._size,
            "inserted": self.inserted,
            "rng": self.rng.bit_generator.state,
        }
        tensors = {k: np.ascontiguousarray(a[: self._size]) for k, a in self._data.items()}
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
        if meta.get("format") != cls.format or set(arrays) != set(cls.batch_type._fields):
            kind = "an image replay" if cls.format == _IMAGE_FORMAT else "a latent replay"
            raise ArtifactError(f"{p} is not {kind} file ({cls.format})")
        replay = cls._like(arrays, meta["capacity"], meta["warmup"])
        size = meta["size"]
        for k, a in arrays.items():
            if a.shape[0] != size:
                raise ArtifactError(f"replay file {p}: {k} has {a.shape[0]} rows, expected {size}")
            replay._data[k][:size] = a
        replay._size, replay._cursor, replay.inserted = size, meta["cursor"], meta["inserted"]
        replay.rng.bit_generator.state = meta["rng"]
        return replay


class Replay(RingReplay):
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
        f32 = np.float32
        fields: dict[str, Field] = {
            "latent": ((latent_dim,), f32),
            "state": ((state_dim,), f32),
            "action": ((action_dim,), f32),
            "reward": ((), f32),
            "discount": ((), f32),
            "next_latent": ((latent_dim,), f32),
            "next_state": ((state_dim,), f32),
        }
        super().__init__(capacity, warmup=warmup, seed=seed, fields=fields)

    def add(
        self,
        latent: np.ndarray,
        state: np.ndarray,
        action: np.ndarray,
        reward: float | np.ndarray,
        discount: float | np.ndarray,
        next_latent: np.ndarray,
        next_state: np.ndarray,
    ) -> None:
        """Insert one transition (shapes as in :class:`Batch` without B) or N of them (N, ...)."""
        self.extend(
            {
                "latent": latent,
                "state": state,
                "action": action,
                "reward": reward,
                "discount": discount,
                "next_latent": next_latent,
                "next_state": next_state,
            }
        )

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement, as float32 tensors."""
        batch: Batch = super().sample(batch_size)
        return batch

    @classmethod
    def _like(cls, arrays: dict[str, np.ndarray], capacity: int, warmup: int) -> Replay:
        return cls(
            capacity,
            warmup=warmup,
            latent_dim=arrays["latent"].shape[1],
            state_dim=arrays["state"].shape[1],
            action_dim=arrays["action"].shape[1],
        )


class ImageReplay(RingReplay):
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
        f32, image = np.float32, (channels, image_size, image_size)
        fields: dict[str, Field] = {
            "obs": (image, np.uint8),
            "state": ((state_dim,), f32),
            "action": ((action_dim,), f32),
            "reward": ((), f32),
            "discount": ((), f32),
            "next_obs": (image, np.uint8),
            "next_state": ((state_dim,), f32),
        }
        self.channels = channels
        super().__init__(capacity, warmup=warmup, seed=seed, fields=fields)

    def add(
        self,
        obs: np.ndarray,
        state: np.ndarray,
        action: np.ndarray,
        reward: float | np.ndarray,
        discount: float | np.ndarray,
        next_obs: np.ndarray,
        next_state: np.ndarray,
    ) -> None:
        """Insert one transition (shapes of :class:`ImageBatch` without B) or N (N, ...)."""
        self.extend(
            {
                "obs": obs,
                "state": state,
                "action": action,
                "reward": reward,
                "discount": discount,
                "next_obs": next_obs,
                "next_state": next_state,
            }
        )

    def sample(self, batch_size: int) -> ImageBatch:
        """``batch_size`` transitions drawn uniformly with replacement (uint8 images)."""
        batch: ImageBatch = super().sample(batch_size)
        return batch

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
