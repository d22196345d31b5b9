"""A uniform replay of latent transitions (not images): a numpy ring buffer.

Robots encode each image with the frozen SRL encoder and insert
``(latent, state, action, reward, discount, next_latent, next_state)``; the learner samples
uniform batches as torch tensors. ``discount`` is the environment's: 0.0 on a terminal step
(the grasp attempt, or step 15), 1.0 otherwise; the learner multiplies it by γ.

Persistence: one safetensors file holding the filled rows of every array plus, in its
metadata, a JSON record of the capacity, the write cursor, the size and the sampling
generator's state — so a resumed run samples exactly what the uninterrupted one would.
No pickle: the file format has no code path for it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from safetensors.numpy import load_file, save_file

from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.networks import ACTION_DIM, LATENT_DIM, STATE_DIM

_FORMAT = "graspsrl.replay/1"


class Batch(NamedTuple):
    """A batch of B transitions, float32 torch tensors."""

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


_FIELDS = Batch._fields


class Replay:
    """Ring buffer of ``capacity`` transitions with uniform sampling from its own generator.

    ``add`` takes one transition or a stack of them (leading axis N); once full, the oldest
    rows are overwritten. ``ready`` is True once ``len(self) >= warmup``.
    """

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
        if capacity < 1:
            raise ConfigError(f"replay capacity must be >= 1, got {capacity}")
        if not 0 <= warmup <= capacity:
            raise ConfigError(f"replay warmup must be in [0, {capacity}], got {warmup}")
        self.capacity = capacity
        self.warmup = warmup
        self.rng = np.random.default_rng(seed)
        widths = {
            "latent": latent_dim,
            "state": state_dim,
            "action": action_dim,
            "reward": 0,
            "discount": 0,
            "next_latent": latent_dim,
            "next_state": state_dim,
        }
        self._shapes: dict[str, tuple[int, ...]] = {k: (w,) if w else () for k, w in widths.items()}
        self._data = {
            k: np.zeros((capacity, *shape), dtype=np.float32) for k, shape in self._shapes.items()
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
        values = {
            "latent": latent,
            "state": state,
            "action": action,
            "reward": reward,
            "discount": discount,
            "next_latent": next_latent,
            "next_state": next_state,
        }
        arrays = {k: np.asarray(v, dtype=np.float32) for k, v in values.items()}
        latent_ndim = arrays["latent"].ndim
        single = latent_ndim == 1
        n = 1 if single else (arrays["latent"].shape[0] if latent_ndim == 2 else 0)
        for k, a in arrays.items():
            expected = self._shapes[k] if single else (n, *self._shapes[k])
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

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement, as float32 tensors."""
        if self._size == 0:
            raise ValueError("replay.sample: the replay is empty")
        idx = self.rng.integers(0, self._size, size=batch_size)  # (B,)
        return Batch(*(torch.from_numpy(self._data[k][idx]) for k in _FIELDS))

    def save(self, path: str | Path) -> None:
        """Write the filled rows and the sampling state to one safetensors file."""
        meta: dict[str, Any] = {
            "format": _FORMAT,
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
    def load(cls, path: str | Path) -> Replay:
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
        if meta.get("format") != _FORMAT or set(arrays) != set(_FIELDS):
            raise ArtifactError(f"{p} is not a graspsrl replay file")
        latent_dim = arrays["latent"].shape[1]
        replay = cls(
            meta["capacity"],
            warmup=meta["warmup"],
            latent_dim=latent_dim,
            state_dim=arrays["state"].shape[1],
            action_dim=arrays["action"].shape[1],
        )
        size = meta["size"]
        for k, a in arrays.items():
            if a.shape[0] != size:
                raise ArtifactError(f"replay file {p}: {k} has {a.shape[0]} rows, expected {size}")
            replay._data[k][:size] = a
        replay._size, replay._cursor, replay.inserted = size, meta["cursor"], meta["inserted"]
        replay.rng.bit_generator.state = meta["rng"]
        return replay
