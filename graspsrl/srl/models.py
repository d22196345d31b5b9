"""The seven SRL models, each a loss over a batch behind one interface, registered by name.

Every model has ``encode(x) -> (B,256)`` (the latent mean the RL stage consumes),
``reconstruct(x)`` (decoder output from the mean, or ``None``), ``predict_next(z, state,
action)`` (forward models, else ``None``) and ``loss(batch, generator) -> LossOutput``.

Loss normalisation (one convention for all models):

* reconstruction ``L_AE = Σ_pixels (x̂ − x)²`` summed over the C·128·128 values of an image
  on the [-1, 1] scale and averaged over the batch — the paper's ``‖f_φ(f_θ(x)) − x‖²``;
* ``KL = Σ_latents KL(N(μ, σ²) ‖ N(0, 1))`` summed over the 256 latents, averaged over the
  batch;
* ``L_FM = Σ_latents (ŝ_t+1 − sg(s_t+1))²`` summed over the 256 latents, batch-averaged.

So ``L_VAE = L_AE + β·KL`` with β = 1 is exactly the negative ELBO (up to a constant) of a
Gaussian decoder with variance ½ per pixel, and β = 0.1 weakens the prior ten-fold against
that likelihood: per image a nat of KL costs what 0.1 of summed squared error costs, so the
posterior may carry more information (closer to an AE) than the ELBO would allow. With a
per-pixel *mean* instead, β = 0.1 would weigh the KL ~20 000 times more at L3 and wipe out
the code, which contradicts the paper's finding that β = 0.1 beats β = 1.

Forward-model target (the paper writes ``f_θ(x_t+1)`` with the same encoder): we use the
same encoder's latent mean of x_t+1 under a stop-gradient, computed in training mode. The
stop-gradient matters: with gradients through the target the encoder could lower L_FM by
shrinking every latent (the decoder's batch norm after its first layer makes the latent
scale free for the reconstruction term), and in the limit by mapping everything to one
point. In ``fm_ae`` and ``fm_beta_vae`` the reconstruction term rules the constant solution
out: the latent must carry what the decoder needs. **Plain ``fm`` has no such term** — a
constant encoder is a zero-loss fixed point that the stop-gradient only slows down; its
training rows report ``latent_std`` (the batch spread of the latent mean) so a collapse is
visible, and ``evaluate`` reports the FM error relative to the latent variance. Plain
``fm`` can also drift the other way: the forward net's first layer is batch-normalised,
so L_FM is invariant to the scale of its input latent but not of its target, and
gradient steps on a scale-invariant input grow the encoder's output norm — on the tiny
preset plain ``fm`` diverges at lr 1e-2 while it converges at 1e-3. The paper itself
reports only FM+AE and FM+β-VAE.
With α = 0.1 and the summed normalisation, ``α·L_AE`` (≈ 0.1 · 2·10⁵ · per-pixel MSE at L3)
still dominates ``L_FM`` in magnitude: the FM term shapes the code's geometry rather than
its content.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import torch
from torch import Tensor, nn

from graspsrl.errors import ConfigError
from graspsrl.srl.data import SRLBatch
from graspsrl.srl.networks import (
    LATENT_DIM,
    Decoder,
    Encoder,
    SpatialEncoder,
    make_decoder,
    make_encoder,
    make_spatial_encoder,
)

if TYPE_CHECKING:
    from graspsrl.srl.config import SRLConfig

STATE_DIM = 2
ACTION_DIM = 6
LOG_SIGMA_MIN, LOG_SIGMA_MAX = -10.0, 4.0


class LossOutput(NamedTuple):
    """A model's loss on a batch: the scalar to minimise and its detached parts."""

    loss: Tensor
    """() scalar."""
    parts: dict[str, Tensor]
    """Detached () scalars: ``recon`` (summed), ``mse`` (per pixel), ``kl``, ``fm``,
    ``latent_std``, whichever apply."""


def reconstruction_loss(x_hat: Tensor, x: Tensor) -> tuple[Tensor, Tensor]:
    """(B,C,H,W) pair -> (Σ-over-pixels squared error averaged over B, per-pixel MSE)."""
    sq = (x_hat - x).pow(2)
    return sq.flatten(1).sum(1).mean(), sq.mean().detach()


def kl_standard_normal(mean: Tensor, log_sigma: Tensor) -> Tensor:
    """KL(N(mean, σ²) ‖ N(0, I)) summed over latents, averaged over the batch; (B,D) -> ()."""
    kl = 0.5 * (mean.pow(2) + torch.exp(2 * log_sigma) - 1.0) - log_sigma
    return kl.sum(1).mean()


def sample_latent(mean: Tensor, log_sigma: Tensor, generator: torch.Generator) -> Tensor:
    """Reparameterised z = mean + σ·ε, ε ~ N(0, I) drawn from ``generator``; (B,D) -> (B,D)."""
    eps = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
    return mean + torch.exp(log_sigma) * eps


def latent_spread(z: Tensor) -> Tensor:
    """Mean over latents of the batch standard deviation; (B,D) -> () detached."""
    return z.detach().std(0).mean()


