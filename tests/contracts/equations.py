"""The paper's equations written out in plain torch, independently of ``graspsrl``.

Each function is the textbook form of one equation of Kim et al. (the numbers are the
paper's equation labels in its order). The contract tests compare the package's losses
with these; nothing here imports the package, so a change in the package cannot change
what the tests expect.

Normalisation (the package's documented convention, ``graspsrl.srl.models``): squared
errors are summed over an image's pixels (or a latent's 256 entries) and averaged over
the batch; the KL is summed over latents and averaged over the batch.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def squared_error(prediction: Tensor, target: Tensor) -> Tensor:
    """``E_batch ‖prediction − target‖²`` (sum over all non-batch entries): ``(B, ...) -> ()``."""
    diff = prediction - target
    return (diff * diff).reshape(diff.shape[0], -1).sum(dim=1).mean()


def l_ae(x_hat: Tensor, x: Tensor) -> Tensor:
    """Eq. AE: ``L_AE = E ‖f_φ(f_θ(x)) − x‖²`` for ``x_hat = f_φ(f_θ(x))``."""
    return squared_error(x_hat, x)


def kl_to_standard_normal(mean: Tensor, log_sigma: Tensor) -> Tensor:
    """``KL(N(μ, σ²) ‖ N(0, 1))`` summed over latents, batch mean: ``(B, D), (B, D) -> ()``.

    Per latent: ``½ (μ² + σ² − 1) − log σ`` (Kingma & Welling 2014, appendix B).
    """
    sigma_sq = torch.exp(log_sigma) ** 2
    per_latent = 0.5 * (mean * mean + sigma_sq - 1.0) - log_sigma
    return per_latent.sum(dim=1).mean()


def reparameterise(mean: Tensor, log_sigma: Tensor, eps: Tensor) -> Tensor:
    """``z = μ + σ ε``: one posterior sample for the VAE's expectation ``E_q[log p(x|z)]``."""
    return mean + torch.exp(log_sigma) * eps


def l_beta_vae(x_hat_of_z: Tensor, x: Tensor, mean: Tensor, log_sigma: Tensor, beta: float):
    """Eq. VAE with β on the KL only: ``‖f_φ(z) − x‖² + β·KL(q(z|x) ‖ N(0, I))``."""
    return l_ae(x_hat_of_z, x) + beta * kl_to_standard_normal(mean, log_sigma)


def l_fm(predicted_next: Tensor, next_latent: Tensor) -> Tensor:
    """Eq. FM: ``‖f_ω(f_θ(x_t), a_t) − sg(f_θ(x_t+1))‖²``; the target is detached here."""
    return squared_error(predicted_next, next_latent.detach())


def c51_projection(next_probs: Tensor, rewards: Tensor, discounts: Tensor, atoms: Tensor) -> Tensor:
    """Bellemare et al. 2017, Algorithm 1, literally: loops, floor and ceil, float64.

    ``next_probs (B, K)`` on ``atoms (K,)``; ``discounts (B,)`` are ``γ·(1 − done)``.
    Returns the projected target ``m (B, K)`` (float64, no gradient).
    """
    p = next_probs.detach().double().tolist()
    r, d, z = rewards.tolist(), discounts.tolist(), atoms.double().tolist()
    k = len(z)
    v_min, v_max = z[0], z[-1]
    dz = (v_max - v_min) / (k - 1)
    m = [[0.0] * k for _ in p]
    for b, row in enumerate(p):
        for j, pj in enumerate(row):
            tz = min(max(r[b] + d[b] * z[j], v_min), v_max)
            pos = (tz - v_min) / dz
            lo, hi = math.floor(pos), math.ceil(pos)
            if lo == hi:
                m[b][lo] += pj
            else:
                m[b][lo] += pj * (hi - pos)
                m[b][hi] += pj * (pos - lo)
    return torch.tensor(m, dtype=torch.float64)


def cross_entropy(target_probs: Tensor, logits: Tensor) -> Tensor:
    """``E_batch[−Σ_k m_k log q_k]`` with ``q = softmax(logits)``: ``(B, K), (B, K) -> ()``."""
    log_q = logits - torch.logsumexp(logits, dim=1, keepdim=True)
    return -(target_probs.to(log_q.dtype) * log_q).sum(dim=1).mean()


def kl_categorical(target_probs: Tensor, logits: Tensor) -> Tensor:
    """``E_batch[KL(m ‖ q)] = E[Σ_k m_k (log m_k − log q_k)]`` (0 log 0 = 0)."""
    m = target_probs.to(logits.dtype)
    log_m = torch.where(m > 0, torch.log(m.clamp_min(1e-30)), torch.zeros_like(m))
    return (m * log_m).sum(dim=1).mean() + cross_entropy(m, logits)


def expected_value(logits: Tensor, atoms: Tensor) -> Tensor:
    """``Q = E[Z] = Σ_k softmax(logits)_k z_k``: ``(B, K), (K,) -> (B,)``."""
    return (torch.softmax(logits, dim=1) * atoms).sum(dim=1)
