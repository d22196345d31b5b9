"""The critic and actor losses of D4PG and DDPG against hand computations.

D4PG's critic (the paper's Eq. 5 with d = KL on a categorical Z) is implemented as the
**cross-entropy** ``−Σ_k m_k log q_k`` from the projected target ``m = Φ(r + γ d Z')`` to
the online distribution ``q``. It has the same gradient as the paper's
``KL(m ‖ q) = Σ_k m_k log m_k − Σ_k m_k log q_k`` (the entropy of ``m`` does not depend on
the critic's parameters ω, because ``m`` is computed from the target networks under a
stop-gradient) but a different value: CE = KL + H(m). The pinned value below is the CE;
:func:`test_d4pg_cross_entropy_has_the_kl_gradient` shows both statements.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from graspsrl.rl.agent.learning import make_learner
from graspsrl.rl.agent.replay import Batch
from graspsrl.rl.config import rl_config
from tests.contracts.equations import (
    c51_projection,
    cross_entropy,
    expected_value,
    kl_categorical,
)

LATENT, STATE, ACTION = 8, 2, 6


def make(algo: str, **overrides):
    cfg = dataclasses.replace(rl_config("tiny"), algo=algo, **overrides)
    return make_learner(cfg, latent_dim=LATENT, state_dim=STATE, action_dim=ACTION)


def random_batch(b: int, seed: int = 5) -> Batch:
    g = torch.Generator().manual_seed(seed)
    reward = torch.tensor([-0.05, 0.95, 0.3, -0.6] * (b // 4))  # off-atom, in and out of range
    discount = torch.tensor([1.0, 0.0, 1.0, 1.0] * (b // 4))
    return Batch(
        latent=torch.randn(b, LATENT, generator=g),
        state=torch.rand(b, STATE, generator=g),
        action=torch.rand(b, ACTION, generator=g) * 2 - 1,
        reward=reward,
        discount=discount,
        next_latent=torch.randn(b, LATENT, generator=g),
        next_state=torch.rand(b, STATE, generator=g),
    )


def last_layer(critic) -> torch.nn.Linear:
    layer = critic.body[-1]
    assert isinstance(layer, torch.nn.Linear)
    return layer


@torch.no_grad()
def randomise_heads(learner, seed: int = 11) -> None:
    """Make the online and target critics differ and their outputs far from uniform."""
    g = torch.Generator().manual_seed(seed)
    for critic in (learner.critic, learner.target_critic):
        layer = last_layer(critic)
        layer.weight.copy_(torch.randn(layer.weight.shape, generator=g))
        layer.bias.copy_(torch.randn(layer.bias.shape, generator=g))


def hand_d4pg_target(learner, batch: Batch) -> torch.Tensor:
    """``m = Φ(r + γ d Z_ω'(s', π_θ'(s')))`` with Bellemare et al.'s Algorithm 1."""
    with torch.no_grad():
        next_action = learner.target_actor(batch.next_latent, batch.next_state)
        next_logits = learner.target_critic(batch.next_latent, batch.next_state, next_action)
    next_probs = torch.softmax(next_logits, dim=1)
    gamma = learner.config.gamma
    return c51_projection(next_probs, batch.reward, gamma * batch.discount, learner.critic.atoms)


# -- D4PG critic ---------------------------------------------------------------------------


