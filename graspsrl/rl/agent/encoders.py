"""What stands in the latent's place: a frozen SRL encoder, a random one, or the ground truth.

``rl train --encoder`` takes three kinds (the S-RL Toolbox's references, Raffin et al.):

- ``RUN`` (kind ``srl``): the frozen encoder of an SRL run, on its level. The robot maps
  ``(obs, info)`` through :func:`~graspsrl.datasets.disentangle` and the encoder to a
  (256,) latent.
- ``random``: the same network, untrained: a seeded initialisation of the ``--network``
  preset (the one the compared SRL runs use) on the same level, frozen (batch norm in eval
  mode, so its running statistics stay 0 / 1). Its weights are written into the RL run
  (``RUN/random_encoder.safetensors``) so every robot, ``rl eval`` and the prefill use
  exactly the same function.
- ``truth``: no pixels at all. The (12,) ground-truth state from ``info`` (never from the
  image), see :func:`truth_state`. It is the upper reference: what RL does when the state
  representation is perfect. With ``truth_standardize`` (an :class:`~graspsrl.rl.config.
  RLConfig` field) every dimension is standardised by the mean and std of the prefill
  dataset's frames, frozen at the start of the run and stored in the description
  (``"standardize"``), so robots, the prefill, ``rl eval`` and ``load_policy`` agree.
- ``truth-scene``: the truth state and what the privileged expert plans from (60,): the 12
  numbers above, then the 48 of :func:`graspsrl.collect.truth.scene_truth` (the target's
  top-view extent and axis, its top, the walls, a height map of its neighbours) divided by a
  fixed 10 cm (:func:`graspsrl.collect.truth.scaled`). The run's world sets ``scene_truth`` so
  that ``info`` carries them; it is the truth baseline's upper-bound input.
- ``truth-plan``: the ``truth-scene`` state and the same geometry in the action's own units
  (68,): :func:`graspsrl.collect.truth.grasp_plan`'s 8 numbers (``info["scene_plan"]``), the
  action values that would put the tool over the target's top-view centre at its top with the
  wrist across it, and the action values of the tool now. Nothing the scene truth does not
  hold; written so that aiming is an identity for the actor, not a sum of metre-scale inputs.

Each kind is described by an :class:`~graspsrl.rl.run.EncoderDesc` (``config.json``'s
``"encoder"``), and :func:`make_observer` turns such a description into the
``(obs, info) -> (latent, state)`` callable robots act on. :func:`encode_frames` applies the
same function to stored dataset frames (the replay prefill), so online and stored
transitions agree.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file
from torch import nn

from graspsrl.config import check_preset
from graspsrl.datasets import LEVEL_CHANNELS, disentangle
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.run import (
    LATENT_DIM,
    RANDOM_ENCODER_FILE,
    TRUTH_DIM,
    TRUTH_PLAN_DIM,
    TRUTH_SCENE_DIM,
    EncoderDesc,
)

__all__ = [
    "TRUTH_DIM",
    "TRUTH_PLAN_DIM",
    "TRUTH_SCENE_DIM",
    "Observer",
    "Timings",
    "TruthObserver",
    "make_observer",
    "truth_plan_state",
    "truth_scene_state",
    "truth_state",
]

Obs = dict[str, np.ndarray]
Info = dict[str, Any]


def truth_state(
    gripper_pose: np.ndarray,
    target_pose: np.ndarray,
    open_flag: np.ndarray | float,
    held: np.ndarray | float = 0.0,
) -> np.ndarray:
    """The ground-truth state of the ``truth`` baseline: ``(..., 12)`` float32.

    Inputs (from ``info`` online, from ``truth/*`` and ``state`` in a dataset):
    ``gripper_pose`` (..., 4) = tool point (x, y, z) [m] and wrist yaw [rad];
    ``target_pose`` (..., 7) = target base (x, y, z) [m] and quaternion (qx, qy, qz, qw);
    ``open_flag`` (...) = 1 when the gripper is open; ``held`` (...) = 1 when the pads
    hold a body (``info["held_id"] >= 0``, ``truth/held_id >= 0``).

    Output, in order: the target's position relative to the tool point (3, [m]); the
    target's yaw relative to the wrist as ``sin 2Δ, cos 2Δ`` (2; a parallel gripper is
    symmetric under a half turn); the tool point (3, [m]); ``sin, cos`` of the wrist yaw
    (2); the open flag (1); the held flag (1) — what the camera shows of a grasp, so the
    truth state is not poorer than the image in the one fact that decides termination.
    """
    g = np.asarray(gripper_pose, np.float64)
    t = np.asarray(target_pose, np.float64)
    qx, qy, qz, qw = t[..., 3], t[..., 4], t[..., 5], t[..., 6]
    target_yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    delta = target_yaw - g[..., 3]
    parts = [
        t[..., :3] - g[..., :3],
        np.sin(2 * delta)[..., None],
        np.cos(2 * delta)[..., None],
        g[..., :3],
        np.sin(g[..., 3])[..., None],
        np.cos(g[..., 3])[..., None],
        np.asarray(open_flag, np.float64)[..., None] * np.ones_like(g[..., :1]),
        np.asarray(held, np.float64)[..., None] * np.ones_like(g[..., :1]),
    ]
    return np.concatenate(parts, axis=-1).astype(np.float32)


def truth_scene_state(truth: np.ndarray, scene: np.ndarray) -> np.ndarray:
    """The ``truth-scene`` baseline's state ``(..., 60)`` float32: :func:`truth_state`'s
    ``(..., 12)`` then ``info["scene_truth"]`` ``(..., 48)`` at its fixed scale
    (:func:`graspsrl.collect.truth.scaled`)."""
    from graspsrl.collect.truth import scaled

    return np.concatenate([np.asarray(truth, np.float32), scaled(scene)], axis=-1)


def truth_plan_state(scene_state: np.ndarray, plan: np.ndarray) -> np.ndarray:
    """The ``truth-plan`` baseline's state ``(..., 68)`` float32: :func:`truth_scene_state`'s
    ``(..., 60)`` then ``info["scene_plan"]`` ``(..., 8)`` in action units."""
    return np.concatenate([np.asarray(scene_state, np.float32), np.asarray(plan, np.float32)], -1)


def _from_info(info: Info, key: str, baseline: str) -> np.ndarray:
    """``info[key]`` as float32, or a one-line ConfigError naming the baseline that needs it."""
    value = info.get(key)
    if value is None:
        raise ConfigError(
            f"info has no {key}: a {baseline} run needs a world with scene_truth: true"
        )
    return np.asarray(value, np.float32)


def plan_of(info: Info) -> np.ndarray:
    """``info["scene_plan"]`` (8,), or a one-line ConfigError when the world does not give it."""
    return _from_info(info, "scene_plan", "truth-plan")


def scene_of(info: Info) -> np.ndarray:
    """``info["scene_truth"]`` (48,), or a one-line ConfigError when the world does not give it."""
    return _from_info(info, "scene_truth", "truth-scene")


STD_FLOOR = 1e-2
"""Smallest std :func:`truth_statistics` returns (a 1 cm or 0.01 floor: a dimension that
hardly varies in the data is not blown up online)."""


def truth_statistics(states: np.ndarray) -> dict[str, list[float]]:
    """``{"mean": [12], "std": [12]}`` of truth states ``(N, 12)``, std floored at 0.01."""
    x = np.asarray(states, np.float64)
    if x.ndim != 2 or len(x) < 2:
        raise ConfigError(f"truth statistics need (N >= 2, D) states, got shape {x.shape}")
    std = np.maximum(x.std(axis=0), STD_FLOOR)
    return {"mean": [float(v) for v in x.mean(axis=0)], "std": [float(v) for v in std]}


def standardize(states: np.ndarray, desc: EncoderDesc | None) -> np.ndarray:
    """``(states - mean) / std`` with the description's ``standardize`` statistics, as
    float32 ``(..., D)``; the states unchanged where the description has none."""
    stats = None if desc is None else desc.standardize
    if not stats:
        return np.asarray(states, np.float32)
    d = np.asarray(states).shape[-1]
    mean = np.asarray(stats["mean"], np.float64)[:d]
    std = np.asarray(stats["std"], np.float64)[:d]
    return ((np.asarray(states, np.float64) - mean) / std).astype(np.float32)


def random_encoder(network: str, level: str, seed: int, coord_conv: bool = False) -> nn.Module:
    """A frozen, untrained SRL encoder of preset ``network`` for ``level``, seeded; with
    ``coord_conv`` it reads two coordinate channels more, like an SRL run trained so.

    ``(B, C, 128, 128)`` uint8 → ``(B, 256)`` latent mean, like :func:`graspsrl.srl.load_encoder`.
    """
    from graspsrl.srl import LatentEncoder, make_encoder

    check_preset(network)
    channels = LEVEL_CHANNELS[level]
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        encoder = make_encoder(network, channels, coord_conv=coord_conv)
    return LatentEncoder(encoder, channels)


def save_random_encoder(desc: EncoderDesc, run_dir: Path) -> EncoderDesc:
    """Draw a new ``random`` run's encoder and keep its weights in the run
    (``RUN/random_encoder.safetensors``); returns the description naming them. Any other
    kind is returned as it is."""
    if desc.kind != "random":
        return desc
    from safetensors.torch import save_file

    encoder = random_encoder(str(desc.network), desc.level, int(desc.seed or 0), desc.coord_conv)
    path = run_dir / RANDOM_ENCODER_FILE
    save_file({k: v.contiguous() for k, v in encoder.state_dict().items()}, str(path))
    return dataclasses.replace(desc, weights=str(path.resolve()))


def load_frozen(desc: EncoderDesc) -> nn.Module | None:
    """The frozen image encoder a description names (None for ``truth`` and ``none``).

    ``random``: its saved weights (``desc.weights``), or, before the run has written them,
    the same seeded initialisation drawn again.
    """
    if desc.kind in ("truth", "none"):
        return None
    if desc.kind == "random":
        encoder = random_encoder(
            str(desc.network), desc.level, int(desc.seed or 0), desc.coord_conv
        )
        if desc.weights is not None:
            path = Path(desc.weights)
            if not path.is_file():
                raise ArtifactError(f"random encoder weights missing: {path}")
            encoder.load_state_dict(load_file(str(path)), strict=True)
        return encoder.eval()
    if desc.run is None:
        raise ArtifactError("the run's encoder description names no SRL run")
    from graspsrl.srl import load_encoder

    return load_encoder(desc.run)


class Timings:
    """Seconds a robot spent per part of its steps (``env`` = physics + render).

    ``eval_env_s`` … are the same parts spent inside evaluation episodes, which the training
    parts exclude, so ``eval_share`` = evaluation / all robot time.
    A pixel-variant robot encodes inside its policy: its conv's time is in ``act``.
    """

    def __init__(self) -> None:
        self.env = self.disentangle = self.encode = self.act = 0.0
        self.steps = 0
        self.eval_s = 0.0
        self.eval_steps = 0

    def as_dict(self) -> dict[str, float]:
        total = self.env + self.disentangle + self.encode + self.act
        return {
            "steps": self.steps,
            "env_s": self.env,
            "disentangle_s": self.disentangle,
            "encode_s": self.encode,
            "act_s": self.act,
            "eval_s": self.eval_s,
            "eval_steps": self.eval_steps,
            "eval_share": self.eval_s / (total + self.eval_s) if total + self.eval_s > 0 else 0.0,
        }


class Observer:
    """``(obs, info) -> (latent (L,), state (2,))`` float32 through ``disentangle`` + encoder.

    ``encoder`` maps a uint8 level tensor ``(1, C, 128, 128)`` to ``(1, L)`` latents
    (:func:`graspsrl.srl.load_encoder`, :func:`random_encoder`). Without an encoder (the
    pixel variants) the observation is the level tensor itself: ``(C, 128, 128)`` uint8.
    """

    def __init__(
        self, encoder: nn.Module | None, level: str, timings: Timings | None = None
    ) -> None:
        self.encoder = encoder
        self.level = level
        self.timings = timings if timings is not None else Timings()

    def __call__(self, obs: Obs, info: Info) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        x = disentangle(
            obs["rgb"],
            obs["mask"],
            robot_ids=info["robot_ids"],
            target_id=info["target_id"],
            level=self.level,
        )  # (C, 128, 128) uint8
        t1 = time.perf_counter()
        self.timings.disentangle += t1 - t0
        state = np.asarray(obs["state"], dtype=np.float32)  # (2,)
        if self.encoder is None:
            return x, state
        with torch.no_grad():
            latent = self.encoder(torch.from_numpy(x)[None])[0]  # (L,)
        self.timings.encode += time.perf_counter() - t1
        return latent.numpy().astype(np.float32, copy=False), state


class TruthObserver:
    """``(obs, info) -> (truth_state (12,), (60,) or (68,), state (2,))``: the ``truth``,
    ``truth-scene`` and ``truth-plan`` baselines' observer.

    Reads ``info["gripper_pose"]``, ``info["target_pose"]``, ``info["held_id"]`` and the
    open flag of ``obs["state"]``; never the pixels. ``desc`` is the run's encoder
    description: its ``"standardize"`` statistics, if any, are applied (:func:`standardize`).
    """

    def __init__(
        self,
        timings: Timings | None = None,
        *,
        dim: int = TRUTH_DIM,
        desc: EncoderDesc | None = None,
    ) -> None:
        self.timings = timings if timings is not None else Timings()
        self.dim = dim
        """12; 11 for runs made before the held flag was added (it is left out); 60 for
        ``truth-scene`` (:func:`truth_scene_state`: ``info`` must carry ``scene_truth``); 68
        for ``truth-plan`` (:func:`truth_plan_state`: and ``scene_plan``)."""
        self.desc = desc

    def __call__(self, obs: Obs, info: Info) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        state = np.asarray(obs["state"], dtype=np.float32)
        held = float(int(info.get("held_id", -1)) >= 0)
        latent = truth_state(info["gripper_pose"], info["target_pose"], state[0], held)
        if self.dim in (TRUTH_SCENE_DIM, TRUTH_PLAN_DIM):
            latent = truth_scene_state(latent, scene_of(info))
            if self.dim == TRUTH_PLAN_DIM:
                latent = truth_plan_state(latent, plan_of(info))
        else:
            latent = standardize(latent[: self.dim], self.desc)
        self.timings.encode += time.perf_counter() - t0
        return latent, state


def make_observer(
    desc: EncoderDesc, level: str, timings: Timings | None = None
) -> Observer | TruthObserver:
    """The observer of an encoder description (loads the frozen encoder when there is one;
    without one, kind ``none``, it passes the level image through)."""
    if desc.kind == "truth":
        return TruthObserver(timings, dim=desc.latent_dim, desc=desc)
    return Observer(load_frozen(desc), level, timings)


def encode_frames(
    encoder: nn.Module | None,
    arrays: Mapping[str, np.ndarray],
    level: str,
    *,
    batch_size: int = 256,
    desc: EncoderDesc | None = None,
) -> np.ndarray:
    """Latents of stored frames: ``(N, L)`` float32, the same function robots apply online.

    ``arrays`` holds the frames' ``levels/<level>`` (N, C, 128, 128) uint8 for an image
    encoder, or ``truth/gripper_pose``, ``truth/target_pose``, ``truth/held_id`` and
    ``state`` for ``truth`` (``encoder=None``; ``desc``'s ``"standardize"`` statistics, if
    any, are applied as online). Images are encoded ``batch_size`` at a time.
    """
    if encoder is None:
        if desc is not None and desc.latent_dim in (TRUTH_SCENE_DIM, TRUTH_PLAN_DIM):
            raise ConfigError(
                "a truth-scene or truth-plan run cannot be prefilled: datasets hold no scene truth"
            )
        held = (np.asarray(arrays["truth/held_id"]) >= 0).astype(np.float64)
        raw = truth_state(
            arrays["truth/gripper_pose"], arrays["truth/target_pose"], arrays["state"][:, 0], held
        )
        return standardize(raw, desc)
    images = arrays[f"levels/{level}"]
    out = []
    with torch.no_grad():
        for lo in range(0, len(images), batch_size):
            batch = torch.from_numpy(np.ascontiguousarray(images[lo : lo + batch_size]))
            out.append(encoder(batch).numpy().astype(np.float32, copy=False))
    return np.concatenate(out) if out else np.zeros((0, LATENT_DIM), np.float32)
