"""The builder of each variant: what ``frozen``, ``interleaved`` and ``pure`` are made of.

Acme's builder, one object per variant (:data:`BUILDERS`, :func:`variant_of`). The loop and
the use of a run ask it once and never branch on the variant themselves:

=====================  ===============================  ====================================
asked for              ``frozen``                       ``interleaved``, ``pure``
=====================  ===============================  ====================================
``obs_key``            ``latent`` (float32 (L,))        ``obs`` (uint8 level (C, 128, 128))
:meth:`~Variant.build`    D4PG/DDPG learner, latent        :class:`~.pixel.PixelLearner`, image
                       :class:`~.replay.Replay`,        :class:`~.replay.ImageReplay`
                       prefilled from a dataset
:meth:`~Variant.restore`  the same, from ``checkpoint/``   the same, from ``checkpoint/``
:meth:`~Variant.acting`   :class:`~.acting.ActorPolicy` +  :class:`~.pixel.PixelPolicy` + the
                       the encoder's observer           level image passed through
:meth:`~Variant.trained`  a run's noise-free actor and its observer, at the learner step saved
=====================  ===============================  ====================================

The robot's payload is the run itself (:meth:`graspsrl.rl.run.RLRun.to_json`): a robot
process rebuilds the run and asks :meth:`~Variant.acting`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import torch

from graspsrl.errors import ConfigError
from graspsrl.rl.agent.acting import ActorPolicy, Observe
from graspsrl.rl.agent.encoders import Observer, Timings, make_observer
from graspsrl.rl.agent.learning import Learner, load_learner, make_learner
from graspsrl.rl.agent.pixel import (
    PixelLearner,
    PixelPolicy,
    load_pixel_learner,
    make_pixel_learner,
)
from graspsrl.rl.agent.prefill import prefill_replay
from graspsrl.rl.agent.replay import ImageReplay, Replay, RingReplay
from graspsrl.rl.run import REPLAY_DIR, REPLAY_FILE, EncoderSpec, RLRun


class Variant:
    """One variant's parts; subclasses fill in the learner and the policy."""

    name: ClassVar[str]
    obs_key: ClassVar[str]
    """The observation field of its transitions: ``latent`` or ``obs``."""
    replay_class: ClassVar[type[RingReplay]]

    def build(
        self, run: RLRun, device: torch.device, dataset: Any = None
    ) -> tuple[RLRun, Learner, RingReplay]:
        """A fresh learner and a replay, filled from ``dataset`` (the run's ``prefill``; a
        latent replay only) or empty; the run comes back with what the prefill recorded."""
        raise NotImplementedError

    def load_learner(self, checkpoint: Path, device: torch.device) -> Learner:
        raise NotImplementedError

    def restore(self, checkpoint: Path, device: torch.device) -> tuple[Learner, RingReplay]:
        """The learner and replay saved in ``checkpoint`` (``replay/`` segments, or an
        older run's single ``replay.safetensors``)."""
        segments = checkpoint / REPLAY_DIR
        source = segments if segments.is_dir() else checkpoint / REPLAY_FILE
        learner = self.load_learner(checkpoint, device)
        return learner, self.replay_class.load_any(source)

    def acting(self, run: RLRun, timings: Timings) -> tuple[ActorPolicy, Observe]:
        """A robot's policy (the learner's initial weights until the first refresh) and the
        observer it acts on, its time counted in ``timings``."""
        raise NotImplementedError

    def trained(
        self, run: RLRun, checkpoint: Path, timings: Timings
    ) -> tuple[ActorPolicy, Observe, int]:
        """The run's noise-free policy of ``checkpoint``, its observer, and its learner step."""
        raise NotImplementedError


class Frozen(Variant):
    """D4PG/DDPG on the latents of a frozen encoder (an SRL run's, random, or the truth)."""

    name = "frozen"
    obs_key = "latent"
    replay_class = Replay

    def build(
        self, run: RLRun, device: torch.device, dataset: Any = None
    ) -> tuple[RLRun, Learner, RingReplay]:
        cfg, dim = run.rl, run.encoder.latent_dim
        learner = make_learner(cfg, device=device, latent_dim=dim)
        replay = Replay(cfg.replay_capacity, warmup=cfg.warmup, seed=cfg.seed, latent_dim=dim)
        if dataset is not None:
            run = prefill_replay(replay, run, dataset)
        return run, learner, replay

    def load_learner(self, checkpoint: Path, device: torch.device) -> Learner:
        return load_learner(checkpoint, device=device)

    def acting(self, run: RLRun, timings: Timings) -> tuple[ActorPolicy, Observe]:
        policy = ActorPolicy(run.rl, latent_dim=run.encoder.latent_dim)
        return policy, make_observer(run.encoder, run.rl.level, timings)

    def trained(
        self, run: RLRun, checkpoint: Path, timings: Timings
    ) -> tuple[ActorPolicy, Observe, int]:
        if run.encoder.kind == "srl" and run.encoder.run is None:
            raise ConfigError(
                f"{checkpoint} is a frozen-encoder learner but its run names no encoder"
            )
        learner = load_learner(checkpoint)
        policy = ActorPolicy(learner.config, latent_dim=learner.dims["latent_dim"])
        policy.update(learner.get_actor_weights(), learner.steps)
        return policy, make_observer(run.encoder, run.rl.level, timings), learner.steps


class Pixel(Variant):
    """The conv trained online from level images: with L_SRL (``interleaved``) or without
    (``pure``); see :mod:`graspsrl.rl.agent.pixel`."""

    obs_key = "obs"
    replay_class = ImageReplay

    def __init__(self, name: str) -> None:
        self.name = name  # type: ignore[misc]

    @staticmethod
    def _spec(run: RLRun) -> EncoderSpec:
        if run.network is None:
            raise ConfigError(f"a {run.rl.variant!r} run needs the spec of its conv")
        return run.network

    def build(
        self, run: RLRun, device: torch.device, dataset: Any = None
    ) -> tuple[RLRun, Learner, RingReplay]:
        if dataset is not None:
            raise ConfigError("--prefill fills a latent replay: use it with --variant frozen")
        cfg, spec = run.rl, self._spec(run)
        learner = make_pixel_learner(cfg, spec, encoder_run=run.encoder.run, device=device)
        replay = ImageReplay(
            cfg.image_replay_capacity, channels=spec.channels, warmup=cfg.warmup, seed=cfg.seed
        )
        return run, learner, replay

    def load_learner(self, checkpoint: Path, device: torch.device) -> Learner:
        return load_pixel_learner(checkpoint, device=device)

    def acting(self, run: RLRun, timings: Timings) -> tuple[ActorPolicy, Observe]:
        return PixelPolicy(run.rl, self._spec(run)), Observer(None, run.rl.level, timings)

    def trained(
        self, run: RLRun, checkpoint: Path, timings: Timings
    ) -> tuple[ActorPolicy, Observe, int]:
        learner: PixelLearner = load_pixel_learner(checkpoint)
        policy = PixelPolicy(learner.config, learner.spec)
        policy.update(learner.get_policy_weights(), learner.steps)
        return policy, Observer(None, run.rl.level, timings), learner.steps


BUILDERS: dict[str, Variant] = {
    "frozen": Frozen(),
    "interleaved": Pixel("interleaved"),
    "pure": Pixel("pure"),
}
"""The builder of each of :data:`graspsrl.rl.config.VARIANTS`."""


def variant_of(run: RLRun) -> Variant:
    """The builder of ``run``'s variant."""
    return BUILDERS[run.rl.variant]