class ForwardNet(nn.Module):
    """concat(latent (256), gripper state (2), action (6)) -> next latent (256).

    Four FC layers of 256; BN + ReLU after all but the last (the paper's convention).
    """

    def __init__(self) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = LATENT_DIM + STATE_DIM + ACTION_DIM
        for _ in range(3):
            layers += [nn.Linear(width, LATENT_DIM, bias=False), nn.BatchNorm1d(LATENT_DIM)]
            layers.append(nn.ReLU(inplace=True))
            width = LATENT_DIM
        layers.append(nn.Linear(LATENT_DIM, LATENT_DIM))
        self.net = nn.Sequential(*layers)

    def forward(self, z: Tensor, state: Tensor, action: Tensor) -> Tensor:
        return self.net(torch.cat((z, state, action), dim=1))


class SRLModel(nn.Module):
    """Base: an encoder to the 256-d latent mean, optionally a decoder and a forward net."""

    name: str = ""
    uses_transitions: bool = False

    def encode(self, x: Tensor) -> Tensor:
        """(B,C,128,128) float in [-1,1] -> latent mean (B,256)."""
        raise NotImplementedError

    def reconstruct(self, x: Tensor) -> Tensor | None:
        """(B,C,128,128) -> decoded latent mean (B,C,128,128), or ``None`` without a decoder."""
        return None

    def predict_next(self, z: Tensor, state: Tensor, action: Tensor) -> Tensor | None:
        """(B,256), (B,2), (B,6) -> predicted next latent (B,256), or ``None``."""
        return None

    def loss(self, batch: SRLBatch, generator: torch.Generator) -> LossOutput:
        """The training loss on ``batch``; ``generator`` supplies any sampling noise."""
        raise NotImplementedError


class AutoEncoder(SRLModel):
    """``ae`` (deterministic: decode the mean), ``vae`` (β = 1), ``beta_vae`` (β configurable)."""

    def __init__(
        self, name: str, network: str, channels: int, beta: float | None, coord_conv: bool = False
    ) -> None:
        super().__init__()
        self.name, self.beta = name, beta
        self.encoder: Encoder = make_encoder(network, channels, coord_conv=coord_conv)
        self.decoder: Decoder = make_decoder(network, channels)

    def encode(self, x: Tensor) -> Tensor:
        return self.encoder(x)[0]

    def reconstruct(self, x: Tensor) -> Tensor:
        return self.decoder(self.encode(x))

    def loss(self, batch: SRLBatch, generator: torch.Generator) -> LossOutput:
        mean, log_sigma = self.encoder(batch.x)
        return _reconstruction_objective(
            self.decoder, batch.x, mean, log_sigma, self.beta, generator
        )


class SpatialAutoEncoder(SRLModel):
    """``sae``: feature points (256 = 128 maps × (x, y)) decoded by Table II; L_AE only."""

    def __init__(self, network: str, channels: int) -> None:
        super().__init__()
        self.name = "sae"
        self.encoder: SpatialEncoder = make_spatial_encoder(network, channels)
        self.decoder: Decoder = make_decoder(network, channels)

    def encode(self, x: Tensor) -> Tensor:
        return self.encoder(x)

    def reconstruct(self, x: Tensor) -> Tensor:
        return self.decoder(self.encode(x))

    def loss(self, batch: SRLBatch, generator: torch.Generator) -> LossOutput:
        points = self.encoder(batch.x)
        recon, mse = reconstruction_loss(self.decoder(points), batch.x)
        parts = {"recon": recon.detach(), "mse": mse, "latent_std": latent_spread(points)}
        return LossOutput(recon, parts)


class ForwardModel(SRLModel):
    """``fm`` (L_FM), ``fm_ae`` (L_FM + α·L_AE), ``fm_beta_vae`` (L_FM + α·(L_AE + β·KL)).

    ``reconstruction`` is ``None`` (no decoder), ``"ae"`` or ``"beta_vae"``; the forward
    net always reads the latent *mean* of x_t and predicts the mean of x_t+1.
    """

    uses_transitions = True

    def __init__(
        self,
        name: str,
        network: str,
        channels: int,
        *,
        reconstruction: str | None,
        alpha: float,
        beta: float,
        coord_conv: bool = False,
    ) -> None:
        super().__init__()
        self.name, self.alpha = name, alpha
        self.beta = beta if reconstruction == "beta_vae" else None
        self.encoder: Encoder = make_encoder(network, channels, coord_conv=coord_conv)
        self.decoder: Decoder | None = (
            make_decoder(network, channels) if reconstruction is not None else None
        )
        self.forward_net = ForwardNet()

    def encode(self, x: Tensor) -> Tensor:
        return self.encoder(x)[0]

    def reconstruct(self, x: Tensor) -> Tensor | None:
        return None if self.decoder is None else self.decoder(self.encode(x))

    def predict_next(self, z: Tensor, state: Tensor, action: Tensor) -> Tensor:
        return self.forward_net(z, state, action)

    def loss(self, batch: SRLBatch, generator: torch.Generator) -> LossOutput:
        if batch.action is None or batch.x_next is None:
            raise ConfigError(f"model {self.name!r} trains on transitions; got frames")
        mean, log_sigma = self.encoder(batch.x)
        with torch.no_grad():
            target = self.encoder(batch.x_next)[0]  # sg(f_θ(x_t+1)), (B, 256)
        pred = self.forward_net(mean, batch.state, batch.action)
        fm = (pred - target).pow(2).sum(1).mean()
        parts = {"fm": fm.detach(), "latent_std": latent_spread(mean)}
        if self.decoder is None:
            return LossOutput(fm, parts)
        rec = _reconstruction_objective(
            self.decoder, batch.x, mean, log_sigma, self.beta, generator
        )
        parts.update(rec.parts)
        parts["latent_std"] = latent_spread(mean)
        return LossOutput(fm + self.alpha * rec.loss, parts)


