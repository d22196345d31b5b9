"""Each SRL model's loss equals the paper's equation, computed here in plain torch.

The package builds the model and runs its forward passes (encoder, decoder, forward
net); the loss is then re-derived from those outputs with :mod:`tests.contracts.equations`
and compared with ``model.loss``. β and α are set to unusual, distinct values
(β = 0.37, α = 0.23) so that a weight dropped, swapped or moved to the wrong term shows.
The encoder's log σ head is shifted so that σ spans about 0.2 … 2.7: the KL is tested
far from σ = 1, where its ``− log σ`` term matters.

FM+β-VAE: the paper names it but writes no equation; its natural reading, the one tested,
is Eq. FMAE with the β-VAE's loss in place of L_AE: ``L_FM + α·(L_AE + β·KL)``.
"""

from __future__ import annotations

import pytest
import torch
from torch.distributions import Normal, kl_divergence

from graspsrl.srl.data import SRLBatch
from graspsrl.srl.models import build_model
from tests.contracts.equations import (
    kl_to_standard_normal,
    l_ae,
    l_beta_vae,
    l_fm,
    reparameterise,
)

BETA, ALPHA = 0.37, 0.23
B, C, SIZE = 4, 3, 128
NOISE_SEED = 7
RTOL = 1e-5


def make_batch(transitions: bool = True) -> SRLBatch:
    g = torch.Generator().manual_seed(1234)
    x = torch.rand(B, C, SIZE, SIZE, generator=g) * 2 - 1
    x_next = (x + 0.3 * torch.randn(B, C, SIZE, SIZE, generator=g)).clamp(-1, 1)
    state = torch.rand(B, 2, generator=g)
    action = torch.rand(B, 6, generator=g) * 2 - 1
    truth = torch.zeros(B, 3)
    if not transitions:
        return SRLBatch(x, state, truth, truth)
    return SRLBatch(x, state, truth, truth, action, x_next)


def make_model(name: str):
    torch.manual_seed(0)
    model = build_model(name, network="tiny", channels=C, beta=BETA, alpha=ALPHA)
    encoder = model.encoder
    if hasattr(encoder, "log_sigma"):
        with torch.no_grad():  # σ from ~0.22 to ~2.7: far from σ = 1 on both sides
            encoder.log_sigma.conv.bias.add_(torch.linspace(-1.5, 1.0, 256))
    return model.train()


def model_loss(model, batch: SRLBatch):
    return model.loss(batch, torch.Generator().manual_seed(NOISE_SEED))


def posterior_noise(shape: torch.Size) -> torch.Tensor:
    """The ε the model draws from its generator (one (B, 256) standard normal draw)."""
    return torch.randn(shape, generator=torch.Generator().manual_seed(NOISE_SEED))


def close(actual: torch.Tensor, expected: torch.Tensor) -> None:
    torch.testing.assert_close(actual.double(), expected.double(), rtol=RTOL, atol=1e-6)


def test_kl_reference_matches_torch_distributions() -> None:
    """The reference KL itself (with its − log σ term) agrees with torch.distributions."""
    g = torch.Generator().manual_seed(3)
    mean, log_sigma = torch.randn(5, 256, generator=g), torch.randn(5, 256, generator=g)
    expected = kl_divergence(Normal(mean, log_sigma.exp()), Normal(0.0, 1.0)).sum(1).mean()
    close(kl_to_standard_normal(mean, log_sigma), expected)


def test_ae_loss_is_squared_reconstruction_error_of_the_mean() -> None:
    model, batch = make_model("ae"), make_batch(transitions=False)
    out = model_loss(model, batch)
    mean, _ = model.encoder(batch.x)  # "in the training of AE and RL, only the mean is used"
    expected = l_ae(model.decoder(mean), batch.x)
    close(out.loss, expected)
    close(out.parts["recon"], expected)


@pytest.mark.parametrize(("name", "beta"), [("vae", 1.0), ("beta_vae", BETA)])
def test_vae_loss_is_reconstruction_plus_beta_kl(name: str, beta: float) -> None:
    """L = ‖f_φ(z) − x‖² + β·KL, z = μ + σε; VAE has β = 1, β-VAE the configured β."""
    model, batch = make_model(name), make_batch(transitions=False)
    out = model_loss(model, batch)
    mean, log_sigma = model.encoder(batch.x)
    assert (log_sigma.detach().abs() > 0.3).float().mean() > 0.5, "σ must be far from 1"
    z = reparameterise(mean, log_sigma, posterior_noise(mean.shape))
    x_hat = model.decoder(z)
    kl = kl_to_standard_normal(mean, log_sigma)
    close(out.parts["kl"], kl)
    close(out.parts["recon"], l_ae(x_hat, batch.x))
    close(out.loss, l_beta_vae(x_hat, batch.x, mean, log_sigma, beta))


