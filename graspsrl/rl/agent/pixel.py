"""The variants that train the conv encoder: ``interleaved`` (RL + SRL losses) and ``pure`` (RL).

``--variant frozen`` (the paper's main method) feeds D4PG/DDPG latents of a frozen SRL
encoder. The paper compares it with two variants (its Eq. 10 and Fig. 5(f)), whose conv
network is shared by the actor and the critic and trained online from level images:

- ``interleaved`` (β-VAE+D4PG, FM+AE+D4PG): the SRL model of the ``--encoder`` run (same
  model, network preset, level, β and α) shares its encoder with the actor and critic;

      L_critic^Itlv = L_critic + w_c · L_SRL      minimised over (ω, φ, ψ)
      L_actor^Itlv  = L_actor  + w_a · L_SRL      minimised over (θ, φ, ψ)

  with φ the conv encoder, ψ the SRL heads (decoder, forward net), w_a = w_c = 1, and
  L_SRL the model's own loss (:meth:`graspsrl.srl.SRLModel.loss`) on the batch's images —
  for FM models on its (x_t, a_t, x_t+1), the gripper state included.
- ``pure``: the same, without L_SRL: a conv encoder trained by the RL losses alone.

How an update is computed (:meth:`PixelLearner.sgd_step`) — the latent learner's own
critic, actor and target code (:class:`~graspsrl.rl.agent.learning.ActorCriticLearner`) runs
on features instead of frozen latents:

1. ``s = φ(x_t)`` (online conv, train mode) and ``s' = φ'(x_t+1)`` (target conv, eval
   mode, no gradient): the target actor and critic read the target conv's features,
   as every target network reads its own copy.
2. critic step on ``(s, a, r, d, s')`` + ``w_c·L_SRL``: the critic's Adam (lr 1e-3)
   owns ω, φ and ψ;
3. actor step on ``s = φ(x_t)`` recomputed with the updated conv + ``w_a·L_SRL``
   (recomputed too): the actor's Adam (lr 1e-4) owns θ, φ and ψ. φ and ψ are thus in
   two Adam optimisers, each with its own moments — the paper's two losses, each over
   its network's parameters, literally;
4. targets: θ', ω' as in the latent learner, and ``φ' ← (1 − τ) φ' + τ φ``.

Decisions where the paper is silent:

- **Which losses reach the conv.** ``actor_trains_encoder=True`` (default, both
  variants): the actor's loss backpropagates into the conv, through the actor's input
  and through the (frozen) critic's. The paper's network is shared by actor and critic
  and ``w_a·L_SRL`` in the actor's loss only means something if the actor's optimiser
  owns the conv; and keeping ``pure`` = ``interleaved`` − L_SRL makes the comparison of
  the two isolate the SRL term. ``False`` is SAC-AE's and DrQ's rule (Yarats et al.
  2019, 2021: actor gradients into a shared conv destabilise learning): the actor reads
  the critic step's features detached, only L_critic (+ w_c·L_SRL) trains the conv, and
  w_a is unused.
- **Initialisation.** From scratch (the seeded initialisation) by default: the paper
  learns SRL and D4PG simultaneously. ``init_from_encoder=True`` starts the SRL model
  (conv and heads) from the ``--encoder`` run's weights. ``pure`` always starts from
  scratch.
- **The features.** The encoder's mean head (Table I; "in the training of AE and RL,
  only the mean is used"), or the SAE's 256 feature-point coordinates; ``pure`` uses the
  Table I encoder of ``encoder_network`` (or of the ``--encoder`` run's preset).
- **Magnitudes.** With the SRL stage's summed normalisation L_SRL is ~10³–10⁵ per image
  (α·L_AE ≈ 0.1 · 2·10⁵ · per-pixel MSE at L3) against a TD loss of ~1: with w = 1 the
  SRL term dominates the conv's gradient, the "naive" integration the paper reports to
  fail. The actor and critic heads see only their RL loss (L_SRL does not depend on them).
- **Cost.** L_SRL runs the encoder again inside the model's loss (the models' loss
  interface encodes its own batch), and twice per update with ``actor_trains_encoder``.

Robots of these variants send level images (:class:`~graspsrl.rl.agent.replay.ImageReplay`)
and act with :class:`PixelPolicy`: the actor and the online conv (eval mode), refreshed
together. Checkpoints: the latent learner's files (``learner.safetensors`` +
``learner.json``) with the conv, the SRL heads, the target conv and the SRL sampling
generator added, and ``format`` = :data:`~graspsrl.rl.agent.learning.PIXEL_FORMAT`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from graspsrl.config import from_dict, to_dict
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.agent.acting import ActorPolicy
from graspsrl.rl.agent.learning import (
    LEARNER_FORMAT,
    LEARNERS,
    META_FILE,
    PIXEL_FORMAT,
    ActorCriticLearner,
    read_learner_checkpoint,
    soft_update,
    write_learner_checkpoint,
)
from graspsrl.rl.agent.networks import ACTION_DIM, LATENT_DIM, STATE_DIM
from graspsrl.rl.agent.replay import Batch, ImageBatch
from graspsrl.rl.config import RLConfig
from graspsrl.rl.run import EncoderSpec
from graspsrl.srl.data import SRLBatch, scale_images
from graspsrl.srl.models import LossOutput, SRLModel, build_model
from graspsrl.srl.networks import Encoder, make_encoder, make_spatial_encoder

PIXEL_VARIANTS = ("interleaved", "pure")


def make_shared_encoder(spec: EncoderSpec) -> nn.Module:
    """The conv alone: ``(B, C, 128, 128)`` in [-1, 1] -> features via :func:`features`.

    Table I's encoder, or the SAE's spatial encoder when the SRL model is ``sae`` — the
    module a robot needs to act (the SRL heads stay on the learner).
    """
    if spec.srl_model == "sae":
        return make_spatial_encoder(spec.network, spec.channels)
    return make_encoder(spec.network, spec.channels, coord_conv=spec.coord_conv)


def features(encoder: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``x (B, C, 128, 128)`` in [-1, 1] -> ``(B, 256)``: the mean head (Table I) or the
    SAE's feature points."""
    out = encoder(x)
    return out[0] if isinstance(encoder, Encoder) else out