def _reconstruction_objective(
    decoder: Decoder,
    x: Tensor,
    mean: Tensor,
    log_sigma: Tensor,
    beta: float | None,
    generator: torch.Generator,
) -> LossOutput:
    """``L_AE`` from the mean (β is None) or ``L_AE + β·KL`` from a posterior sample."""
    if beta is None:
        recon, mse = reconstruction_loss(decoder(mean), x)
        return LossOutput(
            recon, {"recon": recon.detach(), "mse": mse, "latent_std": latent_spread(mean)}
        )
    log_sigma = log_sigma.clamp(LOG_SIGMA_MIN, LOG_SIGMA_MAX)
    z = sample_latent(mean, log_sigma, generator)
    recon, mse = reconstruction_loss(decoder(z), x)
    kl = kl_standard_normal(mean, log_sigma)
    parts = {
        "recon": recon.detach(),
        "mse": mse,
        "kl": kl.detach(),
        "latent_std": latent_spread(mean),
    }
    return LossOutput(recon + beta * kl, parts)


ModelFactory = Callable[[str, int, float, float, bool], SRLModel]
"""``(network, channels, beta, alpha, coord_conv) -> model``."""

REGISTRY: dict[str, ModelFactory] = {
    "ae": lambda net, c, beta, alpha, cc: AutoEncoder("ae", net, c, beta=None, coord_conv=cc),
    "vae": lambda net, c, beta, alpha, cc: AutoEncoder("vae", net, c, beta=1.0, coord_conv=cc),
    "beta_vae": lambda net, c, beta, alpha, cc: AutoEncoder(
        "beta_vae", net, c, beta=beta, coord_conv=cc
    ),
    "sae": lambda net, c, beta, alpha, cc: SpatialAutoEncoder(net, c),
    "fm": lambda net, c, beta, alpha, cc: ForwardModel(
        "fm", net, c, reconstruction=None, alpha=alpha, beta=beta, coord_conv=cc
    ),
    "fm_ae": lambda net, c, beta, alpha, cc: ForwardModel(
        "fm_ae", net, c, reconstruction="ae", alpha=alpha, beta=beta, coord_conv=cc
    ),
    "fm_beta_vae": lambda net, c, beta, alpha, cc: ForwardModel(
        "fm_beta_vae", net, c, reconstruction="beta_vae", alpha=alpha, beta=beta, coord_conv=cc
    ),
}


TRANSITION_MODELS = frozenset({"fm", "fm_ae", "fm_beta_vae"})


def known_models() -> tuple[str, ...]:
    return tuple(REGISTRY)


def uses_transitions(name: str) -> bool:
    """Whether model ``name`` trains on (x_t, a_t, x_t+1) transitions instead of frames."""
    if name not in REGISTRY:
        raise ConfigError(f"unknown model {name!r}; known: {', '.join(REGISTRY)}")
    return name in TRANSITION_MODELS


def build_model(
    name: str,
    *,
    network: str,
    channels: int,
    beta: float = 0.1,
    alpha: float = 0.1,
    coord_conv: bool = False,
) -> SRLModel:
    """The registered model ``name`` with ``network``-preset nets for ``channels`` inputs;
    ``coord_conv`` gives its Table I encoder two coordinate input channels (not ``sae``)."""
    factory = REGISTRY.get(name)
    if factory is None:
        raise ConfigError(f"unknown model {name!r}; known: {', '.join(REGISTRY)}")
    if coord_conv and name == "sae":
        raise ConfigError("coord_conv applies to the Table I encoder; sae has none")
    return factory(network, channels, beta, alpha, coord_conv)


def model_from_config(cfg: SRLConfig, channels: int) -> SRLModel:
    """:func:`build_model` with every architecture field of ``cfg`` (model, network, β, α,
    coord_conv), for ``channels`` inputs: what a run trains and what reloading it rebuilds."""
    return build_model(
        cfg.model,
        network=cfg.network,
        channels=channels,
        beta=cfg.beta,
        alpha=cfg.alpha,
        coord_conv=cfg.coord_conv,
    )