def test_beta_weighs_the_kl_only() -> None:
    """Changing β changes the loss by Δβ·KL and leaves the reconstruction term alone."""
    batch = make_batch(transitions=False)
    model = make_model("beta_vae")
    low = model_loss(model, batch)
    model.beta = 2.0
    high = model_loss(model, batch)
    close(high.parts["recon"], low.parts["recon"])
    close(high.loss - low.loss, (2.0 - BETA) * low.parts["kl"])


def test_sae_loss_is_squared_reconstruction_error_of_the_feature_points() -> None:
    model, batch = make_model("sae"), make_batch(transitions=False)
    out = model_loss(model, batch)
    points = model.encoder(batch.x)  # (B, 256): 128 maps × expected (x, y)
    assert points.shape == (B, 256)
    close(out.loss, l_ae(model.decoder(points), batch.x))


def forward_model_terms(model, batch: SRLBatch):
    mean, log_sigma = model.encoder(batch.x)
    with torch.no_grad():
        target = model.encoder(batch.x_next)[0]
    pred = model.forward_net(mean, batch.state, batch.action)
    return mean, log_sigma, l_fm(pred, target)


def test_fm_loss_is_forward_prediction_error() -> None:
    model, batch = make_model("fm"), make_batch()
    out = model_loss(model, batch)
    _, _, fm = forward_model_terms(model, batch)
    close(out.loss, fm)
    close(out.parts["fm"], fm)


def test_fm_ae_loss_is_fm_plus_alpha_ae() -> None:
    """Eq. FMAE: L_FM+AE = L_FM + α·L_AE."""
    model, batch = make_model("fm_ae"), make_batch()
    out = model_loss(model, batch)
    mean, _, fm = forward_model_terms(model, batch)
    ae = l_ae(model.decoder(mean), batch.x)
    close(out.parts["fm"], fm)
    close(out.parts["recon"], ae)
    close(out.loss, fm + ALPHA * ae)


def test_fm_beta_vae_loss_is_fm_plus_alpha_beta_vae() -> None:
    """L_FM + α·(L_AE + β·KL): the forward model reads the mean, the decoder a sample."""
    model, batch = make_model("fm_beta_vae"), make_batch()
    out = model_loss(model, batch)
    mean, log_sigma, fm = forward_model_terms(model, batch)
    z = reparameterise(mean, log_sigma, posterior_noise(mean.shape))
    vae = l_beta_vae(model.decoder(z), batch.x, mean, log_sigma, BETA)
    close(out.parts["kl"], kl_to_standard_normal(mean, log_sigma))
    close(out.loss, fm + ALPHA * vae)


@pytest.mark.parametrize("name", ["fm", "fm_ae", "fm_beta_vae"])
def test_forward_model_target_is_stop_gradient(name: str) -> None:
    """No gradient reaches x_t+1 through sg(f_θ(x_t+1)); the encoder's gradient is the
    gradient of the loss with the target detached, not with it attached."""
    model, batch = make_model(name), make_batch()
    x = batch.x.clone().requires_grad_(True)
    x_next = batch.x_next.clone().requires_grad_(True)
    batch = batch._replace(x=x, x_next=x_next)
    params = [p for p in model.encoder.parameters()]
    loss = model_loss(model, batch).loss
    got = torch.autograd.grad(loss, [x_next, x, *params], allow_unused=True)
    assert got[0] is None or float(got[0].abs().max()) == 0.0, "gradient reached x_t+1"
    assert got[1] is not None and float(got[1].abs().max()) > 0.0

    mean = model.encoder(x)[0]
    pred = model.forward_net(mean, batch.state, batch.action)
    attached = model.encoder(x_next)[0]
    detached_fm = l_fm(pred, attached)  # l_fm detaches its target
    attached_fm = ((pred - attached) ** 2).sum(1).mean()
    want_sg = torch.autograd.grad(detached_fm, params, retain_graph=True, allow_unused=True)
    want_no_sg = torch.autograd.grad(attached_fm, params, allow_unused=True)
    if name == "fm":  # plain FM: the loss is L_FM alone, compare the encoder's gradients
        for g, w in zip(dense(got[2:], params), dense(want_sg, params), strict=True):
            torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-6)
        differs = any(
            not torch.allclose(w, n, rtol=1e-3)
            for w, n in zip(dense(want_sg, params), dense(want_no_sg, params), strict=True)
        )
        assert differs, "the test cannot tell a stop-gradient from none"


def dense(grads, params) -> list[torch.Tensor]:
    """Gradients with ``None`` (unused parameter) as zeros."""
    return [torch.zeros_like(p) if g is None else g for g, p in zip(grads, params, strict=True)]