def test_d4pg_critic_loss_pinned_on_a_hand_example() -> None:
    """Five atoms −1 … 1 (Δz = 0.5), γ = 0.5, r = 0.25, constant critics.

    Target Z' = p' = (.1, .2, .4, .2, .1). Non-terminal row: T̂z = 0.25 + 0.5 z =
    (−.25, 0, .25, .5, .75), i.e. atom positions (1.5, 2, 2.5, 3, 3.5), so
    m = (0, .05, .45, .45, .05). Terminal row: every T̂z = 0.25 (position 2.5),
    m = (0, 0, .5, .5, 0). Online q = (.1, .2, .3, .3, .1):
    CE₁ = −(.05 ln .2 + .9 ln .3 + .05 ln .1), CE₂ = −ln .3, loss = (CE₁ + CE₂)/2.
    """
    learner = make("d4pg", num_atoms=5, v_min=-1.0, v_max=1.0, gamma=0.5)
    p_next = torch.tensor([0.1, 0.2, 0.4, 0.2, 0.1])
    q = torch.tensor([0.1, 0.2, 0.3, 0.3, 0.1])
    with torch.no_grad():
        for critic, probs in ((learner.target_critic, p_next), (learner.critic, q)):
            last_layer(critic).weight.zero_()
            last_layer(critic).bias.copy_(probs.log())
    batch = random_batch(4)._replace(
        reward=torch.full((4,), 0.25), discount=torch.tensor([1.0, 0.0, 1.0, 0.0])
    )
    m = hand_d4pg_target(learner, batch)
    torch.testing.assert_close(
        m[:2].float(), torch.tensor([[0, 0.05, 0.45, 0.45, 0.05], [0, 0, 0.5, 0.5, 0]])
    )
    ce1 = -(0.05 * math.log(0.2) + 0.9 * math.log(0.3) + 0.05 * math.log(0.1))
    ce2 = -math.log(0.3)
    learner.critic.train()
    loss, metrics = learner.critic_loss(batch)
    loss = loss.detach()
    assert float(loss) == pytest.approx((ce1 + ce2) / 2, rel=1e-6)
    assert float(loss) == pytest.approx(1.2415748, abs=1e-6)  # the pinned value (CE)
    # The paper's KL(m‖q) of the same example is smaller by the entropy H(m).
    h = -(2 * 0.05 * math.log(0.05) + 2 * 0.45 * math.log(0.45) + 2 * 0.5 * math.log(0.5)) / 2
    assert float(loss) - h == pytest.approx(0.3858861, abs=1e-6)
    assert float(metrics["q"]) == pytest.approx(float((q * learner.critic.atoms).sum()), abs=1e-6)


def test_d4pg_critic_loss_matches_hand_cross_entropy_on_random_networks() -> None:
    """Paper preset support (51 atoms, γ = 0.99), random critics, mixed terminal rows."""
    learner = make("d4pg")
    assert learner.critic.atoms.shape == (51,)
    randomise_heads(learner)
    batch = random_batch(16)
    learner.critic.train()
    loss, _ = learner.critic_loss(batch)
    m = hand_d4pg_target(learner, batch)
    spread = (m > 1e-3).sum(1)  # atoms with mass: many on non-terminal rows, ≤ 2 on terminal
    assert bool((spread[batch.discount == 1] >= 20).all()), "target must be non-degenerate"
    assert bool((spread[batch.discount == 0] <= 2).all())
    torch.testing.assert_close(m.sum(1), torch.ones(16, dtype=torch.float64))
    logits = learner.critic(batch.latent, batch.state, batch.action)
    torch.testing.assert_close(loss.double(), cross_entropy(m, logits.double()), rtol=1e-5,
                               atol=1e-6)  # fmt: skip


def test_d4pg_cross_entropy_has_the_kl_gradient() -> None:
    """∇_ω CE(m, q_ω) = ∇_ω KL(m ‖ q_ω); the values differ by H(m) > 0."""
    learner = make("d4pg")
    randomise_heads(learner)
    batch = random_batch(8)
    learner.critic.train()
    params = list(learner.critic.parameters())
    loss, _ = learner.critic_loss(batch)
    grad_ce = torch.autograd.grad(loss, params)
    m = hand_d4pg_target(learner, batch)
    logits = learner.critic(batch.latent, batch.state, batch.action)
    kl = kl_categorical(m, logits.double())
    grad_kl = torch.autograd.grad(kl, params)
    for a, b in zip(grad_ce, grad_kl, strict=True):
        scale = float(b.abs().max()) + 1e-12
        torch.testing.assert_close(a.double(), b.double(), rtol=1e-4, atol=1e-5 * scale)
    assert float(loss) - float(kl) > 0.1  # H(m): same gradient, different value


# -- DDPG critic ---------------------------------------------------------------------------