class PixelLearner:
    """D4PG/DDPG whose state is ``φ(x)``, a conv trained with the RL losses (+ L_SRL).

    ``rl`` is the latent learner of ``config.algo`` (actor, critic, their targets and
    Adams); ``encoder`` is φ (``srl.encoder`` for ``interleaved``), ``target_encoder`` φ'.
    See the module doc for the update.
    """

    def __init__(
        self, config: RLConfig, spec: EncoderSpec, *, device: str | torch.device = "cpu"
    ) -> None:
        if config.variant not in PIXEL_VARIANTS:
            raise ConfigError(
                f"PixelLearner needs variant interleaved or pure, got {config.variant!r}"
            )
        if (config.variant == "interleaved") != (spec.srl_model is not None):
            raise ConfigError(
                f"variant {config.variant!r} does not fit SRL model {spec.srl_model!r}"
            )
        if config.algo not in LEARNERS:
            raise ConfigError(f"unknown algo {config.algo!r}; known: {', '.join(LEARNERS)}")
        self.spec = spec
        self.device = torch.device(device)
        self.rl: ActorCriticLearner = LEARNERS[config.algo](
            config,
            latent_dim=LATENT_DIM,
            state_dim=STATE_DIM,
            action_dim=ACTION_DIM,
            device=self.device,
        )
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed + 1)  # not the actor's stream: distinct init draws
            self.srl: SRLModel | None = None
            if spec.srl_model is not None:
                self.srl = build_model(
                    spec.srl_model,
                    network=spec.network,
                    channels=spec.channels,
                    beta=spec.beta,
                    alpha=spec.alpha,
                    coord_conv=spec.coord_conv,
                )
                encoder = self.srl.encoder
                assert isinstance(encoder, nn.Module)
                self.encoder: nn.Module = encoder
            else:
                self.encoder = make_shared_encoder(spec)
        self.trained: nn.Module = (self.srl if self.srl is not None else self.encoder).to(
            self.device
        )
        """What the RL (+ SRL) losses train besides actor and critic: φ (+ ψ)."""
        self.target_encoder = copy.deepcopy(self.encoder).eval().requires_grad_(False)
        shared = list(self.trained.parameters())
        self.rl.critic_opt.add_param_group({"params": shared})  # lr: the critic's
        if config.actor_trains_encoder:
            self.rl.actor_opt.add_param_group({"params": shared})  # lr: the actor's
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(config.seed)
        """Noise of the SRL loss (VAE posterior samples)."""

    # The driver reads and resets these two like a latent learner's.

    @property
    def config(self) -> RLConfig:
        return self.rl.config

    @config.setter
    def config(self, value: RLConfig) -> None:
        self.rl.config = value

    @property
    def steps(self) -> int:
        return self.rl.steps

    @steps.setter
    def steps(self, value: int) -> None:
        self.rl.steps = value

    # -- the update ----------------------------------------------------------------------

    def srl_loss(self, x: torch.Tensor, x_next: torch.Tensor, batch: ImageBatch) -> LossOutput:
        """L_SRL of the batch: images ``(B, C, 128, 128)`` in [-1, 1], state, action."""
        assert self.srl is not None
        b = x.shape[0]
        truth = torch.full((b, 3), float("nan"), device=x.device)  # evaluation-only, unread
        srl_batch = SRLBatch(x, batch.state, truth, truth, batch.action, x_next)
        return self.srl.loss(srl_batch, self.generator)

    def _srl_term(
        self, weight: float, x: torch.Tensor, x_next: torch.Tensor, batch: ImageBatch
    ) -> tuple[torch.Tensor | None, LossOutput | None]:
        if self.srl is None or weight == 0.0:
            return None, None
        out = self.srl_loss(x, x_next, batch)
        return weight * out.loss, out

    def sgd_step(self, batch: ImageBatch, bc_mask: torch.Tensor | None = None) -> dict[str, float]:
        """One update of critic, actor, conv (+ SRL heads) and targets on ``batch``.

        ``bc_mask``: as in :meth:`graspsrl.rl.agent.learning.ActorCriticLearner.sgd_step`.
        """
        cfg = self.config
        b = ImageBatch(*(t.to(self.device, non_blocking=True) for t in batch))
        x, x_next = scale_images(b.obs), scale_images(b.next_obs)  # (B, C, 128, 128) in [-1, 1]
        self.trained.train()
        with torch.no_grad():
            next_s = features(self.target_encoder, x_next)  # (B, 256) φ'(x_t+1)

        # Critic: L_critic^Itlv = L_critic + w_c·L_SRL over (ω, φ, ψ).
        s = features(self.encoder, x)  # (B, 256) φ(x_t)
        extra, srl = self._srl_term(cfg.srl_weight_critic, x, x_next, b)
        latent = Batch(s, b.state, b.action, b.reward, b.discount, next_s, b.next_state)
        critic_loss, metrics = self.rl.critic_step(latent, extra)

        # Actor: L_actor^Itlv = L_actor + w_a·L_SRL over (θ, φ, ψ), with the updated φ; or
        # (actor_trains_encoder=False) L_actor over θ alone on the critic step's features.
        if cfg.actor_trains_encoder:
            s = features(self.encoder, x)  # (B, 256)
            extra, _ = self._srl_term(cfg.srl_weight_actor, x, x_next, b)
        else:
            s, extra = s.detach(), None
        actor_loss = self.rl.actor_step(latent._replace(latent=s), extra, bc_mask=bc_mask)

        # Targets: θ', ω' as in the latent learner, and the target conv φ' ← (1 − τ) φ' + τ φ.
        self.rl.update_targets()
        soft_update(self.target_encoder, self.encoder, cfg.tau)
        self.rl.steps += 1
        out = {"critic_loss": critic_loss, "actor_loss": actor_loss, **metrics}
        if srl is not None:
            out["srl_loss"] = srl.loss.detach()
            out.update({f"srl_{k}": v for k, v in srl.parts.items()})
        return {k: float(v) for k, v in out.items()}

    # -- acting and inspection -----------------------------------------------------------

    def get_actor_weights(self) -> dict[str, torch.Tensor]:
        """The actor head alone (its input is φ's features, not an SRL run's latents)."""
        return self.rl.get_actor_weights()

    def get_policy_weights(self) -> dict[str, torch.Tensor]:
        """What :class:`PixelPolicy` loads: ``actor.*`` and ``encoder.*`` (CPU copies)."""
        weights = {f"actor.{k}": v for k, v in self.rl.get_actor_weights().items()}
        for k, v in self.encoder.state_dict().items():
            weights[f"encoder.{k}"] = v.detach().to("cpu", copy=True)
        return weights

    @torch.no_grad()
    def act(self, obs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Eval-mode noise-free ``π(φ(x))``: uint8 ``(B, C, 128, 128)``, ``(B, S) -> (B, A)``."""
        self.encoder.eval()
        s = features(self.encoder, scale_images(obs.to(self.device)))  # (B, 256)
        return self.rl.act(s, state)

    # -- persistence ---------------------------------------------------------------------

    def state_dict(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """The latent learner's ``(tensors, meta)`` plus conv, SRL heads, φ' and generator."""
        tensors, meta = self.rl.state_dict()
        for name, module in (("trained", self.trained), ("target_encoder", self.target_encoder)):
            for k, v in module.state_dict().items():
                tensors[f"{name}.{k}"] = v.detach().to("cpu").contiguous().clone()
        tensors["srl_generator"] = self.generator.get_state()
        meta.update(format=PIXEL_FORMAT, variant=self.config.variant, spec=to_dict(self.spec))
        return tensors, meta

    def load_state_dict(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`; a foreign or mismatched checkpoint is an ArtifactError."""
        if meta.get("format") != PIXEL_FORMAT:
            raise ArtifactError("not a graspsrl pixel-learner checkpoint")
        saved = {"coord_conv": False, **(meta.get("spec") or {})}  # older: no coord_conv
        if saved != to_dict(self.spec):
            raise ArtifactError(
                f"checkpoint encoder {meta.get('spec')} differs from {to_dict(self.spec)}"
            )
        # The latent learner reads its own keys (actor, critic, targets, both Adams).
        self.rl.load_state_dict(tensors, {**meta, "format": LEARNER_FORMAT})
        try:
            for name, module in (
                ("trained", self.trained),
                ("target_encoder", self.target_encoder),
            ):
                prefix = f"{name}."
                sub = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
                module.load_state_dict(sub, strict=True)
            self.generator.set_state(tensors["srl_generator"])
        except (RuntimeError, KeyError) as exc:
            first = str(exc).strip().splitlines()[0]
            raise ArtifactError(f"checkpoint does not fit this learner: {first}") from None

    def save(self, directory: str | Path) -> Path:
        """Write ``learner.safetensors`` + ``learner.json`` under ``directory`` (atomically)."""
        return write_learner_checkpoint(directory, *self.state_dict())

    def restore(self, directory: str | Path) -> None:
        """Load a checkpoint written by :meth:`save` into this learner."""
        self.load_state_dict(*read_learner_checkpoint(Path(directory)))

    def init_from(self, encoder_run: str | Path) -> None:
        """Start the SRL model (conv and heads) and φ' from SRL run ``encoder_run``'s weights."""
        from graspsrl.srl.checkpoint import load_model

        if self.srl is None:
            raise ConfigError("init_from_encoder applies to variant 'interleaved' only")
        model, info, _ = load_model(encoder_run)
        cfg = info.config
        if (cfg.model, cfg.network, info.in_channels, cfg.coord_conv) != (
            self.spec.srl_model,
            self.spec.network,
            self.spec.channels,
            self.spec.coord_conv,
        ):
            raise ConfigError(
                f"SRL run {encoder_run} does not match the shared encoder {self.spec}"
            )
        self.srl.load_state_dict(model.state_dict())
        self.target_encoder.load_state_dict(self.encoder.state_dict())


def make_pixel_learner(
    config: RLConfig,
    spec: EncoderSpec,
    *,
    encoder_run: str | Path | None = None,
    device: str | torch.device = "cpu",
) -> PixelLearner:
    """A fresh :class:`PixelLearner`; with ``config.init_from_encoder`` its SRL model starts
    from ``encoder_run``'s weights."""
    learner = PixelLearner(config, spec, device=device)
    if config.init_from_encoder:
        if encoder_run is None:
            raise ConfigError("init_from_encoder needs --encoder RUN")
        learner.init_from(encoder_run)
    return learner


def load_pixel_learner(
    directory: str | Path, *, device: str | torch.device = "cpu"
) -> PixelLearner:
    """Rebuild the pixel learner saved in ``directory`` (config and spec from its JSON)."""
    path = Path(directory)
    tensors, meta = read_learner_checkpoint(path)
    if meta.get("format") != PIXEL_FORMAT:
        raise ArtifactError(f"{path} is not a pixel-learner checkpoint (variant frozen?)")
    try:
        config = from_dict(RLConfig, meta["config"])
        spec = from_dict(EncoderSpec, meta["spec"])
    except (KeyError, TypeError, AttributeError, ConfigError) as exc:
        raise ArtifactError(
            f"{path / META_FILE} is not a graspsrl pixel-learner checkpoint: {exc}"
        ) from None
    learner = PixelLearner(config, spec, device=device)
    learner.load_state_dict(tensors, meta)
    return learner


class PixelPolicy(ActorPolicy):
    """``π_actor`` of a pixel-variant robot: the conv φ (eval mode) and the actor head.

    :meth:`act` takes the level image instead of a latent; :meth:`update` loads
    :meth:`PixelLearner.get_policy_weights` (``actor.*`` and ``encoder.*``).
    """

    def __init__(self, config: RLConfig, spec: EncoderSpec, *, seed: int = 0) -> None:
        super().__init__(config, seed=seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed + 1)
            self.encoder = make_shared_encoder(spec)
        self.encoder.eval().requires_grad_(False)
        self.spec = spec

    def update(self, weights: Mapping[str, torch.Tensor], step: int) -> None:
        """Load the learner's actor and conv weights (keys ``actor.*``, ``encoder.*``)."""
        parts: dict[str, dict[str, torch.Tensor]] = {"actor": {}, "encoder": {}}
        for key, value in weights.items():
            owner, _, rest = key.partition(".")
            if owner not in parts:
                raise ArtifactError(f"unexpected policy weight {key!r} (want actor.*, encoder.*)")
            parts[owner][rest] = value
        self.encoder.load_state_dict(parts["encoder"], strict=True)
        self.encoder.eval()
        super().update(parts["actor"], step)

    @torch.no_grad()
    def act(self, latent: np.ndarray, state: np.ndarray, *, noise: bool = True) -> np.ndarray:
        """``image (C, 128, 128) uint8, state (S,) -> action (A,)``, σ-noise if ``noise``.

        (``latent`` is the level image here: the robot's observation of this variant.)
        """
        x = scale_images(torch.as_tensor(np.asarray(latent))[None])  # (1, C, 128, 128)
        s = features(self.encoder, x)[0].numpy()  # (256,)
        return super().act(s, state, noise=noise)