def test_ddpg_critic_loss_pinned_on_a_hand_example() -> None:
    """Q = 0.2, Q' = 0.8, γ = 0.5, r = (.25, −.05), d = (1, 0): y = (.65, −.05),
    errors (.45, −.25), loss = (.45² + .25²)/2 = 0.1325."""
    learner = make("ddpg", gamma=0.5)
    with torch.no_grad():
        for critic, value in ((learner.critic, 0.2), (learner.target_critic, 0.8)):
            last_layer(critic).weight.zero_()
            last_layer(critic).bias.fill_(value)
    batch = random_batch(4)._replace(
        reward=torch.tensor([0.25, -0.05, 0.25, -0.05]),
        discount=torch.tensor([1.0, 0.0, 1.0, 0.0]),
    )
    learner.critic.train()
    loss, metrics = learner.critic_loss(batch)
    assert float(loss) == pytest.approx(0.1325, abs=1e-6)
    assert float(metrics["target_q"]) == pytest.approx(0.3, abs=1e-6)


def test_ddpg_critic_loss_matches_hand_mse_on_random_networks() -> None:
    """L(ω) = E[(r + γ d Q_ω'(s', π_θ'(s')) − Q_ω(s, a))²] (Eq. 3)."""
    learner = make("ddpg")
    randomise_heads(learner)
    batch = random_batch(16)
    learner.critic.train()
    loss, _ = learner.critic_loss(batch)
    with torch.no_grad():
        next_q = learner.target_critic(
            batch.next_latent,
            batch.next_state,
            learner.target_actor(batch.next_latent, batch.next_state),
        )
    y = batch.reward + learner.config.gamma * batch.discount * next_q
    q = learner.critic(batch.latent, batch.state, batch.action)
    expected = ((y - q) ** 2).mean()
    torch.testing.assert_close(loss, expected, rtol=1e-5, atol=1e-7)
    # gradient flows into Q_ω only, not into the target
    (g,) = torch.autograd.grad(loss, [last_layer(learner.critic).bias])
    torch.testing.assert_close(g, (2 * (q - y)).mean().reshape(1), rtol=1e-4, atol=1e-7)


# -- actors --------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["d4pg", "ddpg"])
def test_actor_loss_is_negative_expected_value_of_own_action(algo: str) -> None:
    """L_actor = −E_s[Q_ω(s, π_θ(s))], D4PG's Q = Σ_k softmax_k z_k (Eqs. 1–2, 6); the
    actor's gradient is that of this loss, and the critic is not updated by it."""
    learner = make(algo)
    randomise_heads(learner)
    batch = random_batch(16)
    learner.actor.train()
    learner.critic.eval()
    actor_params = list(learner.actor.parameters())
    action = learner.actor(batch.latent, batch.state)
    out = learner.critic(batch.latent, batch.state, action)
    q = expected_value(out, learner.critic.atoms) if algo == "d4pg" else out
    expected = -q.mean()
    want = torch.autograd.grad(expected, actor_params)

    seen: dict[str, list[torch.Tensor]] = {}

    def grab(opt, args, kwargs):  # grads the actor's Adam is about to apply
        seen["grads"] = [p.grad.clone() for p in actor_params]

    learner.actor_opt.register_step_pre_hook(grab)
    critic_before = [p.detach().clone() for p in learner.critic.parameters()]
    got = learner.actor_step(batch)
    assert float(got) == pytest.approx(float(expected), rel=1e-5, abs=1e-7)
    for g, w in zip(seen["grads"], want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-8)
    for before, p in zip(critic_before, learner.critic.parameters(), strict=True):
        assert torch.equal(before, p.detach())


# -- targets -------------------------------------------------------------------------------


def test_soft_target_update_is_polyak_with_tau() -> None:
    """θ' ← (1 − τ) θ' + τ θ on weights and BatchNorm statistics, τ from the config."""
    learner = make("ddpg", tau=0.3)
    with torch.no_grad():
        for p in learner.critic.parameters():
            p.add_(1.0)
    before = {k: v.clone() for k, v in learner.target_critic.state_dict().items()}
    online = {k: v.clone() for k, v in learner.critic.state_dict().items()}
    learner.update_targets()
    for k, v in learner.target_critic.state_dict().items():
        if v.is_floating_point():
            torch.testing.assert_close(v, 0.7 * before[k] + 0.3 * online[k])


@pytest.mark.parametrize(("algo", "filtered"), [("d4pg", True), ("ddpg", True), ("d4pg", False)])
def test_q_filtered_bc_adds_lambda_times_filtered_squared_error(algo: str, filtered: bool) -> None:
    """bc_weight λ: L = −E[Q(s,π(s))] + λ·E[1[Q(s,a) > Q(s,π(s))]·‖π(s) − a‖²] (Nair et al.
    2018); the filter takes no gradient; bc_filter False makes the indicator 1 (TD3+BC)."""
    lam = 0.7
    learner = make(algo, bc_weight=lam, bc_filter=filtered)
    randomise_heads(learner)
    batch = random_batch(16)
    learner.actor.train()
    learner.critic.eval()
    actor_params = list(learner.actor.parameters())
    action = learner.actor(batch.latent, batch.state)

    def q_of(a):
        out = learner.critic(batch.latent, batch.state, a)
        return expected_value(out, learner.critic.atoms) if algo == "d4pg" else out.squeeze(-1)

    q_actor = q_of(action).reshape(-1)
    with torch.no_grad():
        keep = (q_of(batch.action).reshape(-1) > q_actor).float()
    assert 0 < float(keep.sum()) < 16  # the hand example exercises both sides of the filter
    if not filtered:
        keep = torch.ones_like(keep)
    sq = ((action - batch.action) ** 2).sum(dim=1)
    expected = -q_actor.mean() + lam * (keep * sq).mean()
    want = torch.autograd.grad(expected, actor_params)

    seen: dict[str, list[torch.Tensor]] = {}
    learner.actor_opt.register_step_pre_hook(
        lambda opt, args, kwargs: seen.update(grads=[p.grad.clone() for p in actor_params])
    )
    got = learner.actor_step(batch)  # returns the DPG part only, as logged
    assert float(got) == pytest.approx(float(-q_actor.mean()), rel=1e-5, abs=1e-7)
    for g, w in zip(seen["grads"], want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-8)


def test_bc_on_scripted_rows_only_is_the_mean_over_the_marked_rows() -> None:
    """bc_source scripted: L = −E[Q(s,π(s))] + λ·Σ m·‖π(s) − a‖² / Σ m over the batch's
    scripted rows m (Nair et al. clone only their demonstrations); no marked row: no BC."""
    lam = 0.7
    learner = make("d4pg", bc_weight=lam, bc_filter=False, bc_source="scripted")
    randomise_heads(learner)
    batch = random_batch(16)
    mask = (torch.arange(16) % 3 == 0).float()  # 6 of 16 rows scripted
    actor_params = list(learner.actor.parameters())

    def grads(m: torch.Tensor | None) -> list[torch.Tensor]:
        seen: dict[str, list[torch.Tensor]] = {}
        hook = learner.actor_opt.register_step_pre_hook(
            lambda opt, args, kwargs: seen.update(g=[p.grad.clone() for p in actor_params])
        )
        snapshot = {k: v.clone() for k, v in learner.actor.state_dict().items()}
        learner.actor_step(batch, bc_mask=m)
        learner.actor.load_state_dict(snapshot)  # undo the step: same weights for the next
        hook.remove()
        return seen["g"]

    learner.actor.train()
    learner.critic.eval()
    action = learner.actor(batch.latent, batch.state)
    q = expected_value(learner.critic(batch.latent, batch.state, action), learner.critic.atoms)
    sq = ((action - batch.action) ** 2).sum(dim=1)
    expected = -q.reshape(-1).mean() + lam * (mask * sq).sum() / 6.0
    want = torch.autograd.grad(expected, actor_params)
    for g, w in zip(grads(mask), want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-8)
    # an all-actor batch: only the DPG term
    action = learner.actor(batch.latent, batch.state)
    q = expected_value(learner.critic(batch.latent, batch.state, action), learner.critic.atoms)
    want = torch.autograd.grad(-q.reshape(-1).mean(), actor_params)
    for g, w in zip(grads(torch.zeros(16)), want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-8)


def test_bc_source_is_checked() -> None:
    from graspsrl.errors import ConfigError

    with pytest.raises(ConfigError, match="bc_source must be one of all, scripted"):
        dataclasses.replace(rl_config("tiny"), bc_source="demos")


def test_bc_weight_must_not_be_negative() -> None:
    from graspsrl.errors import ConfigError

    with pytest.raises(ConfigError, match="bc_weight"):
        dataclasses.replace(rl_config("tiny"), bc_weight=-0.1)
